"""`swarm plan`: allocate and schedule targets to UAVs, with slack margins."""
from __future__ import annotations

import argparse
import sys

from groundstation.commands.common import (BAD_INPUT, FAILED, CliError, add_json, add_plan, check_iterations,
                                           print_json, progress)

HELP = "allocate and schedule targets to UAVs, with slack margins"
DESCRIPTION = """Allocate the scenario's targets to its UAVs and schedule them (the paper's centralized
step), around obstacles, with every deadline a hard constraint when that is possible; print each
UAV's schedule with the slack margin it may spend before each target without breaking a deadline.

objectives: time (min makespan), distance (min total flight distance), flexibility (max the
paper's collaboration flexibility, eqs. 8-12), weighted (alpha x tardiness + beta x distance -
gamma x flexibility, the paper's cost). solvers: sa (simulated annealing, anytime), milp (exact,
HiGHS; small instances), list (list scheduling, the paper's baseline).

Exit status: 0 when every deadline is met, 1 when the plan is late (reported as infeasible),
2 on a bad scenario or argument."""


def register(p: argparse.ArgumentParser) -> None:
    from groundstation.planner import SOLVERS

    p.add_argument("scenario", metavar="SCENARIO", help="scenario file, or the name of a shipped one (demo, sn1..sn5, "
                   "stress)")
    add_plan(p, seed=0, objective="time", iterations=None, objective_help="what to optimize (default: time)",
             iterations_help="stop the annealer after N moves instead of a time budget "
                             "(reproducible)")
    p.add_argument("--solver", choices=SOLVERS, default="sa", help="sa | milp | list (default: sa)")
    p.add_argument("--time-limit", type=float, default=None, metavar="S",
                   help="solver budget in seconds (default: scaled to the instance; sa 1.5 s for SN/demo, "
                        "milp 10 s)")
    p.add_argument("--alpha", type=float, default=1.0, metavar="W", help="weighted: weight of total tardiness (s)")
    p.add_argument("--beta", type=float, default=None, metavar="W",
                   help="weighted: weight of total distance (m), default 0.1")
    p.add_argument("--gamma", type=float, default=None, metavar="W",
                   help="weighted: weight of flexibility (s), default 0.5")
    add_json(p, "the plan (keys in docs/cli.md)")
    p.add_argument("--plot", metavar="FILE.png", help="write a route map and a Gantt chart with slack")


def table(plan, scenario) -> str:
    phase = {"on_time": " (on time: the weighted cost among on-time plans)",
             "least_late": " (least late: no on-time plan found)"}.get(plan.phase, "")
    lines = [f"plan {scenario.mission.name}: objective {plan.objective}{phase}, solver {plan.solver} ({plan.status}"
             + (f", gap {plan.gap:.2%}" if plan.gap else "") + ")",
             f"  {'feasible' if plan.feasible else 'INFEASIBLE: late ' + str(list(plan.late_targets))}; "
             f"makespan {plan.makespan:.1f} s, distance {plan.total_distance:.1f} m, "
             f"tardiness {plan.total_tardiness:.1f} s, flexibility {plan.flexibility:.1f}; "
             f"{plan.iterations} iterations, best at {plan.best_at}, {plan.runtime_s:.2f} s", ""]
    hdr = f"  {'uav':>3} {'target':>6} {'arrive':>8} {'start':>8} {'end':>8} {'deadline':>8} {'slack':>7}  legs"
    lines.append(hdr)
    for r in plan.routes:
        typ = scenario.type_of(r.uav).name
        if not r.schedule:
            lines.append(f"  {r.uav:>3} {'-':>6}   (idle, {typ})")
        for v in r.schedule:
            mark = " LATE" if v.late else ""
            lines.append(f"  {r.uav:>3} {v.target:>6} {v.arrival:8.1f} {v.start:8.1f} {v.end:8.1f} "
                         f"{v.deadline:8.1f} {v.slack:7.1f}  {len(v.path)}{mark}")
        lines.append(f"  {'':>3} {'':>6} {typ}: {len(r.schedule)} targets, {r.distance:.1f} m, done at {r.end:.1f} s")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from groundstation.planner import DEFAULT_BETA, DEFAULT_GAMMA, check, default_budget, plan
    from groundstation.scenario import load, shipped

    say = progress(args)
    sc = load(shipped.resolve(args.scenario))
    if not sc.targets:
        raise CliError(f"{args.scenario}: no targets to plan", BAD_INPUT)
    if args.time_limit is not None and args.time_limit <= 0:
        raise CliError(f"--time-limit must be positive, got {args.time_limit}", BAD_INPUT)
    check_iterations(args.iterations)
    budget = args.time_limit if args.time_limit is not None else default_budget(len(sc.targets), args.solver)
    budget_text = ("" if args.solver == "list" else f", budget {args.iterations} moves"
                   if args.iterations is not None and args.solver == "sa" else f", budget {budget:g} s")
    say(f"swarm plan: {sc.mission.name}: {len(sc.targets)} targets, {len(sc.uavs)} UAVs, "
        f"{len(sc.obstacles)} obstacles; solver {args.solver}, objective {args.objective}{budget_text}")
    try:
        p = plan(sc, objective=args.objective, solver=args.solver, seed=args.seed, time_limit=args.time_limit,
                 alpha=args.alpha, beta=DEFAULT_BETA if args.beta is None else args.beta,
                 gamma=DEFAULT_GAMMA if args.gamma is None else args.gamma, max_iter=args.iterations)
    except ValueError as e:
        raise CliError(str(e), BAD_INPUT) from None
    except RuntimeError as e:
        raise CliError(str(e), FAILED) from None
    check(p, sc)
    if args.plot:
        from groundstation.planner.plot import plot_plan
        try:
            plot_plan(p, sc, args.plot)
        except OSError as e:
            raise CliError(f"cannot write {args.plot}: {e.strerror or e}", FAILED) from None
        say(f"swarm plan: wrote {args.plot}")
    if args.json:
        print_json(p.to_dict())
    else:
        print(table(p, sc))
    if not p.feasible:
        print(f"swarm plan: infeasible: {len(p.late_targets)} target(s) miss their deadline "
              f"({p.total_tardiness:.1f} s late in total)", file=sys.stderr)
        return FAILED
    return 0
