"""The ruin-and-recreate search's plan state: the instance's arrays as the kernels read them, and
routes as linked lists with their slot entries (kernel.py), loaded from and read back to lists.

The figures here are the search's own (a small tolerance on deadlines, time warp instead of
lateness); the caller re-scores every result with `evaluator.evaluate`.
"""
from __future__ import annotations

import numpy as np

from groundstation.planner import rrstep
from groundstation.planner.evaluator import LATE_TOL
from groundstation.planner.instance import Instance
from groundstation.planner.kernel import OWN, RDIST, RLEN, RLOAD, RWARP, SUCC

TOL = 0.5 * LATE_TOL   # internal deadline tolerance, stricter than the evaluator's
NEAR = 64              # places tried for an insertion: next to each of a target's NEAR nearest targets
NEAR_LARGE = 100       # the same from LARGE_N targets on. Why: with deadlines and ready times the
LARGE_N = 500          # nearest few often hold no place that keeps them, and more places pay for the
                       # slower steps. Measured at an equal CPU time: R1_10_1 (20 s, seed 0) gap 12.0% with
                       # 20, 7.0% with 40, 6.4% with 64, 4.4% with 100; RC1_10_1 4.4% with 40, 4.0% with
                       # 64; u200x10 (5 s, seeds 0-2) 0.34%, 0.21%, 0.87% shorter with 64 than with 40
ADJ = 200              # targets a ruin may reach from its seed, nearest first


def chain(d: np.ndarray) -> np.ndarray:
    """Targets in nearest-neighbour chain order (from target 0). Why: the kernels number targets
    this way, so a target's near targets have near numbers and pricing its places reads a few
    cache lines of its row instead of one per place (measured 3x faster pricing at 1000 targets)."""
    n = len(d)
    if n < 3:
        return np.arange(n)
    free = np.ones(n, dtype=bool)
    out = np.zeros(n, dtype=np.int64)
    cur = 0
    for k in range(n):
        out[k] = cur
        free[cur] = False
        if k + 1 < n:
            row = np.where(free, d[cur], np.inf)
            cur = int(np.argmin(row))
    return out


def static(inst: Instance, near: int | None = None, perm: np.ndarray | None = None) -> tuple:
    """The instance as the kernels read it (see rrstep.refresh_route for the order), its targets
    renumbered by `perm` (kernel index i is target perm[i]); `near` places per insertion (default
    NEAR, NEAR_LARGE from LARGE_N targets on)."""
    n, M = inst.n, inst.m
    if near is None:
        near = NEAR if n < LARGE_N else NEAR_LARGE
    perm = np.arange(n) if perm is None else perm
    inv = np.empty(n, dtype=np.int64)
    inv[perm] = np.arange(n)
    rows = np.concatenate([perm, n + np.arange(M)]).astype(np.int64)
    types = inst.fly.shape[0]
    utype = inst.uav_type.astype(np.int64)
    wt = np.zeros(types)
    wt[utype] = inst.work
    if not np.allclose(wt[utype], inst.work):
        raise ValueError("UAVs of one type with different work times")
    flyw = np.ascontiguousarray((inst.fly + wt[:, None, None])[:, rows][:, :, perm])   # a leg ends with the work
    E = np.ascontiguousarray((inst.release[None, :] + wt[:, None])[:, perm])           # earliest end at a target
    retw = np.ascontiguousarray((inst.ret_fly if inst.returns else np.zeros((n, M)))[perm])
    retd = np.ascontiguousarray((inst.ret_dist if inst.returns else np.zeros((n, M)))[perm])
    dist = np.ascontiguousarray(inst.dist[rows][:, perm])
    d = dist[:n, :n] + dist[:n, :n].T
    np.fill_diagonal(d, np.inf)
    order = np.argsort(d, axis=1, kind="stable") if n > 1 else np.zeros((n, 0), dtype=np.int64)
    neigh = np.ascontiguousarray(order[:, :min(near, max(n - 1, 0))]).astype(np.int64)
    adj = np.ascontiguousarray(order[:, :min(ADJ, max(n - 1, 0))]).astype(np.int64)
    starts = [(int(utype[m]), tuple(np.round(inst.pos[n + m], 6)), float(inst.ready[m]), float(inst.capacity[m]),
               float(inst.endurance[m])) for m in range(M)]
    first: dict = {}
    uclass = np.array([first.setdefault(s, len(first)) for s in starts], dtype=np.int64)
    home = dist[n:, :].min(axis=0) if n else np.zeros(0)
    return (flyw, dist, retw, retd, (inst.deadline + TOL)[perm], E, inst.demand[perm].astype(float),
            inst.capacity.astype(float), utype, inst.ready.astype(float), inst.endurance.astype(float), neigh, adj,
            uclass, home, n, M, perm, inv)


