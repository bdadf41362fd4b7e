"""Hostile mission uploads into the emulated vehicle (sans-IO, over the wire through pymavlink): an absurd
MISSION_COUNT gets NO_SPACE and changes nothing; a NaN or out-of-range coordinate INVALID_PARAMx, an
unsupported frame UNSUPPORTED_FRAME - at whatever item it comes - and every rejection is counted. What is
left on board is each autopilot's own: PX4 writes into its other mission slot and keeps the old mission
whole; ArduPilot truncated its mission to the count and wrote each item as it arrived, so it holds the
new items before the refused one, then what is left of the old mission (tests/fixtures/autopilot_rules.py).
"""
import dataclasses
import math
import sys
from pathlib import Path

import pytest
from hypothesis import given, strategies as st

from emulator import EmulatorConfig, grid
from emulator.core import Emulation
from emulator.harness import simple_mission
from swarmlink.mavlink.items import MissionItem, mavlink as M

sys.path.insert(0, str(Path(__file__).parent))
from hostile import fuzz  # noqa: E402

ORIGIN = (47.397742, 8.545594, 488.0)


class Gcs:
    """Packs what a ground station sends and parses what the vehicle answers."""

    def __init__(self, emu):
        self.emu, self.mav, self.rx = emu, M.MAVLink(None, srcSystem=255, srcComponent=190), M.MAVLink(None)

    def send(self, msg) -> list:
        self.emu.receive(0, msg.pack(self.mav), 0.0)
        return [m for _, d in self.emu.take_output() for m in self.rx.parse_buffer(d) or []
                if m.get_type() in ("MISSION_ACK", "MISSION_REQUEST_INT", "MISSION_REQUEST")]

    def upload(self, msgs_for_seq, count: int):
        """Answer each request with msgs_for_seq(seq); returns the final MISSION_ACK type (or None)."""
        out = self.send(M.MAVLink_mission_count_message(1, 1, count, 0))
        for _ in range(count + 2):
            acks = [m for m in out if m.get_type() == "MISSION_ACK"]
            if acks:
                return acks[-1].type
            reqs = [m for m in out if m.get_type().startswith("MISSION_REQUEST")]
            if not reqs:
                return None
            out = self.send(msgs_for_seq(reqs[-1].seq))
        return None


_EMU: dict[str, dict] = {}


def vehicle(family: str = "ardupilot"):
    """One emulated vehicle per autopilot, put back to mission B before each example."""
    if family not in _EMU:
        spec = tuple(dataclasses.replace(v, family=family) for v in grid(1))
        emu = Emulation(EmulatorConfig(vehicles=spec, base_ports=(0,), origin=ORIGIN))
        g = Gcs(emu)
        b = simple_mission(ORIGIN, [(10, 0), (20, 5), (30, 10)])
        assert g.upload(lambda s: b[s].to_int_msg(1, 1), len(b)) == M.MAV_MISSION_ACCEPTED
        _EMU[family] = dict(emu=emu, gcs=g, items=emu.vehicles[0].mission.items())
    e = _EMU[family]
    e["emu"].vehicles[0].mission.load(0, e["items"])
    return e["emu"], e["gcs"], e["items"]


def left_after_refusal(family, before, n, k, now):
    """PX4: the old mission. ArduPilot: new items 0..k-1 (item 0 is its home, kept as its own), then old
    items k..min(m, n)-1."""
    if family == "px4":
        return now == before
    m = len(before)
    if len(now) != max(k, min(m, n)) or now[k:] != before[k:min(m, n)]:
        return False
    return all((it.x, it.y) == (good_item(s).x, good_item(s).y) for s, it in enumerate(now[1:k], start=1))


def good_item(seq: int):
    lat, lon = 473977420 + seq * 100, 85455940 + seq * 100
    return M.MAVLink_mission_item_int_message(1, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, 0, 1, 0, 0, 0, 0,
                                              lat, lon, 30.0, 0)


