#!/usr/bin/env python3
"""Published VRPTW tables: our planner, PyVRP and OR-Tools against the best-known solutions.

    .venv/bin/python bench/vrptw.py                          # every kept instance, 60 s per solver
    .venv/bin/python bench/vrptw.py --only R1_10_1,C1_10_1 --budget 10
    .venv/bin/python bench/vrptw.py --per-group 3 --budget 60 # the first 3 of each group
    .venv/bin/python bench/vrptw.py --set gh1000 --part 1/2      # every other instance (two processes)

Instances: bench/data/ (see its README: the Gehring-Homberger 1000-customer sets as PyVRP's
Instances repository holds them, VRPLIB format, with their best-known .sol files; Solomon's text
format is read too). Each becomes a scenario: the depot is every UAV's start and home (mission
end "return"), one UAV type of unit speed and no acceleration limit whose detect + handle +
assess is the service time, the capacity and the depot's due date as its endurance, a
customer's ready time as `ready`, its due date (the latest start of service) + service time as
`deadline`, its demand as `demand`; the fleet as the file gives it. Distances and durations
follow the table's convention (DIMACS: Euclidean, truncated to one decimal). Objective: total
distance, vehicles not counted; time windows hard. Our figure is the evaluator's; PyVRP reads the
same file with the same rounding; OR-Tools gets the same integer (x10) matrix.
"""
from __future__ import annotations

import argparse
import importlib.util
import dataclasses
import gzip
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from groundstation.planner import build, evaluate, solve  # noqa: E402
from groundstation.scenario import Mission, Origin, Scenario, Target, Uav, UavType  # noqa: E402

DATA = ROOT / "bench" / "data"
ORIGIN = Origin(lat=47.397742, lon=8.545594, alt=488.0)


@dataclasses.dataclass
class Vrptw:
    name: str
    vehicles: int
    capacity: float
    xy: np.ndarray          # (N+1, 2), row 0 the depot
    demand: np.ndarray
    ready: np.ndarray
    due: np.ndarray
    service: np.ndarray
    bks: float | None


def _text(path: Path) -> str:
    raw = path.read_bytes()
    return (gzip.decompress(raw) if path.suffix == ".gz" else raw).decode()


def read_vrplib(path: Path) -> Vrptw:
    """A VRPLIB VRPTW file (NODE_COORD, DEMAND, TIME_WINDOW, optional SERVICE_TIME sections)."""
    head: dict[str, str] = {}
    sec: dict[str, list[list[float]]] = {}
    cur = None
    for line in _text(path).splitlines():
        line = line.strip()
        if not line or line == "EOF":
            continue
        if line.endswith("_SECTION"):
            cur = line[:-len("_SECTION")]
            sec[cur] = []
        elif ":" in line and cur is None:
            k, v = line.split(":", 1)
            head[k.strip()] = v.strip()
        elif cur is not None:
            sec[cur].append([float(x) for x in line.split()])
    coords = np.array(sec["NODE_COORD"])[:, 1:]
    n1 = len(coords)
    service = np.full(n1, float(head.get("SERVICE_TIME", 0.0)))
    if "SERVICE_TIME" in sec:
        service = np.array(sec["SERVICE_TIME"])[:, 1]
    depot = int(sec["DEPOT"][0][0]) - 1
    if depot != 0:
        raise ValueError(f"{path}: depot must be node 1")
    service[0] = 0.0
    tw = np.array(sec["TIME_WINDOW"])
    name = head.get("NAME", path.name.split(".")[0])
    return Vrptw(name, int(head["VEHICLES"]), float(head["CAPACITY"]), coords,
                 np.array(sec["DEMAND"])[:, 1], tw[:, 1], tw[:, 2], service, best_known(path))


def read_solomon(path: Path) -> Vrptw:
    """Solomon's text format: name, VEHICLE NUMBER CAPACITY, then one customer per line
    (CUST NO., XCOORD., YCOORD., DEMAND, READY TIME, DUE DATE, SERVICE TIME), depot first."""
    lines = [x.split() for x in _text(path).splitlines() if x.strip()]
    k = next(i for i, x in enumerate(lines) if x and x[0].upper() == "NUMBER")
    veh, cap = int(lines[k + 1][0]), float(lines[k + 1][1])
    rows = np.array([[float(v) for v in x] for x in lines[k + 2:] if len(x) == 7 and x[0].isdigit()])
    return Vrptw(lines[0][0], veh, cap, rows[:, 1:3], rows[:, 3], rows[:, 4], rows[:, 5], rows[:, 6],
                 best_known(path))


