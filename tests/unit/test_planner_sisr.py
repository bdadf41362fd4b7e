"""SISR ruin-and-recreate: its internal figures agree with the evaluator, its O(1) insertion
prices agree with re-scoring every place, and distance plans stay seeded (iteration-bounded)."""
import importlib.util
import math
from pathlib import Path

import pytest

from groundstation.planner import build, check, evaluate, plan
from groundstation.planner import sisr
from groundstation.planner.listsched import earliest_finish

ROOT = Path(__file__).resolve().parents[2]


def make(n, m, seed, end="loiter", stretch=1.3, clustered=False):
    spec = importlib.util.spec_from_file_location("mission_generate", ROOT / "missions" / "generate.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    return gen.make(f"s{n}", seed=seed, n_uavs=m, n_targets=n, size=150.0 * math.sqrt(n) + 200,
                    type_cycle=["fast", "heavy", "scout"], stretch=stretch, clustered=clustered, end=end)


@pytest.mark.parametrize("end", ["loiter", "return"])
def test_internal_figures_match_the_evaluator(end):
    inst = build(make(30, 3, 4, end=end, stretch=1.6))
    rr = sisr.RuinRecreate(inst, seed=2)
    rr.load(earliest_finish(inst))
    seen_late = seen_ok = 0
    for step in range(150):
        removed, _ = rr._ruin()
        rr._recreate(removed, lam=[0.05, 1.0, 30.0, 1e4][step % 4])
        p = evaluate(inst, rr.routes, with_paths=False)
        assert sorted(x for r in rr.routes for x in r) == list(range(inst.n))
        assert float(rr.rdist.sum()) == pytest.approx(p.total_distance, abs=1e-6)
        warp = float(rr.rwarp.sum())
        assert (warp == 0.0) == (p.total_tardiness == 0.0)
        seen_late += warp > 0
        seen_ok += warp == 0
    assert seen_late and seen_ok                # both kinds of plan were visited


@pytest.mark.parametrize("end", ["loiter", "return"])
def test_cheapest_insertion_agrees_with_rescoring_every_place(end, monkeypatch):
    monkeypatch.setattr(sisr, "BLINK", 0.0)
    inst = build(make(25, 3, 9, end=end, stretch=1.0))
    rr = sisr.RuinRecreate(inst, seed=1)
    lam = 3.0
    for trial in range(12):
        rr.load(earliest_finish(inst))
        removed, _ = rr._ruin()
        rr._recreate(removed[1:], lam)
        c = removed[0]
        base = float(rr.rdist.sum()) + lam * float(rr.rwarp.sum())
        saved = [r[:] for r in rr.routes]
        costs = {}
        for m in range(inst.m):
            for q in range(len(saved[m]) + 1):
                rr.routes = [r[:] for r in saved]
                rr.routes[m].insert(q, c)
                rr._refresh(m)
                costs[m, q] = float(rr.rdist.sum()) + lam * float(rr.rwarp.sum()) - base
                rr.routes[m] = saved[m][:]
                rr._refresh(m)
        rr.routes = [r[:] for r in saved]
        rr._unroute([c])
        m, q, dc = rr._best_place(c, lam)
        assert costs[m, q] == pytest.approx(min(costs.values()), abs=1e-6)
        assert dc == pytest.approx(costs[m, q], abs=1e-6)


def test_distance_plans_are_seeded_and_checked():
    sc = make(40, 4, 3, clustered=True)
    a = plan(sc, objective="distance", seed=7, max_iter=20000)
    b = plan(sc, objective="distance", seed=7, max_iter=20000)
    check(a, sc)
    assert a.feasible and [r.targets for r in a.routes] == [r.targets for r in b.routes]
    assert 0 <= a.best_at <= a.iterations
    greedy = evaluate(build(sc), earliest_finish(build(sc)), with_paths=False)
    assert a.total_distance <= greedy.total_distance


@pytest.mark.parametrize("end", ["loiter", "return"])
def test_state_after_accepted_and_undone_steps_equals_a_fresh_load(end):
    """Steps update the slot arrays in place (insertions touch only what changed, rejected or
    given-up steps are undone by a copy): after many of each, the arrays are what loading the
    same routes afresh computes."""
    inst = build(make(30, 4, 5, end=end, stretch=1.3))
    rr = sisr.RuinRecreate(inst, seed=3)
    rr._start(earliest_finish(inst))
    for it in range(400):
        rr._step(temp=[5.0, 0.5, 0.0][it % 3] * rr.scale, it=it)
    fresh = sisr.RuinRecreate(inst, seed=0)
    fresh.load(rr.routes)
    assert sorted(x for r in rr.routes for x in r) == list(range(inst.n))
    assert (rr.I == fresh.I).all()
    assert rr.F == pytest.approx(fresh.F, abs=1e-6)


def test_the_time_limit_counts_from_started():
    """plan() passes the moment before it built the instance: a budget already spent still
    yields a checked plan (the start plan), and runtime_s counts from that moment."""
    import time
    from groundstation.planner import solve
    sc = make(20, 2, 1)
    inst = build(sc)
    p = solve(inst, objective="distance", seed=0, time_limit=1.0, started=time.perf_counter() - 100.0)
    check(p, sc)
    assert p.runtime_s >= 100.0
