"""MAVLink frames as the recorder sees them: header peek, signature stripping, JSON decoding.

Why here and not in the recorder: the tlog export, the bus's telemetry bridge and the replay's link
statistics need the same header facts. The codec is pymavlink's (ardupilotmega dialect, a superset
of common); we only read header bytes and re-seal a stripped frame with pymavlink's own CRC.

The MAVLink signing spec says signatures and SETUP_SIGNING must not reach a log: `strip_signature`
returns the frame without its 13-byte signature (incompat flag cleared, CRC recomputed) or None for
SETUP_SIGNING (it carries the key) and for signed frames of unknown messages (cannot be re-sealed).
"""
from __future__ import annotations

import math
import os
import threading
from typing import Any, NamedTuple

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

V1, V2 = 0xFE, 0xFD
SIGNATURE_LEN = 13
SETUP_SIGNING = mavlink.MAVLINK_MSG_ID_SETUP_SIGNING
GLOBAL_POSITION_INT = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT


class FrameHeader(NamedTuple):
    version: int        # 1 or 2
    seq: int
    sysid: int
    compid: int
    msgid: int
    name: str           # message name, or "UNKNOWN_<id>"
    signed: bool
    length: int         # total frame length the header announces (with CRC and signature)


def frame_header(frame: bytes | bytearray | memoryview) -> FrameHeader | None:
    """The header of one complete frame, or None if it is not a plausible MAVLink frame."""
    n = len(frame)
    if n < 8:
        return None
    magic = frame[0]
    if magic == V2:
        if n < 12:
            return None
        plen, iflags = frame[1], frame[2]
        signed = bool(iflags & mavlink.MAVLINK_IFLAG_SIGNED)
        msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
        length = 10 + plen + 2 + (SIGNATURE_LEN if signed else 0)
        seq, sysid, compid, version = frame[4], frame[5], frame[6], 2
    elif magic == V1:
        plen = frame[1]
        msgid, signed, length = frame[5], False, 6 + plen + 2
        seq, sysid, compid, version = frame[2], frame[3], frame[4], 1
    else:
        return None
    if length != n:
        return None
    cls = mavlink.mavlink_map.get(msgid)
    return FrameHeader(version, seq, sysid, compid, msgid, cls.msgname if cls else f"UNKNOWN_{msgid}", signed, length)


def strip_signature(frame: bytes | bytearray) -> bytes | None:
    """The frame as it may be logged: unsigned, or None if it must not be logged at all."""
    h = frame_header(frame)
    if h is None:
        return bytes(frame)         # not ours to judge: the recorder logs what the link carried
    if h.msgid == SETUP_SIGNING:
        return None
    if not h.signed:
        return bytes(frame)
    cls = mavlink.mavlink_map.get(h.msgid)
    if cls is None:
        return None
    body = bytearray(frame[: h.length - SIGNATURE_LEN - 2])
    body[2] &= ~mavlink.MAVLINK_IFLAG_SIGNED & 0xFF
    crc = mavlink.x25crc(body[1:])
    crc.accumulate(bytes([cls.crc_extra]))
    body += bytes([crc.crc & 0xFF, crc.crc >> 8])
    return bytes(body)


class Decoder:
    """Thread-safe frame -> pymavlink message (no signing state: frames are stripped first)."""

    def __init__(self) -> None:
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self._lock = threading.Lock()

    def decode(self, frame: bytes | bytearray) -> Any | None:
        with self._lock:
            try:
                m = self._mav.decode(bytearray(frame))
            except Exception:   # pymavlink raises MAVError, struct.error, ...: a bad frame
                return None
        return None if m.get_type() in ("BAD_DATA", "UNKNOWN") or m.get_type().startswith("UNKNOWN") else m


def _jsonable(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, (bytes, bytearray)):
        return bytes(v).decode("latin-1")
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def message_fields(msg: Any) -> dict[str, Any]:
    """A pymavlink message as a JSON-ready dict of its fields (NaN/inf -> null, bytes -> text)."""
    return {k: _jsonable(getattr(msg, k)) for k in msg.get_fieldnames()}


_INT_TYPES = {"int8_t", "uint8_t", "int16_t", "uint16_t", "int32_t", "uint32_t", "int64_t", "uint64_t",
              "uint8_t_mavlink_version"}


def message_schema(msgname: str) -> dict[str, Any]:
    """JSON Schema of the decoded channel of one message type (fields + link/direction/header)."""
    cls = next((c for c in mavlink.mavlink_map.values() if c.msgname == msgname), None)
    props: dict[str, Any] = {"_link": {"type": "string"}, "_direction": {"enum": ["rx", "tx"]},
                             "_sysid": {"type": "integer"}, "_compid": {"type": "integer"},
                             "_seq": {"type": "integer"}}
    if cls is not None:
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
        for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
            if ftype == "char":
                s: dict[str, Any] = {"type": "string"}
            else:
                s = {"type": "integer"} if ftype in _INT_TYPES else {"type": ["number", "null"]}
                if lengths.get(name, 0):
                    s = {"anyOf": [{"type": "array", "items": s}, {"type": "string"}]}
            props[name] = s
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": f"mavlink.{msgname}",
            "type": "object", "properties": props}
