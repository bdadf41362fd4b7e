"""over_the_wire: hand a sans-IO machine a realistic message without a socket.

`over_the_wire(msg, sysid, compid)` packs a message with pymavlink as if sent by (sysid, compid) and parses
it back: source ids, sequence number and float32 rounding are then what a real peer's would be.  Tests
and lockstep harnesses use it; real IO goes through transport.Connection.
"""
from __future__ import annotations

from .items import mavlink


def over_the_wire(msg, sysid: int, compid: int, seq: int | None = None):
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if seq is not None:
        mav.seq = seq
    data = msg.pack(mav)
    return mavlink.MAVLink(None).parse_char(data)
