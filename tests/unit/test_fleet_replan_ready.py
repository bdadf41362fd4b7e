"""Re-plans in flight and ready times: a re-timed visit's wait is start - arrival from its new arrival
(start = max(arrival, ready), the evaluator's rule), it travels as the first plan's does (a NAV_DELAY
before the target waypoint), slack counts the waits that absorb a delay, and the array-priced
insertion chooses what re-timing every candidate route in full would choose (brute force)."""
from __future__ import annotations

import dataclasses
import random

import pytest

from groundstation import scenario as sc
from groundstation.fleet.replan import NewTarget, UavNow, insert_targets, reorder
from groundstation.missionplan import build_missions, decode_mission
from groundstation.planner import build, evaluate
from groundstation.planner import plan as make_plan
from swarmlink.flightmodel import path_time, shortest_path
from swarmlink.mavlink.items import mavlink as M
from swarmlink.mavlink.slackmeta import ARDUPILOT, MissionSchedule, MissionVisit, TargetMeta, decode, encode

ORIGIN = (47.397742, 8.545594, 488.0)
HEAD = ['[mission]', 'name = "ready-replan"', 'origin = { lat = 47.397742, lon = 8.545594, alt = 488.0 }', '',
        '[[uav_type]]', 'name = "quad"', 'cruise_speed = 10.0', 'max_accel = 2.0', 'detect = 3.0', 'handle = 4.0',
        'assess = 3.0']


def scenario(uavs, targets):
    """targets: {id: (position, deadline, ready)}."""
    return sc.loads("\n".join(HEAD + [f'\n[[uav]]\nid = {u}\ntype = "quad"\nstart = {list(p)}' for u, p in uavs.items()]
                              + [f'\n[[target]]\nid = {t}\nposition = {list(p)}\ndeadline = {d}\nready = {r}'
                                 for t, (p, d, r) in targets.items()]) + "\n", "ready.toml")


def at_start(s, missions):
    """Every UAV at its start, flying to its first target, at mission time 0."""
    out = []
    for u in s.uavs:
        sched = decode_mission(s, missions[u.id])
        seq = sched.visits[0].first_seq if sched.visits else 1
        out.append(UavNow(u.id, sched, seq, tuple(u.start), 0.0, 10.0, 2.0, 10.0))
    return out


def check_against_evaluator(s, uavs, upd, extra=()):
    """Every visit of every UAV (changed or not) has the evaluator's arrival, start, wait, end and slack."""
    full = dataclasses.replace(s, targets=tuple(s.targets) + tuple(extra))
    inst = build(full)
    scheds = {u.uav: upd.schedules.get(u.uav, u.schedule) for u in uavs}
    routes = [[inst.tindex(v.target) for v in scheds[uid].visits] for uid in inst.uav_ids]
    p = evaluate(inst, routes)
    waits = 0
    for r in p.routes:
        for want, got in zip(r.schedule, scheds[r.uav].visits):
            assert got.target == want.target
            m = got.meta
            assert m.arrival == pytest.approx(want.arrival, abs=1e-2)
            assert m.start == pytest.approx(want.start, abs=1e-2)
            assert got.wait == pytest.approx(want.start - want.arrival, abs=1e-2)
            assert m.start + got.hold == pytest.approx(want.end, abs=1e-2)
            if r.uav in upd.schedules:
                assert m.slack == pytest.approx(want.slack, abs=1e-2)
                assert m.latest_start == pytest.approx(want.latest_start, abs=1e-2)
            waits += got.wait > 0
    return waits


def delays(schedule):
    """{target: NAV_DELAY seconds} of the mission built from `schedule`."""
    items = encode(schedule, ORIGIN, ARDUPILOT)
    back = decode(items, ORIGIN)
    return {v.target: items[v.wait_seq].param1 for v in back.visits
            if v.wait_seq >= 0 and items[v.wait_seq].command == M.MAV_CMD_NAV_DELAY}