BAD = st.one_of(
    st.tuples(st.just("lat"), st.one_of(st.integers(900_000_001, 2**31 - 1), st.integers(-2**31, -900_000_001))),
    st.tuples(st.just("lon"), st.one_of(st.integers(1_800_000_001, 2**31 - 1), st.integers(-2**31, -1_800_000_001))),
    st.tuples(st.just("alt"), st.sampled_from([math.nan, math.inf, -math.inf])),
    st.tuples(st.just("float_x"), st.sampled_from([math.nan, math.inf, -math.inf, 91.0, -1e30])),
    st.tuples(st.just("float_y"), st.sampled_from([math.nan, math.inf, 181.0, -1e30])),
    st.tuples(st.just("param"), st.tuples(st.integers(0, 3), st.sampled_from([math.inf, -math.inf]))),
    st.tuples(st.just("frame"), st.integers(0, 255)),
)


def bad_item(seq: int, kind, value):
    g = good_item(seq)
    if kind == "lat":
        g.x = value
    elif kind == "lon":
        g.y = value
    elif kind == "alt":
        g.z = value
    elif kind == "param":
        setattr(g, f"param{value[0] + 1}", value[1])
    elif kind == "frame":
        g.frame = value
    elif kind in ("float_x", "float_y"):
        x, y = (value, 8.5456) if kind == "float_x" else (47.3978, value)
        return M.MAVLink_mission_item_message(1, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 0, 1, 0, 0, 0, 0,
                                              x, y, 30.0, 0)
    return g


def expected(kind, value, frames) -> int | None:
    if kind == "frame":
        return None if value in frames else M.MAV_MISSION_UNSUPPORTED_FRAME
    if kind == "param":
        return M.MAV_MISSION_INVALID_PARAM1 + value[0]
    return {"lat": M.MAV_MISSION_INVALID_PARAM5_X, "float_x": M.MAV_MISSION_INVALID_PARAM5_X,
            "lon": M.MAV_MISSION_INVALID_PARAM6_Y, "float_y": M.MAV_MISSION_INVALID_PARAM6_Y,
            "alt": M.MAV_MISSION_INVALID_PARAM7}[kind]


@pytest.mark.parametrize("family", ["ardupilot", "px4"])
@fuzz(150)
@given(n=st.integers(1, 30), data=st.data(), bad=BAD)
def test_bad_item_anywhere_is_refused_and_what_stays_is_the_autopilots_own(family, n, data, bad):
    emu, g, before = vehicle(family)
    k = data.draw(st.integers(0, n - 1), label="bad index")
    want = expected(*bad, emu.vehicles[0].mission.frames)
    if bad[0] == "frame" and want is None:         # a frame the protocol core takes: the autopilot's store decides
        want = emu.vehicles[0].p.storage.check(MissionItem.from_msg(bad_item(k, *bad)), index=k, count=n)
    rejected = sum(emu.vehicles[0].mission.rejected.values())
    got = g.upload(lambda s: bad_item(s, *bad) if s == k else good_item(s), n)
    if want is None:                               # a supported frame after all: a legitimate upload
        assert got == M.MAV_MISSION_ACCEPTED
        return
    assert got == want, f"item {k} of {n} with {bad}: got {got}, want {want}"
    now = emu.vehicles[0].mission.items()
    assert left_after_refusal(family, before, n, k, now), (family, n, k, len(before), now)
    assert sum(emu.vehicles[0].mission.rejected.values()) == rejected + 1


@fuzz(100)
@given(st.integers(1001, 65535))
def test_absurd_count_gets_no_space(n):
    emu, g, before = vehicle()
    out = g.send(M.MAVLink_mission_count_message(1, 1, n, 0))
    assert [(m.get_type(), m.type) for m in out] == [("MISSION_ACK", M.MAV_MISSION_NO_SPACE)]
    assert emu.vehicles[0].mission.items() == before
    assert emu.vehicles[0].mission.rejected[M.MAV_MISSION_NO_SPACE] >= 1


def test_count_65535_exactly():
    emu, g, before = vehicle()
    out = g.send(M.MAVLink_mission_count_message(1, 1, 65535, 0))
    assert out and out[-1].type == M.MAV_MISSION_NO_SPACE and emu.vehicles[0].mission.items() == before