def best_known(path: Path) -> float | None:
    """The `Cost` line of the .sol file beside the instance, else its row in the folder's
    best-known.csv (instance,distance), else None."""
    name = path.name.split(".")[0]
    sol = path.with_name(name + ".sol")
    if sol.exists():
        for line in sol.read_text().splitlines():
            if line.lower().startswith("cost"):
                return float(line.split()[-1])
    table = path.with_name("best-known.csv")
    if table.exists():
        for line in table.read_text().splitlines()[1:]:
            k, _, v = line.partition(",")
            if k.strip() == name:
                return float(v)
    return None


def dimacs(x: np.ndarray) -> np.ndarray:
    return np.floor(10.0 * x + 1e-9) / 10.0


def scenario(v: Vrptw) -> Scenario:
    s = float(np.max(v.service[1:]))
    if not np.allclose(v.service[1:], s):
        raise ValueError(f"{v.name}: one service time per instance is what a UAV type can hold")
    typ = UavType("vehicle", cruise_speed=1.0, max_accel=1e9, detect=s / 2, handle=s / 4, assess=s / 4,
                  endurance=float(v.due[0]), capacity=v.capacity)
    depot = (float(v.xy[0, 0]), float(v.xy[0, 1]), 0.0)
    uavs = tuple(Uav(id=k + 1, type="vehicle", start=depot) for k in range(v.vehicles))
    targets = tuple(Target(id=i, position=(float(v.xy[i, 0]), float(v.xy[i, 1]), 0.0),
                           deadline=float(v.due[i] + v.service[i]), ready=float(v.ready[i]), demand=float(v.demand[i]))
                    for i in range(1, len(v.xy)))
    return Scenario(mission=Mission(name=v.name, origin=ORIGIN, end="return"), uav_types=(typ,), uavs=uavs,
                    targets=targets, source=v.name)


def instance(v: Vrptw):
    """The planner's arrays with the table's rounding: distances truncated to one decimal, and
    durations equal to them (unit speed, no acceleration limit)."""
    inst = build(scenario(v))
    d, rd = dimacs(inst.dist), dimacs(inst.ret_dist)
    return dataclasses.replace(inst, dist=d, fly=np.repeat(d[None], inst.fly.shape[0], axis=0), ret_dist=rd,
                               ret_fly=rd.copy(), _rows={})


def run_ours(v: Vrptw, budget: float, seed: int) -> tuple[float, bool, float]:
    t = time.perf_counter()
    inst = instance(v)
    p = solve(inst, objective="distance", solver="sa", seed=seed, time_limit=budget, started=t)
    q = evaluate(inst, [[inst.tindex(x) for x in r.targets] for r in sorted(p.routes, key=lambda r: r.uav)],
                 objective="distance", with_paths=False)
    return round(q.total_distance, 1), q.feasible, time.perf_counter() - t   # legs of one decimal each


def to_vrplib(v: Vrptw) -> str:
    """The instance as VRPLIB text (how PyVRP reads a Solomon file: the same numbers)."""
    n1 = len(v.xy)
    rows = [f"NAME : {v.name}", "TYPE : VRPTW", f"DIMENSION : {n1}", f"VEHICLES : {v.vehicles}",
            f"CAPACITY : {v.capacity:g}", "EDGE_WEIGHT_TYPE : EUC_2D", "NODE_COORD_SECTION"]
    rows += [f"{i + 1} {v.xy[i, 0]:g} {v.xy[i, 1]:g}" for i in range(n1)]
    rows += ["DEMAND_SECTION"] + [f"{i + 1} {v.demand[i]:g}" for i in range(n1)]
    rows += ["TIME_WINDOW_SECTION"] + [f"{i + 1} {v.ready[i]:g} {v.due[i]:g}" for i in range(n1)]
    rows += ["SERVICE_TIME_SECTION"] + [f"{i + 1} {v.service[i]:g}" for i in range(n1)]
    rows += ["DEPOT_SECTION", "1", "-1", "EOF"]
    return "\n".join(rows) + "\n"


def run_pyvrp(path: Path, v: Vrptw, budget: float, seed: int) -> tuple[float, bool, float]:
    import pyvrp
    from pyvrp.stop import MaxRuntime
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / (v.name + ".vrp")
        f.write_text(_text(path) if ".vrp" in path.name else to_vrplib(v))
        data = pyvrp.read(f, round_func="dimacs")
    t = time.perf_counter()
    res = pyvrp.solve(data, stop=MaxRuntime(budget), seed=seed, display=False)
    return res.best.distance() / 10.0, res.best.is_feasible(), time.perf_counter() - t


