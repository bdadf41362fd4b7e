#!/usr/bin/env python3
"""The paper's Tables 1-3 on our SN1-SN5 analogues (missions/sn1..sn5.toml).

    .venv/bin/python bench/paper_tables.py              # seeded, iteration-bounded annealing (~1 min)
    .venv/bin/python bench/paper_tables.py --iters 400000 --milp-flex 60

Table 1: minimum total time (annealer; the MILP's proven optimum beside it). Table 2: minimum
total distance against minimum time (improvement in distance, penalty in time). Table 3: maximum
flexibility against the list-scheduling baseline. All figures come from the evaluator.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from groundstation.planner import plan  # noqa: E402
from groundstation.scenario import load  # noqa: E402

NAMES = ["sn1", "sn2", "sn3", "sn4", "sn5"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--iters", type=int, default=200_000, help="annealer moves per run (default 200000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--milp-flex", type=float, default=0.0, metavar="S",
                    help="also run the compact MILP for flexibility with this time limit")
    a = ap.parse_args()
    res = {}
    for name in NAMES:
        sc = load(ROOT / "missions" / f"{name}.toml")
        r = {"sc": sc}
        for obj in ("time", "distance", "flexibility"):
            t = time.perf_counter()
            r[obj] = plan(sc, objective=obj, solver="sa", seed=a.seed, max_iter=a.iters)
            r[obj + "_s"] = time.perf_counter() - t
        r["milp_time"] = plan(sc, objective="time", solver="milp", time_limit=60)
        r["milp_distance"] = plan(sc, objective="distance", solver="milp", time_limit=60)
        r["list"] = plan(sc, objective="flexibility", solver="list")
        if a.milp_flex:
            r["milp_flex"] = plan(sc, objective="flexibility", solver="milp", time_limit=a.milp_flex)
        res[name] = r

    print("Table 1. Optimization for minimum total time (s)")
    print(f"{'Ex.':<5} {'# nodes':>7} {'Total time':>10} {'Best at (#)':>11} {'Total #':>8} {'Exec (s)':>8} "
          f"{'MILP opt':>9} {'MILP s':>7} {'SA=opt':>6}")
    for name, r in res.items():
        p, m = r["time"], r["milp_time"]
        print(f"{name.upper():<5} {4 * len(r['sc'].targets):>7} {p.makespan:10.1f} {p.best_at:>11,} "
              f"{p.iterations:>8,} {r['time_s']:8.2f} {m.makespan:9.1f} {m.runtime_s:7.2f} "
              f"{str(abs(p.makespan - m.makespan) < 1e-6 and m.status == 'optimal'):>6}")
    print()
    print("Table 2. Optimization for minimum total distance (m) and the time it costs (s)")
    print(f"{'Ex.':<5} {'Min.dist: dist':>14} {'time':>7} {'Min.time: dist':>14} {'time':>7} "
          f"{'Improv. dist %':>14} {'time %':>7} {'MILP dist':>9}")
    for name, r in res.items():
        d, t = r["distance"], r["time"]
        imp_d = 100 * (t.total_distance - d.total_distance) / t.total_distance
        imp_t = 100 * (d.makespan - t.makespan) / t.makespan
        print(f"{name.upper():<5} {d.total_distance:14.1f} {d.makespan:7.1f} {t.total_distance:14.1f} "
              f"{t.makespan:7.1f} {imp_d:14.1f} {imp_t:7.1f} {r['milp_distance'].total_distance:9.1f}")
    print()
    print("Table 3. Optimization for maximum flexibility (s of overlap, eqs. 8-12)")
    extra = f" {'MILP flex':>9} {'gap':>6}" if a.milp_flex else ""
    print(f"{'Ex.':<5} {'Max. flex.':>10} {'Init. flex.':>11} {'Improv. %':>9} {'Total time':>10} "
          f"{'Total dist.':>11} {'feasible':>8}{extra}")
    for name, r in res.items():
        f, b = r["flexibility"], r["list"]
        imp = 100 * (f.flexibility - b.flexibility) / b.flexibility if b.flexibility > 0 else float("inf")
        line = (f"{name.upper():<5} {f.flexibility:10.1f} {b.flexibility:11.1f} {imp:9.1f} {f.makespan:10.1f} "
                f"{f.total_distance:11.1f} {str(f.feasible):>8}")
        if a.milp_flex:
            mf = r["milp_flex"]
            line += f" {mf.flexibility:9.1f} {mf.gap if mf.gap is not None else 0:6.2f}"
        print(line)
    print()
    print("Init. flex. = list scheduling (earliest deadline first, each target to the UAV finishing it first).")


if __name__ == "__main__":
    main()
