#!/usr/bin/env python3
"""Regenerate the scenario files in this folder, deterministically (fixed seeds).

    python missions/generate.py            # rewrites demo.toml, sn1..sn5.toml, stress.toml

Deadlines are set from a simple greedy schedule (each target to the UAV that can finish it first,
straight-line flight at cruise speed plus the type's detect/handle/assess times), stretched by a
per-scenario factor, so every scenario is feasible but not loose. See README.md beside this file.
"""
from __future__ import annotations

import math
import random
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from groundstation.scenario import (Disturbance, Mission, Obstacle, Origin, Scenario, Target, Uav,  # noqa: E402
                                    UavType, dump)

ORIGIN = Origin(lat=47.397742, lon=8.545594, alt=488.0)  # PX4/ArduPilot SITL's default home (Zurich)

TYPES = {
    "fast": UavType("fast", cruise_speed=12.0, max_accel=3.0, detect=5.0, handle=10.0, assess=8.0),
    "heavy": UavType("heavy", cruise_speed=7.0, max_accel=1.5, detect=4.0, handle=6.0, assess=5.0),
    "scout": UavType("scout", cruise_speed=15.0, max_accel=4.0, detect=3.0, handle=14.0, assess=10.0),
}


def greedy_finish_times(uavs: list[Uav], targets: list[tuple[int, tuple]], types: dict) -> dict[int, float]:
    """Earliest-finish greedy: the reference schedule the deadlines are stretched from. Each step takes
    the (target, UAV) pair that finishes first (ties: the earlier target, then the earlier UAV). Only
    the UAV that moved, and any whose best pair was the target just taken, need a new best pair, so a
    step costs one UAV's scan, not the whole fleet's (stress.toml: 1000 targets, 50 UAVs)."""
    pos = {u.id: u.start for u in uavs}
    clock = {u.id: 0.0 for u in uavs}
    order = {tid: k for k, (tid, _) in enumerate(targets)}
    todo = dict(targets)
    finish: dict[int, float] = {}

    def best_of(k: int, u: Uav) -> tuple:          # (end, target order, UAV order, target id)
        t = types[u.type]
        return min(((clock[u.id] + math.dist(pos[u.id], p) / t.cruise_speed + t.work_time, order[tid], k, tid)
                    for tid, p in todo.items()), default=None)
    best = {k: best_of(k, u) for k, u in enumerate(uavs)}
    while todo:
        end, _, k, tid = min(b for b in best.values() if b is not None)
        finish[tid] = end
        uid = uavs[k].id
        clock[uid], pos[uid] = end, todo.pop(tid)
        for j, u in enumerate(uavs):
            if j == k or (best[j] is not None and best[j][3] == tid):
                best[j] = best_of(j, u)
    return finish


def make(name: str, seed: int, n_uavs: int, n_targets: int, size: float, type_cycle: list[str],
         stretch: float, obstacles: list[Obstacle] = (), disturbances: list[Disturbance] = (),
         clustered: bool = False, end: str = "loiter") -> Scenario:
    rng = random.Random(seed)
    types = {k: TYPES[k] for k in dict.fromkeys(type_cycle)}
    uavs = []
    for i in range(n_uavs):
        # starts spread along the south edge, at the 30 m take-off altitude
        x = size * (i + 0.5) / n_uavs
        uavs.append(Uav(id=i + 1, type=type_cycle[i % len(type_cycle)], start=(round(x, 1), 0.0, 30.0)))
    centres = [(rng.uniform(0.15, 0.85) * size, rng.uniform(0.25, 0.95) * size) for _ in range(max(1, n_targets // 20))]
    pts: list[tuple[int, tuple]] = []
    while len(pts) < n_targets:
        if clustered:
            cx, cy = rng.choice(centres)
            x, y = rng.gauss(cx, size * 0.06), rng.gauss(cy, size * 0.06)
        else:
            x, y = rng.uniform(0.05, 0.95) * size, rng.uniform(0.1, 1.0) * size
        p = (round(min(max(x, 0.0), size), 1), round(min(max(y, 0.0), size), 1), round(rng.uniform(20.0, 40.0), 1))
        if any(o.contains(p, margin=5.0) for o in obstacles):
            continue
        pts.append((len(pts) + 1, p))
    finish = greedy_finish_times(uavs, pts, types)
    targets = tuple(Target(id=tid, position=p, deadline=round(finish[tid] * stretch + rng.uniform(0, 20), 0))
                    for tid, p in pts)
    return Scenario(mission=Mission(name=name, origin=ORIGIN, end=end), uav_types=tuple(types.values()),
                    uavs=tuple(uavs), targets=targets, obstacles=tuple(obstacles), disturbances=tuple(disturbances))


def main() -> None:
    scenarios = {
        # 5 UAVs of 3 types, 20 targets, a tower block in the middle. UAV 2 is held for 60 s after its
        # second target with four still to do, which its peers' slack can absorb (the collaboration the
        # demo shows). At t = 40 s its target 5 (due 86 s, 1.4 s of slack) could be saved by no one:
        # plans carry only slack that is really flown.
        "demo": make("demo", seed=7, n_uavs=5, n_targets=20, size=800.0, type_cycle=["fast", "heavy", "scout"],
                     stretch=1.6, obstacles=[Obstacle(min=(330.0, 330.0, 0.0), max=(470.0, 470.0, 80.0))],
                     disturbances=[Disturbance(uav=2, at=90.0, kind="hold", duration=60.0)]),
        # Analogues of the paper's SN1-SN5: two heterogeneous UAVs, 3/4/5/10/12 targets.
        "sn1": make("sn1", seed=101, n_uavs=2, n_targets=3, size=200.0, type_cycle=["fast", "heavy"], stretch=1.5),
        "sn2": make("sn2", seed=102, n_uavs=2, n_targets=4, size=250.0, type_cycle=["fast", "heavy"], stretch=2.25),
        "sn3": make("sn3", seed=103, n_uavs=2, n_targets=5, size=300.0, type_cycle=["fast", "heavy"], stretch=2.25),
        "sn4": make("sn4", seed=104, n_uavs=2, n_targets=10, size=400.0, type_cycle=["fast", "heavy"], stretch=1.5,
                    obstacles=[Obstacle(min=(150.0, 150.0, 0.0), max=(250.0, 250.0, 60.0))]),
        "sn5": make("sn5", seed=105, n_uavs=2, n_targets=12, size=400.0, type_cycle=["fast", "heavy"], stretch=1.5,
                    clustered=True),
        # 50 UAVs, 1000 targets over 6 km: the planner's and the emulator's scale test.
        "stress": make("stress", seed=2026, n_uavs=50, n_targets=1000, size=6000.0,
                       type_cycle=["fast", "heavy", "scout"], stretch=1.8),
    }
    for name, sc in scenarios.items():
        dump(sc, HERE / f"{name}.toml")
        print(f"wrote missions/{name}.toml: {len(sc.uavs)} UAVs, {len(sc.targets)} targets")


if __name__ == "__main__":
    main()