def run_ortools(v: Vrptw, budget: float) -> tuple[float, bool, float]:
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2
    n1 = len(v.xy)
    d = np.floor(10.0 * np.linalg.norm(v.xy[:, None] - v.xy[None], axis=2) + 1e-9).astype(np.int64)
    svc = np.round(10 * v.service).astype(np.int64)
    mgr = pywrapcp.RoutingIndexManager(n1, v.vehicles, 0)
    rt = pywrapcp.RoutingModel(mgr)
    dcb = rt.RegisterTransitMatrix(d.tolist())
    rt.SetArcCostEvaluatorOfAllVehicles(dcb)
    tcb = rt.RegisterTransitMatrix((d + svc[:, None]).tolist())
    horizon = int(10 * v.due[0])
    rt.AddDimension(tcb, horizon, horizon, False, "time")
    td = rt.GetDimensionOrDie("time")
    for i in range(1, n1):
        td.CumulVar(mgr.NodeToIndex(i)).SetRange(int(10 * v.ready[i]), int(10 * v.due[i]))
    for k in range(v.vehicles):
        td.CumulVar(rt.End(k)).SetRange(0, horizon)
    ccb = rt.RegisterUnaryTransitVector([int(x) for x in v.demand])
    rt.AddDimensionWithVehicleCapacity(ccb, 0, [int(v.capacity)] * v.vehicles, True, "load")
    p = pywrapcp.DefaultRoutingSearchParameters()
    p.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PARALLEL_CHEAPEST_INSERTION
    p.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    p.time_limit.FromMilliseconds(int(budget * 1000))
    t = time.perf_counter()
    sol = rt.SolveWithParameters(p)
    if sol is None:
        return math.inf, False, time.perf_counter() - t
    return sol.ObjectiveValue() / 10.0, True, time.perf_counter() - t


def group(name: str) -> str:
    """R1_10_1 -> R1 (Gehring-Homberger); RC105 -> RC1 (Solomon)."""
    return name.split("_")[0] if "_" in name else name[:-2]


def files(only: str | None, per_group: int | None, folder: str | None = None) -> list[Path]:
    out = [p for ext in ("vrp.gz", "vrp", "txt.gz", "txt") for p in sorted(DATA.glob(f"*/*.{ext}"))]
    if folder:
        out = [p for p in out if p.parent.name == folder]
    stem = lambda p: p.name.split(".")[0]  # noqa: E731
    key = lambda p: (p.parent.name, group(stem(p)), int(stem(p).split("_")[-1]) if "_" in p.name  # noqa: E731
                     else int(stem(p)[-2:]), p.name)
    out.sort(key=key)
    if only:
        names = set(only.split(","))
        out = [p for p in out if stem(p) in names]
    if per_group:
        seen: dict[str, int] = {}
        keep = []
        for p in out:
            g = p.parent.name + "/" + group(stem(p))
            seen[g] = seen.get(g, 0) + 1
            if seen[g] <= per_group:
                keep.append(p)
        out = keep
    return out


def share(paths: list[Path], part: str) -> list[Path]:
    """The K-th of every N paths for part "K/N" (in the groups' order, so each part gets about as
    many of each group)."""
    k, _, n = part.partition("/")
    if not (k.isdigit() and n.isdigit() and 1 <= int(k) <= int(n)):
        raise ValueError(f"--part wants K/N with 1 <= K <= N, got {part!r}")
    return paths[int(k) - 1::int(n)]


