"""Codec helpers: the one place that packs and parses MAVLink 2 bytes (through pymavlink).

`Codec(sysid, compid)` packs outgoing messages with our identity and sequence numbers and parses
incoming bytes into messages; `over_the_wire(msg, sysid, compid)` packs a message as if sent by
(sysid, compid) and parses it back - what tests use to hand a sans-IO machine a realistic message
(source ids, sequence number, float32 rounding) without a socket.
"""
from __future__ import annotations

from .items import mavlink


class Codec:
    def __init__(self, sysid: int, compid: int, signing_key: bytes | None = None):
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.bad_data = 0
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True

    def encode(self, msg) -> bytes:
        return msg.pack(self.mav)

    def decode(self, data: bytes) -> list:
        """All complete messages in `data`; malformed frames are counted in `bad_data` and dropped."""
        out = []
        try:
            msgs = self.mav.parse_buffer(data) or []
        except mavlink.MAVError:
            self.bad_data += 1
            return out
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.bad_data += 1
            else:
                out.append(m)
        return out


def over_the_wire(msg, sysid: int, compid: int, seq: int | None = None):
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if seq is not None:
        mav.seq = seq
    data = msg.pack(mav)
    return mavlink.MAVLink(None).parse_char(data)
