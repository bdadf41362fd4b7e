"""The greedy descent after SISR: it leaves no single relocation that shortens the plan with
every deadline met (checked against the evaluator over every place), and never breaks one."""
import importlib.util
import math
from pathlib import Path

import pytest

from groundstation.planner import build, evaluate
from groundstation.planner import sisr
from groundstation.planner.descent import descend
from groundstation.planner.listsched import earliest_finish

ROOT = Path(__file__).resolve().parents[2]


def make(n, m, seed, end):
    spec = importlib.util.spec_from_file_location("mission_generate", ROOT / "missions" / "generate.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    return gen.make(f"d{n}", seed=seed, n_uavs=m, n_targets=n, size=150.0 * math.sqrt(n) + 200,
                    type_cycle=["fast", "heavy", "scout"], stretch=1.4, end=end)


@pytest.mark.parametrize("end", ["loiter", "return"])
def test_no_single_relocation_gains_after_descent(end):
    inst = build(make(14, 3, 6, end))
    start = earliest_finish(inst)
    before = evaluate(inst, start, with_paths=False)
    assert before.feasible
    rr = sisr.RuinRecreate(inst, seed=0)
    rr.load(start)
    gain = descend(rr)
    after = evaluate(inst, rr.routes, with_paths=False)
    assert after.feasible and sorted(x for r in rr.routes for x in r) == list(range(inst.n))
    assert gain > 0 and after.total_distance == pytest.approx(before.total_distance - gain, abs=1e-6)
    assert float(rr.rdist.sum()) == pytest.approx(after.total_distance, abs=1e-6)
    for c in range(inst.n):                     # every other place of every target: no feasible gain
        rest = [[x for x in r if x != c] for r in rr.routes]
        for m in range(inst.m):
            for q in range(len(rest[m]) + 1):
                cand = [r[:] for r in rest]
                cand[m].insert(q, c)
                p = evaluate(inst, cand, with_paths=False)
                assert not (p.feasible and p.total_distance < after.total_distance - 1e-6), (c, m, q)
