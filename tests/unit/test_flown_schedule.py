"""What is planned is what is flown: the planner plans the work time each UAV's autopilot really holds
(ArduCopter: a NAV_WAYPOINT hold is uint16 whole seconds; PX4: a float), the mission builder writes
exactly that, and a wait for a ready time travels as a NAV_DELAY (float seconds, relative, kept
by both autopilots) at the target, which the tracker does not count as work."""
from __future__ import annotations

import math

import pytest

from groundstation.fleet.prepare import autopilots_of, fleet_missions
from groundstation.fleet.track import Tracker
from groundstation.planner import check, plan
from groundstation.scenario import loads
from swarmlink.mavlink.autopilots import by_name, readback_difference
from swarmlink.mavlink.items import mavlink as M
from swarmlink.mavlink.slackmeta import decode, flavor_for, kept_work

from scenario_files import toml

def scenario(ready: float = 0.0):
    # work 2.4 + 3.3 + 1.1 = 6.8 s: ArduCopter holds 7 s (rounded up: never cut short), PX4 6.8 s
    return loads(toml("flown-unit", uavs={1: (0, 0, 30), 2: (400, 0, 30)},
                      targets={1: ((40, 30, 30), 400.0, {"ready": ready}), 2: ((360, 30, 30), 400.0, {"ready": ready}),
                               3: ((60, 90, 30), 400.0), 4: ((340, 90, 30), 400.0)},
                      autopilots={1: "ardupilot", 2: "px4"}, quad={"detect": 2.4, "handle": 3.3, "assess": 1.1}))


def target_waypoints(items, schedule):
    return {v.target: items[v.waypoint_seq] for v in schedule.visits}


def test_kept_work_is_each_autopilots_hold():
    assert kept_work("ardupilot", 6.8) == 7.0 and kept_work("ardupilot", 7.0) == 7.0
    assert kept_work("px4", 6.8) == pytest.approx(6.8)
    with pytest.raises(ValueError, match="unknown autopilot"):
        kept_work("betaflight", 1.0)


def test_the_plan_schedules_the_hold_the_mission_carries():
    s = scenario()
    p = plan(s, objective="time", seed=0, max_iter=2000)
    check(p, s)
    work = {1: 7.0, 2: 6.8}
    aps = autopilots_of(s)
    missions, sidecars = fleet_missions(s, p, aps)
    for r in p.routes:
        assert r.schedule, "each UAV takes the two targets on its side"
        flavor = flavor_for(aps[r.uav])
        back = decode(missions[r.uav], s.mission.origin, flavor, sidecars[r.uav])
        wps = target_waypoints(missions[r.uav], back)
        for v in r.schedule:
            assert v.end - v.start == pytest.approx(work[r.uav])
            assert wps[v.target].param1 == pytest.approx(v.end - v.start)      # the hold flown = the work planned
            assert back.visit(v.target).end == pytest.approx(v.end, abs=1e-3)   # planned end (ms metadata)


def test_a_wait_for_a_ready_time_is_a_nav_delay_at_the_target():
    s = scenario(ready=120.0)
    p = plan(s, objective="time", seed=0, max_iter=2000)
    check(p, s)
    aps = autopilots_of(s)
    missions, sidecars = fleet_missions(s, p, aps)
    seen = 0
    for r in p.routes:
        ap, items = aps[r.uav], missions[r.uav]
        assert ap.storage.first_refusal(items) is None                       # both keep NAV_DELAY
        stored = ap.storage.expected_download(items)
        assert readback_difference(ap.storage.expected_download(stored), stored, skip_home=ap.home_item) == ""
        back = decode(stored, s.mission.origin, flavor_for(ap), sidecars[r.uav])
        for v in r.schedule:
            mv = back.visit(v.target)
            if v.wait <= 0:
                assert mv.wait == 0.0 and items[mv.waypoint_seq - 1].command != M.MAV_CMD_NAV_DELAY
                continue
            seen += 1
            delay, arrive = items[mv.wait_seq], items[mv.wait_seq - 1]
            assert delay.command == M.MAV_CMD_NAV_DELAY and (delay.param2, delay.param3, delay.param4) == (-1, -1, -1)
            assert delay.param1 == pytest.approx(v.start - v.arrival, abs=1e-3)    # relative seconds, float
            assert mv.wait == pytest.approx(v.start - v.arrival, abs=1e-3)
            assert arrive.command == M.MAV_CMD_NAV_WAYPOINT and arrive.param1 == 0.0
            assert (arrive.x, arrive.y) == (items[mv.waypoint_seq].x, items[mv.waypoint_seq].y)
            assert mv.meta.arrival == pytest.approx(v.arrival, abs=1e-3) and mv.meta.start == pytest.approx(120.0)
            assert len(mv.path) == len(v.path)                                 # the arrival point is the wait's
    assert seen == 2, "both ready targets are reached before 120 s"


