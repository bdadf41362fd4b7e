"""groundstation.fleet.placer: the whole re-plan's answer is taken up only while it is still true - the
fleet only moved along its routes - and dropped when a vehicle was lost, a target placed or added, or
a route changed otherwise meanwhile; the insertion is applied at once either way.

Real run state (planner plan, missions decoded from build_missions, Trackers, MissionOps, VehicleLinks
on loopback sockets with their telemetry fields set), the whole re-plan inline (Replanner(inline=True))."""
from __future__ import annotations

import socket
from dataclasses import replace

import pytest

from groundstation import scenario as sc
from groundstation.fleet.link import MODE, VehicleLink
from groundstation.fleet.missionops import MissionOps
from groundstation.fleet.placer import Placer, _progressed
from groundstation.fleet.replan import NewTarget
from groundstation.fleet.replanner import Replanner
from groundstation.fleet.state import MissionClock, Targets, Vehicle, Vehicles
from groundstation.fleet.track import Tracker
from groundstation.missionplan import build_missions, decode_mission
from groundstation.planner import plan as make_plan
from swarmlink.mavlink.items import mavlink as M

UAVS = {1: (0, 0, 30), 2: (300, 0, 30), 3: (0, 300, 30)}
TARGETS = {1: ((40, 0, 30), 200.0), 2: ((80, 20, 30), 220.0), 3: ((300, 60, 30), 200.0), 4: ((0, 360, 30), 200.0),
           5: ((250, 250, 30), 240.0)}
SCENARIO = "\n".join(
    ['[mission]', 'name = "placer-unit"', 'origin = { lat = 47.397742, lon = 8.545594, alt = 488.0 }', '',
     '[[uav_type]]', 'name = "quad"', 'cruise_speed = 10.0', 'max_accel = 2.5', 'detect = 3.0', 'handle = 4.0',
     'assess = 3.0']
    + [f'\n[[uav]]\nid = {u}\ntype = "quad"\nstart = {list(p)}' for u, p in UAVS.items()]
    + [f'\n[[target]]\nid = {t}\nposition = {list(p)}\ndeadline = {d}' for t, (p, d) in TARGETS.items()]) + "\n"


class Log:
    def __init__(self):
        self.said = []
        self.routed = []          # (uavs whose route changed, why): what the map is sent

    def routes(self, schedules, reason):
        self.routed.append((sorted(schedules), reason))

    def event(self, kind, **f):
        pass

    def say(self, text, level="info"):
        self.said.append(text)


@pytest.fixture
def run():
    yield from _run(SCENARIO)


def _run(text):
    s = sc.loads(text, "placer.toml")
    p = make_plan(s, objective="deadline", solver="sa", seed=0, time_limit=None, max_iter=2000)
    missions = build_missions(s, p)
    targets = Targets.of(s)
    socks, recs = [], {}
    for u in s.uavs:
        so = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        so.bind(("127.0.0.1", 0))
        socks.append(so)
        vl = VehicleLink(u.id, f"udpout:127.0.0.1:{so.getsockname()[1]}", (47.397742, 8.545594, 488.0))
        vl.custom_mode, vl.base_mode, vl.boot_s = MODE["AUTO"], M.MAV_MODE_FLAG_SAFETY_ARMED, 100.0
        sched = decode_mission(s, missions[u.id])
        vl.seq = sched.visits[0].first_seq if sched.visits else 1
        vl.position = tuple(u.start)
        ty = s.type_of(u.id)
        recs[u.id] = Vehicle(u.id, vl, Tracker(u.id, sched, (ty.detect, ty.handle, ty.assess), targets.deadlines))
    vehicles = Vehicles(recs)
    clock = MissionClock(vehicles)
    clock.start(100.0)
    log = Log()
    missions_ops = MissionOps(vehicles, s, (47.397742, 8.545594, 488.0), log, clock, lambda: 0.0)
    placer = Placer(s, p, vehicles, targets, missions_ops, log, replanner=Replanner(inline=True))
    yield placer
    placer.close()
    for v in vehicles.values():
        v.link.close()
    for so in socks:
        so.close()


