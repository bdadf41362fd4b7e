"""Ruin-and-recreate annealing for the distance objective (SISR: Christiaens & Vanden Berghe,
"Slack Induction by String Removals for Vehicle Routing Problems", Transp. Sci. 2020).

Why: the single-target moves of `anneal.Annealer` cannot move a whole cluster from one UAV to
another on clustered instances; removing a few strings of neighbouring targets from several
routes and re-inserting them one by one (cheapest place, with "blinks") can. Each ruin-and-
recreate step is accepted by the simulated-annealing rule (the paper's method is SA; SISR's
own acceptance is this one too), with a geometric cooling over the budget.

Array state, O(1) insertions (Vidal et al.'s time-warp concatenation, for deadline-only windows):
the search may visit late plans, paying lam per second of "time warp" (travelling back in time to
a missed deadline) as HGS does, with lam adapted so that about half the visited plans are on
time; only on-time plans are kept as the best. Every insertion place is a slot: target j (insert
before j) or N+m (append to route m). Per slot (rows of two arrays, so a step is undone by one
copy): the node before it, the end time there (a leg's time includes the work at its end),
L_j (the latest end at j that adds no warp at j or after, L_j = min(deadline_j, L_next - leg)),
the warp before the slot minus the route's warp, and the leg it splits. A suffix entered with end e warps max(0, e - L_j)
in total, so every place of a target is priced at once with a dozen vector operations, and a plan
without warp is a plan that meets every deadline.
The search's figures are internal: the caller re-scores the result with `evaluator.evaluate`.
"""
from __future__ import annotations

import math
import random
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
EMPTY_P = 0.15         # share of iterations that empty a short route into the others
ADAPT_EVERY = 50       # iterations between updates of the warp price lam
FEASIBLE_SHARE = 0.5   # target share of visited plans without warp
T0_REL, TF_REL = 3.0, 0.03    # temperatures, relative to the mean nearest-neighbour distance
LANES = 4              # searches run side by side at first (see run)
LANE_SHARE = 0.3       # share of the budget they share before the best goes on alone
DESCENT = 0.03         # share of a time budget left for the final descent (descent.py)
BLINKS = 1 << 16       # pre-drawn blink flags; each pricing reads a slice at a random offset

# rows of the per-slot state arrays
XP, LAT, WBASE, LEGD, RDIST, RWARP = range(6)     # float rows (RDIST, RWARP: slots N.. only)
PIDX, RIDX, OWN = range(3)                          # int rows: type x S + node before, type x S + slot


