"""Ruin-and-recreate annealing for the distance objective (SISR: Christiaens & Vanden Berghe,
"Slack Induction by String Removals for Vehicle Routing Problems", Transp. Sci. 2020).

Why: the single-target moves of `anneal.Annealer` cannot move a whole cluster from one UAV to
another on clustered instances; removing a few strings of neighbouring targets from several
routes and re-inserting them one by one (cheapest place, with "blinks") can, and the
annealing acceptance keeps it a simulated annealing.

Array state, O(1) insertions (Vidal et al.'s time-warp concatenation, for deadline-only windows):
the search may visit late plans, paying lam per second of "time warp" (travelling back in time to
a missed deadline) as HGS does, with lam adapted so that about half the visited plans are on
time; only on-time plans are kept as the best. Per target j (numpy arrays of length N): the node
before it, the (warped) end time there, the warp so far, and L_j, the latest end at j that adds
no warp at j or after (L_j = min(deadline_j, L_next - leg)). A suffix entered with end e warps
max(0, e - L_j) in total, so every insertion place of a target is priced at once with a few
vector operations, and a plan without warp is a plan that meets every deadline.
The search's figures are internal: the caller re-scores the result with `evaluator.evaluate`.
"""
from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from groundstation.planner.evaluator import LATE_TOL
from groundstation.planner.instance import Instance

TOL = 0.5 * LATE_TOL   # internal deadline tolerance, stricter than the evaluator's
C_BAR = 10.0           # mean number of targets removed per ruin (SISR's c-bar)
L_MAX = 10.0           # longest string removed (SISR's L^max)
BLINK = 0.01           # probability of skipping an insertion place (SISR's blink rate)
SPLIT = 0.5            # probability of a split string (a kept substring in the removed range)
SWAP_P = 0.05          # share of iterations that swap two UAVs' whole routes instead
TAIL_P = 0.1           # share of iterations that exchange two routes' tails (2-opt*)
ADAPT_EVERY = 50       # iterations between updates of the warp price lam
FEASIBLE_SHARE = 0.5   # target share of visited plans without warp
T0_REL, TF_REL = 1.0, 0.01    # temperatures, relative to the mean nearest-neighbour distance
LANES = 4              # searches run side by side at first (see run)
LANE_SHARE = 0.3       # share of the budget they share before the best goes on alone
WINNERS = 0.0          # if > 0: every such share of the budget the worst lane restarts as the best


@dataclass(frozen=True)
class Result:
    routes: list[list[int]]
    distance: float
    iterations: int
    best_at: int
    feasible: bool