def test_progress_along_the_routes_keeps_an_answer_valid():
    assert _progressed((3, 4, 5), (4, 5)) and _progressed((3, 4, 5), (3, 4, 5)) and _progressed((3,), ())
    assert not _progressed((3, 4, 5), (5, 4)) and not _progressed((3, 4), (3, 4, 9))


def test_an_answer_is_taken_up_when_nothing_changed(run):
    run.ask_whole()
    assert run.whole_replans["asked"] == 1
    run.poll()
    wr = run.whole_replans
    assert wr["stale"] == 0 and wr["failed"] == 0 and wr["applied"] + wr["not_better"] == 1, wr


@pytest.mark.parametrize("change", ["lost", "placed", "added", "handed"])
def test_an_answer_is_dropped_when_the_fleet_changed_under_it(run, change):
    run.ask_whole()
    v1, v2 = run.vehicles[1], run.vehicles[2]
    if change == "lost":
        run.vehicles[3].lost = True
    elif change == "placed":
        run.targets.epochs[1] = 2
    elif change == "added":
        run.targets.add(9, (100.0, 100.0, 30.0), 300.0)
    else:                                   # an agent moved a target to another UAV's mission
        moved = next(x for x in (v1.tracker.schedule.visits + v2.tracker.schedule.visits))
        src, dst = (v1, v2) if moved in v1.tracker.schedule.visits else (v2, v1)
        keep = tuple(x for x in src.tracker.schedule.visits if x is not moved)
        src.tracker.set_schedule(replace(src.tracker.schedule, visits=keep))
        dst.tracker.set_schedule(replace(dst.tracker.schedule, visits=dst.tracker.schedule.visits + (moved,)))
    run.poll()
    assert run.whole_replans["stale"] == 1 and run.whole_replans["applied"] == 0
    assert all(run.missions.pending(u) is None for u in run.vehicles)


def test_the_insertion_is_applied_at_once(run):
    res = run.place([NewTarget(9, (120.0, 40.0, 30.0), 400.0, epoch=1)])
    uav, finish, late = res["placed"][9]
    assert not late and res["how"] == "insertion"
    assert any(x.target == 9 for x in run.missions.pending(uav).visits)
    assert run.targets.epochs[9] == 1
    assert run.log.routed == [([uav], "insertion (targets [9])")]      # the map is told, once


def test_a_placed_target_is_planned_with_the_work_its_autopilot_holds():
    """ArduCopter keeps whole seconds of hold (kept_work): a work time of 10.4 s is flown as 11 s, so
    the placement predicts, and the mission carries, 11 s (planned = flown), as the first plan does."""
    text = SCENARIO.replace("assess = 3.0", "assess = 3.4\nautopilot = \"ardupilot\"")
    for placer in _run(text):
        assert {u.work for u in placer.uavs()} == {11.0}
        res = placer.place([NewTarget(9, (120.0, 40.0, 30.0), 400.0, epoch=1)])
        uav, finish, _ = res["placed"][9]
        v = placer.missions.pending(uav).visit(9)
        assert v.hold == 11.0 and finish == pytest.approx(v.meta.start + 11.0, abs=1e-3)
        first = next(r for r in placer.plan.routes if r.schedule).schedule[0]
        assert first.end - first.start == pytest.approx(11.0)     # what the first plan planned with


def test_a_placed_target_waits_for_its_ready_time():
    """A scenario target re-placed (as for a lost UAV's orphan) keeps its ready time from the scenario."""
    text = SCENARIO.replace("position = [250, 250, 30]\ndeadline = 240.0",
                            "position = [250, 250, 30]\ndeadline = 400.0\nready = 150.0")
    for placer in _run(text):
        owner = next(v for v in placer.vehicles.values() if any(x.target == 5 for x in v.tracker.schedule.visits))
        owner.lost = True
        res = placer.place([NewTarget(5, (250.0, 250.0, 30.0), 400.0, epoch=2)])
        uav, finish, late = res["placed"][5]
        v = placer.missions.pending(uav).visit(5)
        assert not late and v.meta.start == pytest.approx(150.0) and finish == pytest.approx(150.0 + v.hold, abs=1e-3)
        assert v.wait == pytest.approx(150.0 - v.meta.arrival, abs=1e-3) and v.wait > 0
