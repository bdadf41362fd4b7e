"""Ruin-and-recreate annealing for the distance objective (SISR: Christiaens & Vanden Berghe,
"Slack Induction by String Removals for Vehicle Routing Problems", Transp. Sci. 2020).

Why: the single-target moves of `anneal.Annealer` cannot move a whole cluster from one UAV to
another on clustered instances; removing a few strings of neighbouring targets from several
routes and re-inserting them one by one (cheapest place, with "blinks") can. Each step is
accepted by the simulated-annealing rule (the paper's method is SA; SISR's own acceptance is
this one too), with a geometric cooling over the budget.

Every limit is soft during the search, as in HGS: lam per second of time warp (a missed deadline
or endurance, Vidal et al.'s concatenation, with ready times as waits) and lamc per unit of load
over capacity, each adapted so that about half the visited plans keep it; only plans that keep
every limit are kept as the best. The steps run in rrstep.py (compiled when numba is there), in
chunks between clock readings. The caller re-scores the result with `evaluator.evaluate`.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from groundstation.planner import rrstep
from groundstation.planner.instance import Instance
from groundstation.planner.kernel import COMPILED, RDIST, RLOAD, RWARP, jit
from groundstation.planner.routes import Routes

BLINK = 0.01           # probability of skipping an insertion place (SISR's blink rate)
ADAPT_EVERY = 50       # steps between updates of the penalty prices
FEASIBLE_SHARE = 0.5   # target share of visited plans that keep each limit
FREEZE = 0.5           # from this share of the budget on, prices only rise. Why: a price that keeps
                       # falling and rising lets the plan drift above the best into cheap violations
                       # and back (measured at 1000 targets: no new best in the last 40% of the budget)
T0_REL, TF_REL = 3.0, 0.03    # temperatures, relative to the mean nearest-neighbour distance
LANES = 4              # searches run side by side at first (see run)
LANE_SHARE = 0.2       # share of the budget they take turns in
ONE_LANE_N = 500       # from this many targets, one search from the start. Why: there a budget of a
                       # minute buys too few steps for four; measured on R1_10_1 (1000 targets) at an
                       # equal 300k steps, seeds 0 and 1: 0.45% and 0.70% shorter with one lane
DESCENT = 0.03         # share of a time budget left for the final descent
CHUNK = 64             # steps per compiled call between clock readings
LAM_HARD = 1e6         # price of a violation while descending: a move that breaks a limit never pays


@dataclass(frozen=True)
class Result:
    routes: list[list[int]]
    distance: float
    iterations: int
    best_at: int
    feasible: bool


@jit
def seed_rng(seed):
    np.random.seed(seed)


@jit
def anneal(st, ds, best, steps, t0, tf, f0, f1, pen, it0):
    """`steps` annealing steps, the temperature going from t0 (tf/t0)^f0 to t0 (tf/t0)^f1.
    pen: [cur, lam, lamc, lam0, lamc0, ok_warp, ok_load, n_adapt, best_feasible, best_value,
    best_at] (updated in place); the prices adapt every ADAPT_EVERY steps (only upwards from
    FREEZE on); `best` gets the SUCC/PRED/OWN rows of a new best plan."""
    R, cap, M = ds[2], st[7], st[16]
    for q in range(steps):
        f = f0 + (f1 - f0) * q / max(1, steps)
        temp = t0 * (tf / t0) ** f
        acc, cur = rrstep.step(st, ds, temp, pen[1], pen[2], pen[0], 0.01)
        pen[0] = cur
        w, x, d = 0.0, 0.0, 0.0
        for m in range(M):
            w += R[RWARP, m]
            d += R[RDIST, m]
            if R[RLOAD, m] > cap[m]:
                x += R[RLOAD, m] - cap[m]
        pen[5] += w == 0.0
        pen[6] += x <= 1e-9
        pen[7] += 1
        if pen[7] >= ADAPT_EVERY:         # prices: about half the visited plans keep each limit
            for k, row in ((5, 1), (6, 2)):
                share = pen[k] / pen[7]
                if share < FEASIBLE_SHARE - 0.1:
                    pen[row] = min(pen[row] * 1.25, pen[row + 2] * 1e5)
                elif share > FEASIBLE_SHARE + 0.1 and f < FREEZE:
                    pen[row] = max(pen[row] / 1.25, pen[row + 2] * 1e-2)
                pen[k] = 0.0
            pen[7] = 0.0
            pen[0] = rrstep.total(st, ds, pen[1], pen[2])
        if acc:
            feas = w == 0.0 and x <= 1e-9
            v = d if feas else w + x
            if (feas and (pen[8] == 0.0 or v < pen[9])) or (not feas and pen[8] == 0.0 and v < pen[9]):
                pen[8] = 1.0 if feas else 0.0
                pen[9] = v
                pen[10] = it0 + q + 1
                best[:, :] = ds[0][:, :]


class RuinRecreate:
    """Anytime SISR search minimizing total flight distance, every limit hard at the end."""

    def __init__(self, inst: Instance, seed: int = 0):
        self.inst = inst
        self.n, self.M = inst.n, inst.m
        self.seed = seed
        self.state = Routes(inst)
        n = inst.n
        d = inst.dist[:n, :n] + inst.dist[:n, :n].T
        if n > 1:
            np.fill_diagonal(d, np.inf)
            self.scale = float(np.mean(np.min(d - inst.dist[:n, :n].T, axis=1)))   # nearest neighbour
        else:
            self.scale = 1.0
        self.lam0 = float(np.mean([t.cruise_speed for t in inst.scenario.uav_types]))
        dem = inst.demand[inst.demand > 0]
        self.lamc0 = self.scale / float(dem.mean()) if len(dem) else 1.0

    def insertion_plan(self) -> list[list[int]]:
        """Every target inserted at its cheapest place, from empty routes, in a random order (the
        other lanes' start: often far shorter than list scheduling's, and different each time)."""
        s = self.state.copy()
        s.load([[] for _ in range(self.M)])
        rrstep.reinsert(s.st, s.ds, np.arange(self.n, dtype=np.int64), self.lam0 * 1e3, self.lamc0 * 1e3)
        return s.routes()

    def warm(self, routes: list[list[int]]) -> bool:
        """Run every kernel once on this instance, so that numba compiles them (once per install,
        ~40 s on a busy 2-core machine) or loads them from its cache (well under a second) before
        a time limit starts. Returns whether it compiled. Why: a compile inside the budget left the
        search no time at all the first time."""
        kernels = (anneal, rrstep.descend, rrstep.reinsert, rrstep.refresh_route, rrstep.relink)
        if not COMPILED or all(k.signatures for k in kernels) or self.n < 2:
            return False
        self.run(routes, time_limit=None, max_iter=CHUNK, lanes=2)
        s = self.state.copy()
        rrstep.descend(s.st, s.ds, LAM_HARD, LAM_HARD, 0)
        return any(sum(k.stats.cache_misses.values()) for k in kernels)

    def _lane(self, routes: list[list[int]]) -> tuple:
        s = self.state.copy()
        s.load(routes)
        return self._begin(s)

    def _begin(self, s: Routes, prices: tuple[float, float] | None = None) -> tuple:
        """(state, its search figures for `anneal`, its best rows) starting at s."""
        lam, lamc = prices or (self.lam0, self.lamc0)
        pen = np.array([s.cost(lam, lamc), lam, lamc, self.lam0, self.lamc0, 0.0, 0.0, 0.0,
                        1.0 if s.feasible else 0.0, s.distance if s.feasible else s.warp + s.excess, 0.0])
        return s, pen, s.ds[0].copy()

    def run(self, routes: list[list[int]], time_limit: float | None = 5.0, max_iter: int | None = None,
            lanes: int | None = None, clock: Callable[[], float] = time.perf_counter) -> Result:
        """Anneal from `routes`; stops at `time_limit` s (read from `clock`) or after `max_iter`
        steps in all. For the first LANE_SHARE of the budget `lanes` searches take turns (by
        default LANES, one from ONE_LANE_N targets on), then the best of them goes on alone. The
        best plan that keeps every limit is returned, else the least violating one, after a greedy
        descent."""
        start = clock()
        seed_rng(self.seed)
        pool = [self._lane(routes if k % 2 == 0 else self.insertion_plan())
                for k in range(max(1, (LANES if self.n < ONE_LANE_N else 1) if lanes is None else lanes))]
        if self.n < 2:
            s = pool[0][0]
            return Result(s.routes(), s.distance, 0, 0, s.feasible)
        t0, tf = T0_REL * self.scale, TF_REL * self.scale
        it = 0
        budget = None if max_iter is not None else time_limit * (1.0 - DESCENT)

        def progress() -> float:
            return it / max_iter if max_iter is not None else (clock() - start) / budget

        while True:
            frac = progress()
            if frac >= 1.0:
                break
            if len(pool) > 1 and frac >= LANE_SHARE:
                pool = [min(pool, key=lambda x: (-x[1][8], x[1][9]))]
            k = CHUNK if max_iter is None else min(CHUNK, max_iter - it)
            f1 = min(1.0, frac + k / max_iter) if max_iter is not None else frac
            for s, pen, best in pool:
                anneal(s.st, s.ds, best, k, t0, tf, frac, f1, pen, it)
                it += k
        s, pen, best = min(pool, key=lambda x: (-x[1][8], x[1][9]))
        s.ds[0][:, :] = best
        for m in range(self.M):
            rrstep.refresh_route(m, s.st, s.ds)
        if s.feasible:
            rrstep.descend(s.st, s.ds, LAM_HARD, LAM_HARD, 8)
        return Result(s.routes(), s.distance, it, int(pen[10]), s.feasible)
