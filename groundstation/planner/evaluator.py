"""The single source of truth for every figure of a plan; every solver is scored here.

Model (design.md section 1, the paper's eqs. 1-12, written down once):
- UAV m leaves its start at `ready[m]` (0 at mission start) and flies each leg with the flight
  model's time `fly`; at target j it may wait `w_j` (planned idle time), then detect, handle and
  assess take its type's fixed times W_m: start_j = arrival_j + w_j, end_j = start_j + W_m.
- Distance = flight distance (around obstacles); the leg home counts only for mission end
  "return", which also ends that UAV's time there.
- Tardiness = sum over targets of max(0, end - deadline) (the paper's penalty term, clamped);
  an end less than LATE_TOL = 1 ms past its deadline counts as on time.
- Slack before target j: raw_j = min over k >= j (in the same route) of
  (deadline_k - end_k + sum of waits strictly between j and k), latest_start_j = start_j + raw_j,
  slack_j = max(0, w_j + raw_j): delay before j first eats j's own wait, then the later waits.
- Flexibility (eqs. 8-12, overlap length of eq. 8): for each pair of consecutive visits i -> j of
  UAV m (i = its start for the first visit), window [end_i, start_j]; for each target k not owned
  by m with i or j in SetC_k (instance.FLEX_K nearest targets of k), add the overlap length of that
  window with [deadline_k - W_m, deadline_k] (W_m: the time m itself would need for k's work).
- Objective scalars (`cost`): time = makespan, distance = total distance, flexibility = -flexibility,
  weighted = alpha * tardiness + beta * distance - gamma * flexibility (the paper's cost).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from groundstation.planner.instance import Instance, build
from groundstation.planner.types import OBJECTIVES, Plan, PlanError, Route, Visit
from groundstation.scenario import Scenario
from swarmlink.flightmodel import segments_blocked

TOL = 1e-6
LATE_TOL = 1e-3   # s: an end within 1 ms of its deadline is on time (and adds no tardiness)


def cost_of(objective: str, makespan: float, distance: float, tardiness: float, flex: float,
            alpha: float = 1.0, beta: float = 0.1, gamma: float = 0.5) -> float:
    if objective == "time":
        return makespan
    if objective == "distance":
        return distance
    if objective == "flexibility":
        return -flex
    if objective == "weighted":
        return alpha * tardiness + beta * distance - gamma * flex
    raise ValueError(f"unknown objective {objective!r} (choose from {', '.join(OBJECTIVES)})")


def route_kernel(inst: Instance, m: int, seq: Sequence[int], waits: Sequence[float] | None,
                 with_flex: bool = True) -> tuple[float, float, float, float]:
    """(distance, end, tardiness, flexibility) of UAV m flying `seq` (target indices).

    Scalar Python on compact rows: the annealer calls it for every move; `evaluate` calls it for
    the flexibility term, and `check` holds it against the array version below.
    """
    n = inst.n
    fr, dr = inst.fly_rows(m), inst.dist_rows()
    dl = inst.deadline_list()
    work = float(inst.work[m])
    cand = inst.cand
    t = float(inst.ready[m])
    prev = n + m
    d = tard = flex = 0.0
    own = set(seq) if with_flex else None
    for j in seq:
        arr = t + fr[prev][j]
        d += dr[prev][j]
        s = arr + (waits[j] if waits is not None else 0.0)
        if with_flex:
            ks = cand[j] if prev >= n else set(cand[prev]).union(cand[j])
            for k in ks:
                if k not in own:
                    dk = dl[k]
                    o = min(s, dk) - max(t, dk - work)
                    if o > 0.0:
                        flex += o
        t = s + work
        if t > dl[j] + LATE_TOL:
            tard += t - dl[j]
        prev = j
    if inst.returns and len(seq):
        t += float(inst.ret_fly[prev, m])
        d += float(inst.ret_dist[prev, m])
    return d, t, tard, flex


def _arrays(inst: Instance, m: int, seq: np.ndarray, waits: np.ndarray) -> dict[str, np.ndarray]:
    n = inst.n
    prev = np.concatenate(([n + m], seq[:-1])).astype(int)
    legs = inst.fly[inst.uav_type[m]][prev, seq]
    dists = inst.dist[prev, seq]
    w = waits[seq]
    W = float(inst.work[m])
    end = inst.ready[m] + np.cumsum(legs + w + W)
    start = end - W
    arrival = start - w
    dl = inst.deadline[seq]
    c = np.cumsum(w)
    raw = np.minimum.accumulate((dl - end + c)[::-1])[::-1] - c
    return dict(arrival=arrival, start=start, end=end, dl=dl, dists=dists, w=w,
                latest=start + raw, slack=np.maximum(0.0, w + raw))


def evaluate(inst: Instance, routes: Sequence[Sequence[int]], waits: Sequence[float] | None = None, *,
             objective: str = "time", solver: str = "", alpha: float = 1.0, beta: float = 0.1,
             gamma: float = 0.5, iterations: int = 0, best_at: int = 0, runtime_s: float = 0.0,
             gap: float | None = None, status: str = "", seed: int = 0,
             unassigned: Sequence[int] = (), with_paths: bool = True) -> Plan:
    """Score routes (target indices per UAV index) and waits (per target index) into a Plan."""
    if len(routes) != inst.m:
        raise PlanError(f"expected {inst.m} routes, got {len(routes)}")
    wv = np.zeros(inst.n) if waits is None else np.asarray(waits, dtype=float)
    out, late, tard, dist, ends, flex = [], [], 0.0, 0.0, [], 0.0
    for m, seq in enumerate(routes):
        seq = np.asarray(seq, dtype=int)
        uid = inst.uav_ids[m]
        if len(seq) == 0:
            out.append(Route(uav=uid, targets=(), schedule=(), distance=0.0, end=float(inst.ready[m]),
                             ready=float(inst.ready[m])))
            ends.append(float(inst.ready[m]))
            continue
        a = _arrays(inst, m, seq, wv)
        fd, fe, ft, ff = route_kernel(inst, m, [int(x) for x in seq], wv)
        flex += ff
        visits = []
        prev = inst.n + m
        for q, j in enumerate(seq):
            s = float(a["start"][q])
            visits.append(Visit(
                target=inst.target_ids[j], arrival=float(a["arrival"][q]), start=s, end=float(a["end"][q]),
                slack=float(a["slack"][q]), latest_start=float(a["latest"][q]),
                path=inst.path(prev, int(j)) if with_paths else (), deadline=float(a["dl"][q]),
                detect_end=s + float(inst.detect[m]), handle_end=s + float(inst.detect[m] + inst.handle[m]),
                leg_distance=float(a["dists"][q])))
            prev = int(j)
        rd = float(a["dists"].sum())
        rend = float(a["end"][-1])
        home = ()
        if inst.returns:
            rd += float(inst.ret_dist[prev, m])
            rend += float(inst.ret_fly[prev, m])
            if with_paths:
                home = inst.oracle.path(inst.pos[prev], inst.scenario.uav(uid).start)[1:]
        lt = a["end"] - a["dl"]
        tard += float(lt[lt > LATE_TOL].sum())
        late.extend(inst.target_ids[j] for j, x in zip(seq, lt) if x > LATE_TOL)
        dist += rd
        ends.append(rend)
        out.append(Route(uav=uid, targets=tuple(inst.target_ids[j] for j in seq), schedule=tuple(visits),
                         distance=rd, end=rend, ready=float(inst.ready[m]), home_path=home))
    makespan = max(ends) if ends else 0.0
    feasible = not late and not unassigned
    return Plan(routes=tuple(out), feasible=feasible, objective=objective, solver=solver, makespan=makespan,
                total_distance=dist, total_tardiness=tard, late_targets=tuple(sorted(late)), flexibility=flex,
                iterations=iterations, best_at=best_at, runtime_s=runtime_s, gap=gap,
                cost=cost_of(objective, makespan, dist, tard, flex, alpha, beta, gamma),
                status=status or ("feasible" if feasible else "infeasible"), seed=seed,
                unassigned=tuple(unassigned), instance=inst)


def routes_of(plan: Plan, inst: Instance) -> tuple[list[list[int]], np.ndarray]:
    """A plan back to (target indices per UAV index, waits per target index)."""
    routes: list[list[int]] = [[] for _ in range(inst.m)]
    waits = np.zeros(inst.n)
    for r in plan.routes:
        m = inst.uindex(r.uav)
        for v in r.schedule:
            j = inst.tindex(v.target)
            routes[m].append(j)
            waits[j] = v.start - v.arrival
    return routes, waits


def check(plan: Plan, where: Scenario | Instance | None = None) -> None:
    """Raise PlanError on any inconsistency between a plan, its scenario and the formulas above.

    `where`: the scenario planned from mission start, or the Instance (default: the one the plan
    was scored on, which is what a re-planned plan needs).
    """
    if where is None:
        if not isinstance(plan.instance, Instance):
            raise PlanError("plan check failed: no scenario given and the plan carries no instance")
        where = plan.instance
    inst = where if isinstance(where, Instance) else build(where)

    def bad(msg: str) -> None:
        raise PlanError(f"plan check failed: {msg}")

    uavs = [r.uav for r in plan.routes]
    if sorted(uavs) != sorted(inst.uav_ids) or len(set(uavs)) != len(uavs):
        bad(f"routes are for UAVs {uavs}, expected each of {list(inst.uav_ids)} once")
    seen = [v.target for r in plan.routes for v in r.schedule]
    if len(seen) != len(set(seen)):
        bad("a target is visited twice")
    if set(seen) | set(plan.unassigned) != set(inst.target_ids) or set(seen) & set(plan.unassigned):
        bad(f"targets visited {sorted(seen)} + unassigned {list(plan.unassigned)} != {sorted(inst.target_ids)}")
    for r in plan.routes:
        if tuple(v.target for v in r.schedule) != r.targets:
            bad(f"UAV {r.uav}: targets {r.targets} disagree with its schedule")
        t = r.ready
        for v in r.schedule:
            m = inst.uindex(r.uav)
            if v.arrival < t - TOL or v.start < v.arrival - TOL:
                bad(f"UAV {r.uav} target {v.target}: arrival {v.arrival} / start {v.start} before {t}")
            if abs(v.end - v.start - inst.work[m]) > TOL:
                bad(f"UAV {r.uav} target {v.target}: end - start != detect + handle + assess")
            if v.slack < -TOL:
                bad(f"UAV {r.uav} target {v.target}: negative slack")
            if not v.path or np.linalg.norm(np.subtract(v.path[-1], inst.pos[inst.tindex(v.target)])) > 1e-6:
                bad(f"UAV {r.uav} target {v.target}: path does not end at the target")
            t = v.end
    routes, waits = routes_of(plan, inst)
    ref = evaluate(inst, routes, waits, objective=plan.objective, unassigned=plan.unassigned)

    def close(a: float, b: float) -> bool:
        return abs(a - b) <= 1e-5 * max(1.0, abs(a), abs(b))

    for name in ("makespan", "total_distance", "total_tardiness", "flexibility"):
        if not close(getattr(plan, name), getattr(ref, name)):
            bad(f"{name} is {getattr(plan, name)}, the evaluator says {getattr(ref, name)}")
    if plan.feasible != ref.feasible or tuple(plan.late_targets) != ref.late_targets:
        bad(f"feasible/late_targets {plan.feasible}/{plan.late_targets} != {ref.feasible}/{ref.late_targets}")
    for r, rr in zip(sorted(plan.routes, key=lambda x: x.uav), sorted(ref.routes, key=lambda x: x.uav)):
        m = inst.uindex(r.uav)
        kd, ke, kt, _ = route_kernel(inst, m, [inst.tindex(t) for t in r.targets], waits)
        if not (close(kd, rr.distance) and close(ke, rr.end)):
            bad(f"UAV {r.uav}: kernel and array evaluation disagree")
        for v, w in zip(r.schedule, rr.schedule):
            for f in ("arrival", "start", "end", "slack", "latest_start"):
                if not close(getattr(v, f), getattr(w, f)):
                    bad(f"UAV {r.uav} target {v.target}: {f} {getattr(v, f)} != {getattr(w, f)}")
        pts = [tuple(inst.pos[inst.n + m])] + [p for v in r.schedule for p in v.path] + list(r.home_path)
        if len(inst.oracle.lo) and len(pts) > 1:
            p = np.array(pts)
            if segments_blocked(p[:-1], p[1:], inst.oracle.lo, inst.oracle.hi).any():
                bad(f"UAV {r.uav}: a flight leg cuts through an obstacle")
    if not math.isfinite(plan.makespan):
        bad("makespan is not finite")