def _pick(rng: random.Random, lo: int, hi: int) -> int:
    """A uniform integer in [lo, hi] (random.randint's checks cost more than this whole draw)."""
    return lo + int(rng.random() * (hi - lo + 1))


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
        S = n + M                                           # slots, also nodes
        self.S = S
        self.rng = random.Random(seed)
        nrng = np.random.default_rng(seed)
        self.blink = np.where(nrng.random(BLINKS + S) < BLINK, np.inf, 0.0)   # added to a price
        self.dl = inst.deadline + TOL
        types = inst.fly.shape[0]
        self.utype = inst.uav_type.astype(int)
        self.work = inst.work.astype(float)
        self.ready = inst.ready.astype(float)
        self.returns = bool(inst.returns)
        # a leg's time below is its flight time plus the work at its end (the type's, which
        # every UAV of the type shares), so a route's end times are one cumulative sum
        wt = np.zeros(types)
        wt[self.utype] = self.work
        if not np.allclose(wt[self.utype], self.work):
            raise ValueError("UAVs of one type with different work times")
        flyw = inst.fly + wt[:, None, None]
        # per target c, gathered by slot: leg node -> c (by PIDX), leg c -> slot (by slot / RIDX)
        # (N, 2, types x S): leg time, then distance, node -> c (one gather prices both)
        self.AA = np.stack([flyw.transpose(2, 0, 1).reshape(n, types * S),
                            np.tile(inst.dist.T, (1, types))], axis=1)
        self.Bd = np.zeros((n, S))
        self.Bd[:, :n] = inst.dist[:n, :]
        if self.returns:
            self.Bd[:, n:] = inst.ret_dist
        Bf = np.zeros((n, types, S))
        Bf[:, :, :n] = flyw[:, :n, :].transpose(1, 0, 2)
        self.Bf = Bf.reshape(n, types * S)
        self.flyflat = [np.ascontiguousarray(flyw[t]).ravel() for t in range(types)]
        self.distflat = np.ascontiguousarray(inst.dist).ravel()
        d = inst.dist[:n, :n] + inst.dist[:n, :n].T
        np.fill_diagonal(d, np.inf)
        # adjacency for the ruin: every target's targets by distance
        self.adj = np.argsort(d, axis=1, kind="stable")[:, : min(n - 1, 200)].tolist() if n > 1 else [[]] * n
        nn = np.min(d - inst.dist[:n, :n].T, axis=1) if n > 1 else [1.0]   # nearest neighbour, one way
        self.scale = float(np.mean(nn)) if n > 1 else 1.0
        self.home = inst.dist[n:, :].min(axis=0).tolist() if n else []   # distance from the nearest start
        self.dlist = self.dl.tolist()
        # state: slot arrays (float rows, int rows) and their snapshot for undoing a step
        self.F = np.zeros((6, S))
        self.I = np.zeros((3, S), dtype=np.int64)
        self.fbuf, self.zbuf = np.zeros(S), np.zeros(S + 1)
        self._views()
        self.routes: list[list[int]] = [[] for _ in range(M)]
        self.load(self.routes)

    @property
    def own(self) -> np.ndarray:
        return self.I[OWN, :self.n]

    @property
    def rdist(self) -> np.ndarray:
        return self.F[RDIST, self.n:]

    @property
    def rwarp(self) -> np.ndarray:
        return self.F[RWARP, self.n:]

    # -- state ---------------------------------------------------------------------------------
    def _views(self) -> None:
        """Row views of the slot arrays (1-D fancy writes are several times faster than 2-D)."""
        F, I = self.F, self.I
        self.xp, self.lat, self.wbase, self.legd = F[XP], F[LAT], F[WBASE], F[LEGD]
        self.rd, self.rw = F[RDIST], F[RWARP]
        self.pidx, self.ridx, self.own_ = I[PIDX], I[RIDX], I[OWN]

    def _refresh(self, m: int, joined: int = -2) -> None:
        """Recompute the slots of route m from its list (after any change to it). `joined`: the
        one target that joined it (-1: none, only removals), so the others' route entries stand."""
        seq = self.routes[m]
        n = self.n
        e = n + m
        t, r0 = int(self.utype[m]), float(self.ready[m])
        tS = t * self.S
        if not seq:
            self.pidx[e] = tS + e
            self.xp[e], self.legd[e], self.rd[e], self.rw[e] = r0, 0.0, 0.0, 0.0
            return
        L = len(seq)
        nodes = np.array([e] + seq)
        prevs, s = nodes[:-1], nodes[1:]
        li = prevs * n
        li += s
        leg = self.flyflat[t][li]
        c = np.add.accumulate(leg)                     # ends without waiting or warp
        cL = float(c[-1])
        zb = self.zbuf[:L + 1]
        zb[0] = r0
        np.subtract(self.dl[s], c, out=zb[1:])         # deadline - end: the slack of each visit
        tmp = self.fbuf[:L]
        np.minimum.accumulate(zb[:0:-1], out=tmp[::-1])
        tmp += c
        self.lat[s] = tmp                              # L_j
        np.minimum.accumulate(zb, out=zb)              # y_k = min(ready, dl_i - c_i, i <= k)
        yprev = zb[:-1]                                # the warp at k is y_{k-1} - y_k
        c -= leg
        c += yprev
        self.xp[s] = c                                 # end at the node before
        zL = float(zb[-1])
        self.wbase[s] = zL - yprev                     # warp before minus the route's warp
        legd = self.distflat[li]
        self.legd[s] = legd
        self.pidx[s] = prevs + tS
        if joined == -2:
            self.ridx[s] = s + tS
            self.own_[s] = m
        elif joined >= 0:
            self.ridx[joined] = joined + tS
            self.own_[joined] = m
        last = seq[-1]
        back = float(self.inst.ret_dist[last, m]) if self.returns else 0.0
        self.pidx[e] = tS + last
        self.xp[e] = zL + cL
        self.legd[e] = back
        self.rd[e] = float(np.add.reduce(legd)) + back
        self.rw[e] = r0 - zL

    def load(self, routes: list[list[int]]) -> None:
        n, F, I = self.n, self.F, self.I
        self.routes = [list(r) for r in routes]
        I[OWN, :n], F[WBASE, :n] = -1, np.inf
        I[OWN, n:] = np.arange(self.M)
        I[RIDX, n:] = 0
        F[LAT, n:], F[WBASE, n:] = np.inf, 0.0
        for m in range(self.M):
            self._refresh(m)
        self.Fs, self.Is = F.copy(), I.copy()

    # -- recreate ------------------------------------------------------------------------------
    def _price(self, c: int, lam: float) -> np.ndarray:
        """Cost of inserting c at every slot: distance added + lam x warp added (inf: no place)."""
        dlc = self.dl[c]
        ec, cost = self.AA[c].take(self.pidx, axis=1)
        ec += self.xp                                  # end at c
        ej = np.minimum(ec, dlc)
        ej += self.Bf[c].take(self.ridx)
        ej -= self.lat                                 # warp added after c
        np.maximum(ej, 0.0, out=ej)
        ec -= dlc                                      # warp at c
        np.maximum(ec, 0.0, out=ec)
        ec += ej
        ec += self.wbase
        ec *= lam
        cost += self.Bd[c]
        cost -= self.legd
        cost += ec
        return cost

    def _best_place(self, c: int, lam: float) -> tuple[int, int, float]:
        """(route, position, cost) of the cheapest insertion of c, with SISR's blinks (each place
        skipped with probability BLINK)."""
        cost = self._price(c, lam)
        o = int(self.rng.random() * BLINKS)
        cost += self.blink[o:o + self.S]
        k = int(cost.argmin())
        if not math.isfinite(cost[k]):                 # every place blinked: take the best anyway
            cost = self._price(c, lam)
            k = int(cost.argmin())
        if k >= self.n:
            m = k - self.n
            return m, len(self.routes[m]), float(cost[k])
        m = int(self.own_[k])
        return m, self.routes[m].index(k), float(cost[k])

    def _recreate(self, removed: list[int], lam: float, limit: float = math.inf) -> bool:
        """Insert the removed targets one by one at their cheapest places. Insertions only add
        cost (flight distances obey the triangle inequality, warp only grows), so once the cost
        reaches `limit` (what the annealing rule would accept) the step is given up: False."""
        rng = self.rng
        u = rng.random()
        if u < 4 / 11:
            rng.shuffle(removed)
        elif u < 8 / 11:
            removed.sort(key=self.dlist.__getitem__)
        elif u < 10 / 11:
            removed.sort(key=self.home.__getitem__, reverse=True)
        else:
            removed.sort(key=self.home.__getitem__)
        cost = float(np.add.reduce(self.rd[self.n:])) + lam * float(np.add.reduce(self.rw[self.n:]))
        for c in removed:
            m, q, dc = self._best_place(c, lam)
            cost += dc
            if cost >= limit:
                return False
            self.routes[m].insert(q, c)
            self._refresh(m, c)
        return True

    # -- ruin ----------------------------------------------------------------------------------
    def _unroute(self, targets: list[int]) -> None:
        """Mark targets as on no route: no place before them (their routes are refreshed apart)."""
        self.own_[targets] = -1
        self.wbase[targets] = np.inf

    def _ruin(self) -> tuple[list[int], set[int]]:
        rng, routes, own = self.rng, self.routes, self.own_
        sizes = [len(r) for r in routes if r]
        ls_max = min(L_MAX, sum(sizes) / max(1, len(sizes)))
        ks_max = 4.0 * C_BAR / (1.0 + ls_max) - 1.0
        ks = int(rng.uniform(1.0, ks_max + 1.0))
        seed = int(rng.random() * self.n)
        removed: list[int] = []
        ruined: set[int] = set()
        for c in [seed] + self.adj[seed]:
            if len(ruined) >= ks:
                break
            m = int(own[c])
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
                lo = _pick(rng, max(0, pos - span + 1), min(pos, len(r) - span))
                k0 = _pick(rng, 1, span - keep - 1) if span - keep > 1 else 1
                part = r[lo:lo + span]
                out = part[:k0] + part[k0 + keep:]
            else:
                lo = _pick(rng, max(0, pos - ln + 1), min(pos, len(r) - ln))
                out = r[lo:lo + ln]
            gone = set(out)
            routes[m] = [x for x in r if x not in gone]
            removed.extend(out)
            ruined.add(m)
        self._unroute(removed)
        for m in ruined:
            self._refresh(m, -1)
        return removed, ruined

    def _empty_route(self, limit: float) -> bool:
        """Move every target of a short route (the shorter of two drawn) to the other routes.
        Why: open routes pay a flight from each used UAV's start; string removals rarely empty
        a route, since its last targets are cheapest where they are, so a plan using one UAV
        too many stays so. False when given up (see _recreate)."""
        full = [m for m in range(self.M) if self.routes[m]]
        if len(full) < 2:
            return False
        a, b = self.rng.sample(full, 2)
        m = a if len(self.routes[a]) <= len(self.routes[b]) else b
        removed = self.routes[m]
        self.routes[m] = []
        self._unroute(removed)
        self._refresh(m)
        e = self.n + m
        self.wbase[e] = np.inf                         # no place on route m itself
        done = self._recreate(removed, self.lam, limit)
        self.wbase[e] = 0.0
        return done

    def _swap_routes(self) -> bool:
        """Give two UAVs each other's whole route (which UAV takes which cluster: a move that
        string removals need many worsening steps for)."""
        m1, m2 = self.rng.sample(range(self.M), 2)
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
        rng, own = self.rng, self.own_
        k = rng.randrange(self.n)
        a_m = int(own[k])
        near = [x for x in self.adj[k][:10] if own[x] != a_m]
        if not near:
            return
        k2 = near[rng.randrange(len(near))]
        b_m = int(own[k2])
        a, b = self.routes[a_m], self.routes[b_m]
        p, q = a.index(k), b.index(k2)
        self.routes[a_m], self.routes[b_m] = a[:p + 1] + b[q:], b[:q] + a[p + 1:]
        self._refresh(a_m)
        self._refresh(b_m)

    def _polish(self, until: float | None, clock: Callable[[], float]) -> None:
        """Descend from the best plan (single relocations until none gains, or the clock reads
        `until`); keep the result if it is on time."""
        from groundstation.planner.descent import descend
        self.load(self.best_routes)
        if descend(self, until=until, clock=clock) > 0.0 and float(self.rwarp.sum()) == 0.0:
            self.best_routes = [r[:] for r in self.routes]
            self.best_key = (False, float(self.rdist.sum()))

    # -- main loop -----------------------------------------------------------------------------
    def fork(self, seed: int) -> "RuinRecreate":
        """A second search on the same instance: shares the read-only tables, owns its state."""
        o = object.__new__(RuinRecreate)
        o.__dict__.update(self.__dict__)
        o.rng = random.Random(seed)
        o.F, o.I, o.Fs, o.Is = self.F.copy(), self.I.copy(), self.Fs.copy(), self.Is.copy()
        o.fbuf, o.zbuf = self.fbuf.copy(), self.zbuf.copy()
        o._views()
        o.routes = [r[:] for r in self.routes]
        o.best_routes = [r[:] for r in self.best_routes]
        return o

    def _start(self, routes: list[list[int]]) -> None:
        self.load(routes)
        self.lam0 = self.lam = float(np.mean([t.cruise_speed for t in self.inst.scenario.uav_types]))
        self.D, self.Wt = float(self.rdist.sum()), float(self.rwarp.sum())
        self.cur = self.D + self.lam * self.Wt
        self.best_key = (self.Wt > 0.0, self.Wt if self.Wt > 0 else self.D)
        self.best_routes, self.best_at, self.it, self.n_ok = [r[:] for r in self.routes], 0, 0, 0

    def _step(self, temp: float, it: int) -> None:
        """One ruin-and-recreate (or route swap, or tail exchange), accepted by the annealing
        rule; `it` is the global iteration number recorded as best_at."""
        self.it += 1
        if self.it % ADAPT_EVERY == 0:         # warp price: about FEASIBLE_SHARE plans on time
            share, self.n_ok = self.n_ok / ADAPT_EVERY, 0
            lam = self.lam
            lam = min(lam * 1.25, self.lam0 * 1e3) if share < FEASIBLE_SHARE - 0.1 else \
                max(lam / 1.25, self.lam0 * 1e-2) if share > FEASIBLE_SHARE + 0.1 else lam
            self.lam = lam
            self.cur = self.D + lam * self.Wt
        saved = [r[:] for r in self.routes]
        np.copyto(self.Fs, self.F)
        np.copyto(self.Is, self.I)
        thr = self.cur - temp * math.log(self.rng.random() or 1e-300)    # accept below thr
        u = self.rng.random()
        done = True
        if self.M > 1 and u < SWAP_P:
            self._swap_routes()
        elif self.M > 1 and u < SWAP_P + TAIL_P:
            self._tail_exchange()
        elif self.M > 1 and u < SWAP_P + TAIL_P + EMPTY_P:
            done = self._empty_route(thr + 1e-7 * abs(thr))
        else:
            removed, _ = self._ruin()
            done = self._recreate(removed, self.lam, thr + 1e-7 * abs(thr))
        if done:
            nD, nW = float(self.rdist.sum()), float(self.rwarp.sum())
            new = nD + self.lam * nW
        if done and new < thr:
            self.cur, self.D, self.Wt = new, nD, nW
            key = (nW > 0.0, nW if nW > 0 else nD)
            if key < self.best_key:
                self.best_key, self.best_routes, self.best_at = key, [r[:] for r in self.routes], it
        else:
            self.routes = saved
            np.copyto(self.F, self.Fs)
            np.copyto(self.I, self.Is)
        self.n_ok += self.Wt == 0.0

    def run(self, routes: list[list[int]], time_limit: float | None = 5.0, max_iter: int | None = None,
            lanes: int | None = None, clock: Callable[[], float] = time.perf_counter) -> Result:
        """Anneal from `routes`; stops at `time_limit` s or after `max_iter` steps in all. For the
        first LANE_SHARE of the budget `lanes` searches (seeded apart) take turns; then the best
        lane goes on alone. The best plan without warp (every deadline met) is returned, else
        the least-warped one, after a greedy descent (descent.py)."""
        self._start(routes)
        if self.n < 2 and self.Wt == 0.0:
            return Result(self.best_routes, self.D, 0, 0, True)
        lanes = int(LANES if lanes is None else lanes)
        pool = [self] + [self.fork(self.rng.getrandbits(31)) for _ in range(max(1, lanes) - 1)]
        t0, tf = T0_REL * self.scale, TF_REL * self.scale
        start = clock()
        it = 0
        while True:
            if max_iter is not None:
                if it >= max_iter:
                    break
                frac = it / max_iter
            else:
                frac = (clock() - start) / (time_limit * (1.0 - DESCENT))
                if frac >= 1.0:
                    break
            if len(pool) > 1 and frac >= LANE_SHARE:
                pool = [min(pool, key=lambda x: x.best_key)]
            temp = t0 * (tf / t0) ** frac
            for lane in pool:
                it += 1
                lane._step(temp, it)
        win = min(pool, key=lambda x: x.best_key)
        if not win.best_key[0]:
            win._polish(None if max_iter is not None else start + time_limit, clock)
        return Result(win.best_routes, win.best_key[1], it, win.best_at, not win.best_key[0])
