"""What an autopilot's mission store keeps of an item, as pure functions: the common part.

Why a seam of its own: a ground station that compares a downloaded mission with the one it uploaded
must know what the vehicle keeps (ArduPilot packs each item into 15 bytes, PX4 into its own struct),
and an emulator standing in for the vehicle must keep exactly the same. Both use these objects, so the
rule is written once (docs/mission-encoding-rules.md has the facts and their sources).

    st = autopilot.storage
    st.check(item, index=k, count=n)     # None if stored, else the MAV_MISSION_RESULT the vehicle answers
    st.stored(item)                      # the item as the vehicle hands it back on download
    st.expected_download(items, home)    # the whole mission as read back (ArduPilot: item 0 = its home)
    readback_difference(expected, got)   # '' when a download matches what the storage keeps

The C conversions the autopilots apply when they store a float into a narrower field are modelled
here once (`u8`, `i16`, ... truncate toward zero, wrap like the x86 build of SITL does; float32 via
numpy), so both storage tables share them.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..items import MissionItem, mavlink as M
from ..mission_table import ATOMIC, UploadRules

ALL_FRAMES = frozenset(e for e in M.enums["MAV_FRAME"] if e != M.MAV_FRAME_ENUM_END)


def f32(v: float) -> float:
    """The value a C float holds (MAVLink params are float32 on the wire already; math on them is not)."""
    return float(np.float32(v))


def _int(v: float, bits: int, signed: bool) -> int:
    """C's float -> integer conversion: truncation toward zero; out of range is undefined in C, the
    x86 SITL build wraps (two's complement), which is what is modelled; NaN gives 0 here."""
    if isinstance(v, float) and not math.isfinite(v):
        return 0
    n = int(v) & ((1 << bits) - 1)
    if signed and n >= 1 << (bits - 1):
        n -= 1 << bits
    return n


def u8(v: float) -> int:
    return _int(v, 8, False)


def i8(v: float) -> int:
    return _int(v, 8, True)


def u16(v: float) -> int:
    return _int(v, 16, False)


def i16(v: float) -> int:
    return _int(v, 16, True)


def i32(v: float) -> int:
    return _int(v, 32, True)


def f16(v: float) -> float:
    return float(np.float16(v))


class MissionStorage:
    """A store that keeps every item as sent (an unknown autopilot: we assume nothing)."""

    name = "verbatim"
    rewrites = False             # True: a download differs from the upload (stored() is not the identity)
    home_item = False            # True: seq 0 is the vehicle's home, whatever was uploaded there
    capacity = 65535             # items a MISSION_COUNT may announce (MISSION_COUNT.count is uint16)
    upload_rules: UploadRules = ATOMIC     # how an upload reaches the store (in place or all at once)

    def check(self, item: MissionItem, *, index: int = 0, count: int = 0) -> int | None:
        return None

    def stored(self, item: MissionItem) -> MissionItem:
        return item

    def expected_download(self, items: Sequence[MissionItem], home: MissionItem | None = None) -> list[MissionItem]:
        """What a download returns after `items` were accepted; `home` replaces item 0 where the
        autopilot keeps its home there (None: the uploaded item 0 as stored)."""
        out = [self.stored(it).with_seq(k) for k, it in enumerate(items)]
        if self.home_item and out and home is not None:
            out[0] = self.stored(home).with_seq(0)
        return out

    def first_refusal(self, items: Sequence[MissionItem]) -> tuple[int, int] | None:
        """(index, MAV_MISSION_RESULT) of the first item the vehicle would refuse, or None: check a
        mission before uploading it (ArduPilot writes items as they arrive, so a refusal half-way
        leaves a half-written mission on the vehicle)."""
        if len(items) > self.capacity:
            return (self.capacity, M.MAV_MISSION_NO_SPACE)
        for k, it in enumerate(items):
            code = self.check(it, index=k, count=len(items))
            if code is not None:
                return (k, code)
        return None


def _same_float(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return f32(a) == f32(b)


def item_difference(a: MissionItem, b: MissionItem) -> str:
    """'' when two items are the same once on the wire (float32 params and z, int32 x/y)."""
    if (a.seq, a.command) != (b.seq, b.command):
        return f"item {a.seq}: command {b.command} instead of {a.command}"
    if a.frame != b.frame:
        return f"item {a.seq}: frame {b.frame} instead of {a.frame}"
    for name in ("param1", "param2", "param3", "param4", "z"):
        if not _same_float(getattr(a, name), getattr(b, name)):
            return f"item {a.seq}: {name} {getattr(b, name)!r} instead of {getattr(a, name)!r}"
    if (int(a.x), int(a.y)) != (int(b.x), int(b.y)):
        return f"item {a.seq}: position ({b.x}, {b.y}) instead of ({a.x}, {a.y})"
    return ""


def readback_difference(expected: Sequence[MissionItem], got: Sequence[MissionItem],
                        skip_home: bool = False) -> str:
    """'' when a downloaded mission equals what the storage keeps of the uploaded one (strict:
    only the storage's own transforms are allowed). `skip_home`: item 0 is the vehicle's home (its
    position and frame are the vehicle's, not ours), only its command is compared."""
    if len(expected) != len(got):
        return f"{len(got)} items instead of {len(expected)}"
    for k, (a, b) in enumerate(zip(expected, got)):
        if skip_home and k == 0:
            same = (a.seq, a.command) == (b.seq, b.command)
            d = "" if same else f"item 0: command {b.command} instead of {a.command}"
        else:
            d = item_difference(a, b)
        if d:
            return d
    return ""