def test_a_visit_moved_later_keeps_no_old_wait_and_a_new_target_waits_for_its_ready():
    # A (ready 60) is reached at about 13 s: the first plan waits there ~47 s. C goes before A (its
    # detour is eaten by A's wait), so A's wait shrinks; D (ready 200) is appended and waits.
    s = scenario({1: (0.0, 0.0, 30.0)}, {1: ((100.0, 0.0, 30.0), 300.0, 60.0), 2: ((200.0, 0.0, 30.0), 300.0, 0.0)})
    p = make_plan(s, objective="deadline", solver="sa", seed=0, max_iter=500)
    assert [r.targets for r in p.routes] == [(1, 2)]
    uavs = at_start(s, build_missions(s, p))
    uavs = [UavNow(u.uav, u.schedule, u.schedule.visits[0].first_seq - 1, u.position, 0.0, 10.0, 2.0, 10.0)
            for u in uavs]     # at take-off: target 1 is still movable
    before = uavs[0].schedule.visit(1).wait
    assert before > 40.0
    new = [NewTarget(3, (50.0, 30.0, 30.0), 500.0, epoch=1), NewTarget(4, (250.0, 0.0, 30.0), 500.0, ready=200.0)]
    upd = insert_targets(uavs, new, readies={1: 60.0})
    got = upd.schedules[1]
    assert [v.target for v in got.visits] == [3, 1, 2, 4]
    a, d = got.visit(1), got.visit(4)
    assert 0.0 < a.wait < before and a.meta.start == pytest.approx(60.0)
    assert d.meta.start == pytest.approx(200.0) and d.wait > 0
    assert upd.placed[4].finish == pytest.approx(210.0)
    extra = (sc.Target(3, (50.0, 30.0, 30.0), 500.0), sc.Target(4, (250.0, 0.0, 30.0), 500.0, ready=200.0))
    assert check_against_evaluator(s, uavs, upd, extra) == 2
    assert delays(got) == {1: pytest.approx(a.wait, abs=1e-6), 4: pytest.approx(d.wait, abs=1e-6)}


def test_a_whole_replan_order_is_timed_with_its_waits():
    s = scenario({1: (0.0, 0.0, 30.0), 2: (0.0, 200.0, 30.0)},
                 {1: ((100.0, 0.0, 30.0), 400.0, 80.0), 2: ((200.0, 0.0, 30.0), 400.0, 0.0),
                  3: ((100.0, 200.0, 30.0), 400.0, 150.0), 4: ((200.0, 200.0, 30.0), 400.0, 0.0)})
    p = make_plan(s, objective="deadline", solver="sa", seed=0, max_iter=500)
    uavs = [UavNow(u.uav, u.schedule, 1, u.position, 0.0, 10.0, 2.0, 10.0)
            for u in at_start(s, build_missions(s, p))]     # at take-off: every visit movable
    own = {u.uav: [v.target for v in u.schedule.visits] for u in uavs}
    orders = {uid: list(reversed(o)) for uid, o in own.items()}
    upd = reorder(uavs, orders, {}, readies={1: 80.0, 3: 150.0})
    assert {uid: [v.target for v in sch.visits] for uid, sch in upd.schedules.items()} == \
        {uid: o for uid, o in orders.items() if o != own[uid]}
    check_against_evaluator(s, uavs, upd)


# -- brute force: every route re-timed in full for every candidate place ---------------------------
def sched(start, visits):
    vs = tuple(MissionVisit(meta=TargetMeta(target=t, deadline=d, slack=0.0, latest_start=0.0, start=0.0, arrival=0.0,
                                            version=1), position=p, hold=h, path=(p,)) for t, p, d, h in visits)
    return decode(encode(MissionSchedule(start=start, visits=vs), ORIGIN, ARDUPILOT), ORIGIN)