class Routes:
    """Plan state for the kernels: `ds` holds the linked lists, slot entries and scratch space.
    Lists in and out (load, routes) hold the instance's target indices; the kernels' own
    numbering is st[-2] (kernel index -> target) and st[-1] (target -> kernel index)."""

    def __init__(self, inst: Instance, st: tuple | None = None):
        self.inst = inst
        self.n, self.M = inst.n, inst.m
        if st is None:
            d = inst.dist[:inst.n, :inst.n]
            st = static(inst, perm=chain(d + d.T))
        self.st = st
        S = self.n + self.M
        self.ds = (np.zeros((3, S), dtype=np.int64), np.zeros((4, S)), np.zeros((4, self.M)),
                   np.zeros(S + self.M, dtype=np.int64), np.zeros(S, dtype=np.int64),
                   np.zeros(S + self.M, dtype=np.int64), np.zeros(S + self.M), np.zeros(S, dtype=np.int64),
                   np.full(self.M, -1, dtype=np.int64), np.zeros(self.M, dtype=np.int64),
                   np.zeros(S, dtype=np.int64), np.zeros(self.M, dtype=np.int64), np.zeros(self.M, dtype=np.int64),
                   np.zeros(S, dtype=np.int64), np.zeros(5, dtype=np.int64))
        self.load([[] for _ in range(self.M)])

    def copy(self) -> "Routes":
        """Another state on the same instance (shares the read-only arrays)."""
        o = Routes.__new__(Routes)
        o.inst, o.n, o.M, o.st = self.inst, self.n, self.M, self.st
        o.ds = tuple(a.copy() for a in self.ds)
        return o

    def load(self, routes: list[list[int]]) -> None:
        links = self.ds[0]
        n = self.n
        links[OWN, :n] = -1
        inv = self.st[-1]
        for m in range(self.M):
            seq = inv[np.asarray(routes[m], dtype=np.int64)]
            rrstep.relink(m, n, links, seq, len(seq))
            links[OWN, n + m] = m
            rrstep.refresh_route(m, self.st, self.ds)

    def routes(self) -> list[list[int]]:
        links, n, perm = self.ds[0], self.n, self.st[-2]
        out = []
        for m in range(self.M):
            seq, j = [], int(links[SUCC, n + m])
            while j != n + m:
                seq.append(int(perm[j]))
                j = int(links[SUCC, j])
            out.append(seq)
        return out

    @property
    def distance(self) -> float:
        return float(self.ds[2][RDIST].sum())

    @property
    def warp(self) -> float:
        return float(self.ds[2][RWARP].sum())

    @property
    def excess(self) -> float:
        """Demand over capacity, added up over the routes."""
        return float(np.maximum(self.ds[2][RLOAD] - self.st[7], 0.0).sum())

    @property
    def feasible(self) -> bool:
        return self.warp == 0.0 and self.excess <= 1e-9

    def cost(self, lam: float, lamc: float) -> float:
        return float(rrstep.total(self.st, self.ds, lam, lamc))

    def owner(self, c: int) -> int:
        """UAV index of target c (-1: on no route)."""
        return int(self.ds[0][OWN, self.st[-1][c]])

    def target(self, k: int) -> int:
        """The instance's index of kernel node k (a UAV's node N+m stays N+m)."""
        return int(self.st[-2][k]) if k < self.n else k

    def route_len(self, m: int) -> int:
        return int(self.ds[2][RLEN, m])

