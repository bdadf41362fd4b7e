"""groundstation.missionplan: a planned route of a real scenario -> mission items -> the same schedule."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from groundstation import scenario as sc
from groundstation.missionplan import build_mission, build_missions, decode_mission, plan_message
from swarmlink.mavlink.items import MissionItem, mavlink

DEMO = Path(__file__).resolve().parents[2] / "missions" / "demo.toml"


@dataclass(frozen=True)
class Visit:      # the planner's shape (groundstation.planner): read by attribute
    target: int
    arrival: float
    start: float
    end: float
    slack: float
    latest_start: float
    path: tuple = ()


@dataclass(frozen=True)
class Route:
    uav: int
    targets: tuple
    schedule: tuple


@dataclass(frozen=True)
class Plan:
    routes: tuple


def demo_route(s):
    t1, t2 = s.target(11), s.target(8)
    work = s.type_of(1).work_time
    v1 = Visit(11, 30.0, 31.0, 31.0 + work, 9.0, 40.0, ((200.0, 60.0, 30.0), t1.position))
    v2 = Visit(8, 80.0, 80.0, 80.0 + work, 4.5, 84.5, (t2.position,))
    return Route(1, (11, 8), (v1, v2))


def test_route_round_trip_via_mavlink_bytes():
    s = sc.load(DEMO)
    route = demo_route(s)
    items = build_mission(s, route, version=3)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    back_items = [MissionItem.from_msg(mav.parse_char(i.to_int_msg(1, 1).pack(mav))) for i in items]
    back = decode_mission(s, back_items)
    assert [v.target for v in back.visits] == [11, 8]
    for v, pv in zip(back.visits, route.schedule):
        assert v.meta.deadline == s.target(pv.target).deadline
        assert v.meta.start == pytest.approx(pv.start, abs=1e-3)
        assert v.end == pytest.approx(pv.end, abs=1e-3)
        assert v.meta.slack == pytest.approx(pv.slack, abs=1e-3)
        assert v.meta.latest_start == pytest.approx(pv.latest_start, abs=1e-3)
        assert v.meta.arrival == pytest.approx(pv.arrival, abs=1e-3)
        assert v.meta.version == 3
        assert v.hold == pytest.approx(s.type_of(1).work_time)
        assert len(v.path) == len(pv.path)
        for a, b in zip(v.path, pv.path):
            assert a == pytest.approx(b, abs=0.02)
    assert back.start == pytest.approx(s.uav(1).start, abs=0.02)
    assert back.end == s.mission.end


def test_every_uav_gets_a_mission():
    s = sc.load(DEMO)
    missions = build_missions(s, Plan((demo_route(s),)))
    assert sorted(missions) == [u.id for u in s.uavs]
    empty = decode_mission(s, missions[2])
    assert empty.visits == () and empty.start == pytest.approx(s.uav(2).start, abs=0.02)


@pytest.mark.parametrize("end", ["loiter", "return"])
def test_real_plan_with_obstacle_paths_round_trips(end):
    from dataclasses import replace

    from groundstation.planner import plan as make_plan

    s = sc.load(DEMO)
    s = replace(s, mission=replace(s.mission, end=end))
    p = make_plan(s, solver="list")
    missions = build_missions(s, p, version=2)
    assert any(len(v.path) > 1 for r in p.routes for v in r.schedule)      # some legs go around the tower
    for r in p.routes:
        back = decode_mission(s, missions[r.uav])
        assert [v.target for v in back.visits] == list(r.targets)
        for v, pv in zip(back.visits, r.schedule):
            assert len(v.path) == len(pv.path)
            for a, b in zip(v.path, pv.path):
                assert a == pytest.approx(b, abs=0.02)
            assert v.meta.slack == pytest.approx(pv.slack, abs=2e-3)
            assert v.meta.latest_start == pytest.approx(pv.latest_start, abs=2e-3)
            assert v.end == pytest.approx(pv.end, abs=2e-3)
            assert v.meta.deadline == pv.deadline and v.meta.version == 2
        assert back.end == end
        if end == "return" and r.home_path:
            assert len(back.return_path) == len(r.home_path) - 1


def test_plan_message_carries_what_an_agent_needs():
    import json

    from groundstation.planner import plan as make_plan
    from vehicle_agent.profile import profile_from_dict

    s = sc.load(DEMO)
    msg = plan_message(s, make_plan(s, solver="list"), mission_start=12.5)
    msg = json.loads(json.dumps(msg))                        # what the bus carries
    assert msg["mission_start"] == 12.5 and len(msg["routes"]) == len(s.uavs)
    prof = profile_from_dict(msg["scenario"], 3)
    assert (prof.cruise_speed, prof.handle, prof.mission) == (15.0, 14.0, "demo") and len(prof.obstacles) == 1