class RuinRecreate:
    """Anytime SISR search minimizing total flight distance, every deadline hard at the end."""

    def __init__(self, inst: Instance, seed: int = 0):
        self.inst = inst
        n, M = inst.n, inst.m
        self.n, self.M = n, M
        self.rng = np.random.default_rng(seed)
        self.dl = inst.deadline + TOL
        self.dist = inst.dist                               # (N+M, N) node -> target
        self.distT = np.ascontiguousarray(inst.dist.T)      # (N, N+M): [c, node] = node -> c
        self.flyT = np.ascontiguousarray(inst.fly.transpose(2, 0, 1))   # (N, types, N+M): node -> c
        self.flyR = np.ascontiguousarray(inst.fly[:, :n, :].transpose(1, 0, 2))  # (N, types, N): c -> j
        self.utype = inst.uav_type.astype(int)
        self.work = inst.work.astype(float)
        self.ready = inst.ready.astype(float)
        self.returns = bool(inst.returns)
        d = inst.dist[:n, :n] + inst.dist[:n, :n].T
        np.fill_diagonal(d, np.inf)
        # adjacency for the ruin: every target's targets by distance, itself first
        self.adj = np.argsort(d, axis=1, kind="stable")[:, : min(n - 1, 200)] if n > 1 else np.zeros((n, 0), int)
        nn = np.min(inst.dist[:n, :n] + np.where(np.eye(n, dtype=bool), np.inf, 0.0), axis=1) if n > 1 else [1.0]
        self.scale = float(np.mean(nn)) if n > 1 else 1.0
        self.home = inst.dist[n:, :].min(axis=0) if n else np.zeros(0)   # distance from the nearest start
        self.ar = np.arange(n)
        self.ar_m = np.arange(M)
        # state
        self.own = np.full(n, -1)
        self.pred = np.zeros(n, dtype=int)
        self.xp = np.zeros(n)       # warped end time at the node before j
        self.wp = np.zeros(n)       # warp of j's route up to the node before j
        self.lat = np.zeros(n)      # L_j
        self.legd = np.zeros(n)
        self.typ = np.zeros(n, dtype=int)
        self.wj = np.zeros(n)
        self.last = np.arange(n, n + M)
        self.xend = self.ready.copy()
        self.rwarp = np.zeros(M)
        self.rdist = np.zeros(M)
        self.routes: list[list[int]] = [[] for _ in range(M)]

    # -- state ---------------------------------------------------------------------------------
    def _refresh(self, m: int) -> None:
        """Recompute the arrays of route m from its list (after any change to it)."""
        seq = self.routes[m]
        n = self.n
        if not seq:
            self.last[m], self.xend[m], self.rdist[m], self.rwarp[m] = n + m, self.ready[m], 0.0, 0.0
            return
        s = np.asarray(seq)
        prevs = np.empty(len(s), dtype=int)
        prevs[0] = n + m
        prevs[1:] = s[:-1]
        t, W = self.utype[m], self.work[m]
        c = np.cumsum(self.inst.fly[t][prevs, s] + W)
        dl = self.dl[s]
        # warped ends: x_k = min(dl_k, x_{k-1} + leg_k), i.e. x - c is a running minimum
        y = np.minimum.accumulate(np.concatenate(([self.ready[m]], dl - c)))
        x = y[1:] + c
        warp = np.maximum(0.0, y[:-1] + c - dl)
        wc = np.cumsum(warp)
        self.xp[s[0]] = self.ready[m]
        self.xp[s[1:]] = x[:-1]
        self.wp[s[0]] = 0.0
        self.wp[s[1:]] = wc[:-1]
        self.lat[s] = np.minimum.accumulate((dl - c)[::-1])[::-1] + c
        legd = self.dist[prevs, s]
        self.legd[s] = legd
        self.pred[s] = prevs
        self.own[s] = m
        self.typ[s] = t
        self.wj[s] = W
        self.last[m], self.xend[m], self.rwarp[m] = s[-1], x[-1], wc[-1]
        self.rdist[m] = float(legd.sum()) + (float(self.inst.ret_dist[s[-1], m]) if self.returns else 0.0)

    def load(self, routes: list[list[int]]) -> None:
        self.routes = [list(r) for r in routes]
        self.own[:] = -1
        for m in range(self.M):
            self._refresh(m)

    # -- recreate ------------------------------------------------------------------------------
    def _best_place(self, c: int, lam: float) -> tuple[int, int]:
        """(route, position) of the cheapest insertion of c: distance added + lam x warp added,
        with SISR's blinks (each place skipped with probability BLINK)."""
        dlc = self.dl[c]
        fT = self.flyT[c]
        typ = self.typ
        ec = self.xp + fT[typ, self.pred] + self.wj
        ej = np.minimum(ec, dlc) + self.flyR[c][typ, self.ar] + self.wj
        dw = np.maximum(0.0, ec - dlc) + np.maximum(0.0, ej - self.lat) + self.wp - self.rwarp[self.own]
        cost = self.distT[c][self.pred] + self.dist[c] - self.legd + lam * dw
        cost[self.own < 0] = np.inf
        ece = self.xend + fT[self.utype, self.last] + self.work
        coste = self.distT[c][self.last] + lam * np.maximum(0.0, ece - dlc)
        if self.returns:
            back = np.where(self.last >= self.n, 0.0,
                            self.inst.ret_dist[np.minimum(self.last, self.n - 1), self.ar_m])
            coste = coste + self.inst.ret_dist[c] - back
        cost[self.rng.random(self.n) < BLINK] = np.inf
        coste[self.rng.random(self.M) < BLINK] = np.inf
        j = int(np.argmin(cost))
        e = int(np.argmin(coste))
        if coste[e] <= cost[j] or not math.isfinite(cost[j]):
            return e, len(self.routes[e])
        m = int(self.own[j])
        return m, self.routes[m].index(j)

    def _recreate(self, removed: list[int], lam: float) -> None:
        rng = self.rng
        u = rng.random()
        if u < 4 / 11:
            rng.shuffle(removed)
        elif u < 8 / 11:
            removed.sort(key=lambda c: self.dl[c])
        elif u < 10 / 11:
            removed.sort(key=lambda c: -self.home[c])
        else:
            removed.sort(key=lambda c: self.home[c])
        for c in removed:
            m, q = self._best_place(c, lam)
            self.routes[m].insert(q, c)
            self._refresh(m)

    # -- ruin ----------------------------------------------------------------------------------
    def _ruin(self) -> tuple[list[int], set[int]]:
        rng, routes = self.rng, self.routes
        sizes = [len(r) for r in routes if r]
        ls_max = min(L_MAX, sum(sizes) / max(1, len(sizes)))
        ks_max = 4.0 * C_BAR / (1.0 + ls_max) - 1.0
        ks = int(rng.uniform(1.0, ks_max + 1.0))
        seed = int(rng.integers(self.n))
        removed: list[int] = []
        ruined: set[int] = set()
        for c in [seed] + self.adj[seed].tolist():
            if len(ruined) >= ks:
                break
            m = int(self.own[c])
            if m < 0 or m in ruined:
                continue
            r = routes[m]
            lmax = min(len(r), ls_max)
            ln = int(rng.uniform(1.0, lmax + 1.0))
            pos = r.index(c)
            if ln >= 2 and rng.random() < SPLIT and len(r) > ln:
                keep = 1                                    # a string of ln + keep, keep kept
                while rng.random() > 0.01 and ln + keep < len(r):   # SISR's split-string
                    keep += 1
                span = ln + keep
                lo = int(rng.integers(max(0, pos - span + 1), min(pos, len(r) - span) + 1))
                k0 = int(rng.integers(1, span - keep)) if span - keep > 1 else 1
                part = r[lo:lo + span]
                out = part[:k0] + part[k0 + keep:]
            else:
                lo = int(rng.integers(max(0, pos - ln + 1), min(pos, len(r) - ln) + 1))
                out = r[lo:lo + ln]
            gone = set(out)
            routes[m] = [x for x in r if x not in gone]
            removed.extend(out)
            ruined.add(m)
        for c in removed:
            self.own[c] = -1
        for m in ruined:
            self._refresh(m)
        return removed, ruined

    def _swap_routes(self) -> bool:
        """Give two UAVs each other's whole route (which UAV takes which cluster: a move that
        string removals need many worsening steps for)."""
        m1, m2 = (int(x) for x in self.rng.choice(self.M, 2, replace=False))
        r = self.routes
        if not r[m1] and not r[m2]:
            return False
        r[m1], r[m2] = r[m2], r[m1]
        self._refresh(m1)
        self._refresh(m2)
        return True

    def _tail_exchange(self) -> None:
        """2-opt*: a target k and one of its near targets k2 on another route; k's route goes on
        with k2 and what followed it, k2's route with what followed k (whole cluster visits change
        hands in one step)."""
        rng = self.rng
        k = int(rng.integers(self.n))
        a_m = int(self.own[k])
        near = [int(x) for x in self.adj[k][:10] if self.own[x] != a_m]
        if not near:
            return
        k2 = near[int(rng.integers(len(near)))]
        b_m = int(self.own[k2])
        a, b = self.routes[a_m], self.routes[b_m]
        p, q = a.index(k), b.index(k2)
        self.routes[a_m], self.routes[b_m] = a[:p + 1] + b[q:], b[:q] + a[p + 1:]
        self._refresh(a_m)
        self._refresh(b_m)

    # -- main loop -----------------------------------------------------------------------------
    def fork(self, seed: int) -> "RuinRecreate":
        """A second search on the same instance: shares the read-only tables, owns its state."""
        o = copy.copy(self)
        o.rng = np.random.default_rng(seed)
        for k in ("own", "pred", "xp", "wp", "lat", "legd", "typ", "wj", "last", "xend", "rwarp", "rdist"):
            setattr(o, k, getattr(self, k).copy())
        o.routes = [r[:] for r in self.routes]
        return o

    def _start(self, routes: list[list[int]]) -> None:
        self.load(routes)
        self.lam0 = self.lam = float(np.mean([t.cruise_speed for t in self.inst.scenario.uav_types]))
        self.D, self.Wt = float(self.rdist.sum()), float(self.rwarp.sum())
        self.cur = self.D + self.lam * self.Wt
        self.best_key = (self.Wt > 0.0, self.Wt if self.Wt > 0 else self.D)
        self.best_routes, self.best_at, self.it, self.n_ok = [r[:] for r in self.routes], 0, 0, 0

    def _step(self, temp: float, it: int) -> None:
        """One ruin-and-recreate (or route swap), accepted by the annealing rule; `it` is the
        global iteration number recorded as best_at."""
        self.it += 1
        if self.it % ADAPT_EVERY == 0:         # warp price: about FEASIBLE_SHARE plans on time
            share, self.n_ok = self.n_ok / ADAPT_EVERY, 0
            lam = self.lam
            lam = min(lam * 1.25, self.lam0 * 1e3) if share < FEASIBLE_SHARE - 0.1 else \
                max(lam / 1.25, self.lam0 * 1e-2) if share > FEASIBLE_SHARE + 0.1 else lam
            self.lam = lam
            self.cur = self.D + lam * self.Wt
        saved = [r[:] for r in self.routes]
        u = self.rng.random()
        if self.M > 1 and u < SWAP_P:
            self._swap_routes()
        elif self.M > 1 and u < SWAP_P + TAIL_P:
            self._tail_exchange()
        else:
            removed, _ = self._ruin()
            self._recreate(removed, self.lam)
        nD, nW = float(self.rdist.sum()), float(self.rwarp.sum())
        new = nD + self.lam * nW
        if new < self.cur - temp * math.log(self.rng.random() or 1e-300):
            self.cur, self.D, self.Wt = new, nD, nW
            key = (nW > 0.0, nW if nW > 0 else nD)
            if key < self.best_key:
                self.best_key, self.best_routes, self.best_at = key, [r[:] for r in self.routes], it
        else:
            touched = [m for m in range(self.M) if self.routes[m] != saved[m]]
            self.routes = saved
            for m in touched:
                self._refresh(m)
        self.n_ok += self.Wt == 0.0

    def run(self, routes: list[list[int]], time_limit: float | None = 5.0, max_iter: int | None = None,
            lanes: int | None = None, clock: Callable[[], float] = time.perf_counter) -> Result:
        """Anneal from `routes`; stops at `time_limit` s or after `max_iter` steps in all. For the
        first LANE_SHARE of the budget `lanes` searches (seeded apart) take turns (with WINNERS
        > 0, every WINNERS share of it the lane with the worst best plan restarts from the state of
        the lane with the best one, "go with the winners"); then the best lane goes on alone. The best
        plan without warp (every deadline met) is returned, else the least-warped one."""
        self._start(routes)
        if self.n < 2 and self.Wt == 0.0:
            return Result(self.best_routes, self.D, 0, 0, True)
        lanes = int(LANES if lanes is None else lanes)
        pool = [self] + [self.fork(int(self.rng.integers(1 << 31))) for _ in range(max(1, lanes) - 1)]
        t0, tf = T0_REL * self.scale, TF_REL * self.scale
        start = clock()
        it, next_cull = 0, WINNERS
        while True:
            if max_iter is not None:
                if it >= max_iter:
                    break
                frac = it / max_iter
            else:
                frac = (clock() - start) / time_limit
                if frac >= 1.0:
                    break
            if len(pool) > 1 and frac >= LANE_SHARE:
                pool = [min(pool, key=lambda x: x.best_key)]
            elif len(pool) > 1 and WINNERS and frac >= next_cull:
                next_cull += WINNERS
                pool.sort(key=lambda x: x.best_key)      # the worst lane restarts from the best's
                pool[-1] = pool[0].fork(int(self.rng.integers(1 << 31)))   # current state
            temp = t0 * (tf / t0) ** frac
            for lane in pool:
                it += 1
                lane._step(temp, it)
        win = min(pool, key=lambda x: x.best_key)
        return Result(win.best_routes, win.best_key[1], it, win.best_at, not win.best_key[0])