def fleet(rng, readies, uavs=3, per=4):
    out, tid = [], 1
    for u in range(1, uavs + 1):
        start = (rng.uniform(0, 400), rng.uniform(0, 400), 30.0)
        visits = []
        for _ in range(rng.randint(0, per)):
            visits.append((tid, (rng.uniform(0, 400), rng.uniform(0, 400), 30.0), rng.uniform(40.0, 300.0),
                           rng.choice([8.0, 12.0])))
            if rng.random() < 0.5:
                readies[tid] = rng.uniform(30.0, 250.0)
            tid += 1
        s = sched(start, visits)
        seq = s.visits[0].first_seq if s.visits else 1
        out.append(UavNow(u, s, seq, start, 0.0, rng.choice([8.0, 12.0]), rng.choice([2.0, 3.0]),
                          rng.choice([10.0, 15.0])))
    return out, tid


def _ends(u, route, readies):
    """(free time after the visit in progress, ends along `route`) with start = max(arrival, ready)."""
    fixed = u.schedule.visits[:1] if u.schedule.visits else ()
    t, pos = u.now, u.position
    for v in fixed:
        t = max(t + path_time(shortest_path(pos, v.position, ()), u.cruise_speed, u.max_accel),
                readies.get(v.target, 0.0)) + v.hold
        pos = v.position
    free, out = t, []
    for tid, p, hold, _, ready in route:
        t = max(t + path_time(shortest_path(pos, p, ()), u.cruise_speed, u.max_accel), ready) + hold
        out.append(t)
        pos = p
    return free, out


def brute(uavs, targets, readies):
    routes = {u.uav: [(v.target, v.position, v.hold, v.meta.deadline, readies.get(v.target, 0.0))
                      for v in u.schedule.visits[1:]] for u in uavs}
    out = []
    for nt in sorted(targets, key=lambda x: (x.deadline, x.target)):
        best = None
        for u in uavs:
            route = routes[u.uav]
            free, base_ends = _ends(u, route, readies)
            base = sum(max(0.0, e - r[3]) for e, r in zip(base_ends, route))
            base_end = base_ends[-1] if base_ends else free
            for i in range(len(route) + 1):
                cand = route[:i] + [(nt.target, nt.position, u.work, nt.deadline, nt.ready)] + route[i:]
                ends = _ends(u, cand, readies)[1]
                late = sum(max(0.0, e - r[3]) for e, r in zip(ends, cand)) - base
                key = (late > 1e-6, round(late, 3), round(ends[-1] - base_end, 3), ends[i], u.uav)
                if best is None or key < best[0]:
                    best = (key, u.uav, i, cand, ends[i], late)
        _, uid, i, cand, finish, late = best
        routes[uid] = cand
        out.append((nt.target, uid, late))
    return out, routes


@pytest.mark.parametrize("seed", range(12))
def test_array_pricing_with_ready_times_chooses_what_full_retiming_chooses(seed):
    rng = random.Random(1000 + seed)
    readies = {}
    uavs, tid = fleet(rng, readies)
    new = [NewTarget(tid + k, (rng.uniform(0, 400), rng.uniform(0, 400), 30.0), rng.uniform(60.0, 400.0), epoch=2,
                     ready=rng.choice([0.0, rng.uniform(50.0, 250.0)])) for k in range(3)]
    want, routes = brute(uavs, new, readies)
    upd = insert_targets(uavs, new, readies=readies)
    assert {t: (p.uav, p.late) for t, p in upd.placed.items()} == {t: (uid, late > 1e-6) for t, uid, late in want}
    for u in uavs:
        if u.uav not in upd.schedules:
            continue
        got = upd.schedules[u.uav].visits[1:]
        assert [v.target for v in got] == [r[0] for r in routes[u.uav]]
        ends = _ends(u, routes[u.uav], {**readies, **{t.target: t.ready for t in new}})[1]
        assert [v.meta.start + v.hold for v in got] == pytest.approx(ends, abs=1e-3)
        for v, r in zip(got, routes[u.uav]):
            assert v.meta.start >= r[4] - 1e-9 and v.wait == pytest.approx(v.meta.start - v.meta.arrival, abs=1e-6)