def test_the_tracker_starts_the_work_after_the_wait():
    s = scenario(ready=120.0)
    p = plan(s, objective="time", seed=0, max_iter=2000)
    aps = autopilots_of(s)
    missions, sidecars = fleet_missions(s, p, aps)
    r = p.route(1)
    v = next(x for x in r.schedule if x.wait > 0)
    sched = decode(missions[1], s.mission.origin, flavor_for(aps[1]), sidecars[1])
    mv = sched.visit(v.target)
    ty = s.type_of(1)
    tr = Tracker(uav=1, schedule=sched, times=(ty.detect, ty.handle, ty.assess), deadlines={v.target: 400.0})
    def mine(events):                                                    # (an earlier visit ends on the way)
        return [e for e in events if e[1]["target"] == v.target]
    assert mine(tr.current(mv.wait_seq - 1, v.arrival - 1.0)) == []
    assert tr.arrived(v.path[-1], v.arrival) == []                      # at the target, but waiting
    assert tr.current(mv.wait_seq, v.arrival) == [] and tr.arrived(v.path[-1], v.arrival + 1) == []
    assert tr.current(mv.waypoint_seq, v.start) == []
    ev = tr.arrived(v.path[-1], v.start)
    assert [k for k, _ in ev] == ["target_start", "activity"] and ev[0][1]["time"] == v.start
    done = tr.reached(mv.waypoint_seq, v.start + 7.0)[-1]
    assert done[0] == "target_done" and done[1]["planned_end"] == pytest.approx(v.end)
    assert math.isclose(done[1]["time"], done[1]["planned_end"], abs_tol=1e-6)


def test_no_wait_no_delay_item_and_sub_millisecond_waits_are_none():
    from dataclasses import replace

    from swarmlink.mavlink.slackmeta import ARDUPILOT_SCRIPT, WAIT_MIN, encode
    s = scenario()
    p = plan(s, objective="time", seed=0, max_iter=2000)
    missions, _ = fleet_missions(s, p, autopilots_of(s))
    assert all(it.command != M.MAV_CMD_NAV_DELAY for items in missions.values() for it in items)
    assert by_name("ardupilot").storage.first_refusal(missions[1]) is None
    sched = decode(missions[1], s.mission.origin, ARDUPILOT_SCRIPT)
    # NAV_DELAY needs param1 > 0 (0 or less means "until a time of day" to ArduPilot): a wait below
    # WAIT_MIN is none, one above it an item
    for wait, delays in ((WAIT_MIN / 2, 0), (WAIT_MIN * 2, 1)):
        one = replace(sched, visits=(replace(sched.visits[0], wait=wait),) + sched.visits[1:])
        items = encode(one, s.mission.origin, ARDUPILOT_SCRIPT)
        assert sum(it.command == M.MAV_CMD_NAV_DELAY for it in items) == delays


def test_the_agent_ends_a_wait_the_ready_time_has_outrun():
    from vehicle_agent.mission_edits import LATE_WAIT, MissionView, overdue_wait
    s = scenario(ready=120.0)
    p = plan(s, objective="time", seed=0, max_iter=2000)
    aps = autopilots_of(s)
    missions, sidecars = fleet_missions(s, p, aps)
    sched = decode(missions[1], s.mission.origin, flavor_for(aps[1]), sidecars[1])
    mv = next(x for x in sched.visits if x.wait > 0)
    view = MissionView(items=missions[1], schedule=sched, flavor=flavor_for(aps[1]), seq=mv.wait_seq)
    assert overdue_wait(view, mv.meta.start) is None                    # on time: the NAV_DELAY ends it
    assert overdue_wait(view, mv.meta.start + LATE_WAIT - 0.01) is None
    assert overdue_wait(view, mv.meta.start + LATE_WAIT) == mv.waypoint_seq   # arrived late: on to the work
    for seq in (mv.wait_seq - 1, mv.waypoint_seq):                      # flying there, or working: never
        assert overdue_wait(MissionView(items=missions[1], schedule=sched, seq=seq), mv.meta.start + 60) is None