def warm_up() -> None:
    """Compile (or load from numba's cache) the search kernels before any timed run."""
    from groundstation.planner.listsched import earliest_finish
    from groundstation.planner.sisr import RuinRecreate
    spec = importlib.util.spec_from_file_location("mission_generate", ROOT / "missions" / "generate.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    inst = build(gen.make("warm", seed=1, n_uavs=3, n_targets=40, size=1000.0, type_cycle=["fast"], stretch=2.0))
    RuinRecreate(inst, seed=0).run(earliest_finish(inst), time_limit=None, max_iter=300)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--budget", type=float, default=60.0, help="seconds per solver per instance (default 60)")
    ap.add_argument("--only", help="comma-separated instance names (e.g. R1_10_1,C1_10_1)")
    ap.add_argument("--per-group", type=int, help="only the first N instances of each group")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", dest="folder", help="one folder of bench/data only (gh1000, solomon)")
    ap.add_argument("--no-anchors", action="store_true", help="ours only (no PyVRP, no OR-Tools)")
    ap.add_argument("--part", default="1/1", metavar="K/N",
                    help="only the K-th of every N instances (N processes, each its share, every solver per "
                         "instance one after another so that all three see the same load)")
    ap.add_argument("--combine", nargs="+", metavar="FILE",
                    help="solve nothing: the group means over the instance rows of these earlier outputs")
    a = ap.parse_args()
    if a.combine:
        return summary(combine(a.combine))
    try:
        todo = share(files(a.only, a.per_group, a.folder), a.part)
    except ValueError as e:
        ap.error(str(e))
    warm_up()
    print(f"# VRPTW tables: distance (DIMACS, one decimal), gap to best-known; {a.budget:g} s per solver; "
          f"part {a.part}; load average at start {os.getloadavg()[0]:.2f} (`load`: at the end of each row)")
    print(f"{'instance':>10} {'n':>5} {'veh':>4} {'bks':>10} {'ours':>10} {'gap%':>7} {'pyvrp':>10} {'gap%':>7} "
          f"{'ortools':>10} {'gap%':>7}  feasible(o/p/t) load")
    gaps: dict[str, dict[str, list[float]]] = {}
    for path in todo:
        v = read_vrplib(path) if ".vrp" in path.name else read_solomon(path)
        row = {"ours": run_ours(v, a.budget, a.seed)}
        if not a.no_anchors:
            row["pyvrp"] = run_pyvrp(path, v, a.budget, a.seed)
            row["ortools"] = run_ortools(v, a.budget)
        text = line(v, row)
        print(text, flush=True)
        add(gaps, text)
    summary(gaps)


SOLVERS = ("ours", "pyvrp", "ortools")


def line(v: Vrptw, row: dict[str, tuple[float, bool, float]]) -> str:
    """One instance's printed row: distance and gap per solver (nan: none or infeasible), whether
    each plan is feasible, the load average. `add` reads it back."""
    cells = []
    for k in SOLVERS:
        dist, ok, _ = row.get(k, (math.nan, False, 0.0))
        gap = 100.0 * (dist - v.bks) / v.bks if v.bks and ok else math.nan
        cells.append(f"{dist:10.1f} {gap:7.2f}")
    flags = "/".join("y" if row.get(k, (0, False))[1] else "n" for k in SOLVERS)
    bks = f"{v.bks:10.1f}" if v.bks else f"{'-':>10}"
    return (f"{v.name:>10} {len(v.xy) - 1:5d} {v.vehicles:4d} {bks} {' '.join(cells)}  {flags:>15} "
            f"{os.getloadavg()[0]:.2f}")


def add(gaps: dict[str, dict[str, list[float]]], text: str) -> None:
    """The finite gaps of a row printed by `line` into gaps[group][solver] (other lines: nothing)."""
    f = text.split()
    if len(f) < 11 or text.startswith("#") or not f[1].isdigit():
        return
    for k, col in zip(SOLVERS, (5, 7, 9)):
        if f[col] != "nan":
            gaps.setdefault(group(f[0]), {}).setdefault(k, []).append(float(f[col]))


def combine(paths: list[str]) -> dict[str, dict[str, list[float]]]:
    """The gaps of the instance rows printed by earlier runs (e.g. the parts of a --part run)."""
    gaps: dict[str, dict[str, list[float]]] = {}
    for path in paths:
        for text in Path(path).read_text().splitlines():
            add(gaps, text)
    return gaps


def summary(gaps: dict[str, dict[str, list[float]]]) -> None:
    print()
    print(f"{'group':>10} {'count':>5} {'ours gap%':>10} {'pyvrp gap%':>11} {'ortools gap%':>13}")
    widths = (("ours", 10), ("pyvrp", 11), ("ortools", 13))
    allg: dict[str, list[float]] = {}
    for g, d in gaps.items():
        for k, xs in d.items():
            allg.setdefault(k, []).extend(xs)
        print(f"{g:>10} {len(d.get('ours', [])):5d} " + " ".join(
            f"{np.mean(d[k]) if d.get(k) else math.nan:{w}.2f}" for k, w in widths))
    if allg:
        print(f"{'all':>10} {len(allg.get('ours', [])):5d} " + " ".join(
            f"{np.mean(allg[k]) if allg.get(k) else math.nan:{w}.2f}" for k, w in widths))


if __name__ == "__main__":
    main()
