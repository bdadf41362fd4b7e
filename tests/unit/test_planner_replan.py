"""Re-planning keeps committed work first and re-allocates the rest (lost UAVs, new targets)."""
import pytest

from groundstation.planner import FleetState, InfeasibleError, check, plan, replan
from groundstation.scenario import Target, load


def _state_at(sc, p, t):
    """Where the plan puts everyone at time t: done targets, the next target committed."""
    pos, done, committed = {}, set(), {}
    for r in p.routes:
        pos[r.uav] = sc.uav(r.uav).start
        for v in r.schedule:
            if v.end <= t:
                done.add(v.target)
                pos[r.uav] = v.path[-1]
            else:
                committed[v.target] = r.uav
                break
    return pos, frozenset(done), committed


def test_replan_keeps_committed_and_reallocates_a_lost_uavs_work():
    sc = load("missions/demo.toml")
    p = plan(sc, max_iter=20000)
    pos, done, committed = _state_at(sc, p, 50.0)
    lost_work = [t for t in p.route(2).targets if t not in done]
    st = FleetState(time=50.0, positions=pos, done=done, committed=committed, lost=frozenset({2}),
                    new_targets=(Target(99, (400.0, 700.0, 30.0), 600.0),))
    q = replan(sc, st, previous=p, max_iter=20000, time_limit=None)
    check(q)
    assert 2 not in {r.uav for r in q.routes}
    planned = [t for r in q.routes for t in r.targets]
    assert sorted(planned) == sorted({t.id for t in sc.targets} - set(done) | {99})
    assert set(lost_work) <= set(planned)
    for tid, uid in committed.items():
        if uid != 2:
            assert q.route(uid).targets[0] == tid
    for r in q.routes:
        assert all(v.arrival >= 50.0 for v in r.schedule)


def test_replan_errors_are_clear():
    sc = load("missions/sn1.toml")
    with pytest.raises(InfeasibleError):
        replan(sc, FleetState(time=10.0, positions={}, lost=frozenset({1, 2})))
    with pytest.raises(ValueError, match="position"):
        replan(sc, FleetState(time=10.0, positions={1: (0.0, 0.0, 30.0)}))
    with pytest.raises(ValueError, match="already a target"):
        replan(sc, FleetState(time=0.0, positions={1: (0, 0, 30), 2: (0, 0, 30)},
                              new_targets=(Target(1, (5.0, 5.0, 30.0), 100.0),)))


def test_replan_with_everything_done_is_empty_and_consistent():
    sc = load("missions/sn1.toml")
    st = FleetState(time=100.0, positions={1: (0.0, 0.0, 30.0), 2: (10.0, 0.0, 30.0)},
                    done=frozenset(t.id for t in sc.targets))
    q = replan(sc, st)
    check(q)
    assert all(not r.targets for r in q.routes) and q.feasible
