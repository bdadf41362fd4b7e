"""List scheduling: the paper's comparison baseline, and the annealer's starting points.

`list_schedule`: targets in priority order (earliest deadline first), each appended to the UAV
that would finish it earliest. `earliest_finish`: repeatedly give the UAV that can finish some
remaining target first that target (the reference schedule the shipped deadlines come from).
"""
from __future__ import annotations

import numpy as np

from groundstation.planner.instance import Instance


def _append_end(inst: Instance, clock: np.ndarray, at: np.ndarray, j: int) -> np.ndarray:
    """Finish time of target j for every UAV if appended to its route now."""
    m = np.arange(inst.m)
    return clock + inst.fly[inst.uav_type, at, j] + inst.work[m]


def list_schedule(inst: Instance, order: np.ndarray | None = None) -> list[list[int]]:
    routes: list[list[int]] = [[] for _ in range(inst.m)]
    clock = inst.ready.astype(float).copy()
    at = inst.n + np.arange(inst.m)
    if order is None:
        order = np.lexsort((np.arange(inst.n), inst.deadline))
    for j in order:
        fin = _append_end(inst, clock, at, int(j))
        m = int(np.argmin(fin))
        routes[m].append(int(j))
        clock[m], at[m] = fin[m], j
    return routes


def earliest_finish(inst: Instance) -> list[list[int]]:
    routes: list[list[int]] = [[] for _ in range(inst.m)]
    clock = inst.ready.astype(float).copy()
    at = inst.n + np.arange(inst.m)
    todo = np.ones(inst.n, dtype=bool)
    ms = np.arange(inst.m)
    for _ in range(inst.n):
        # (M, N) finish time of every remaining target on every UAV
        fin = clock[:, None] + inst.fly[inst.uav_type[:, None], at[:, None], np.arange(inst.n)[None, :]] \
            + inst.work[:, None]
        fin[:, ~todo] = np.inf
        m, j = np.unravel_index(int(np.argmin(fin)), fin.shape)
        routes[m].append(int(j))
        clock[m], at[m] = fin[m, j], j
        todo[j] = False
    del ms
    return routes
