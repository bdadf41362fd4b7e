"""Greedy descent for SISR's state: move single targets to their cheapest places until none gains.

Why: ruin-and-recreate rarely draws the one-target ruin that a plain relocation needs (a ruin
removes strings around a random seed, and blinks skip places), so its plans keep improving
single relocations (measured at 200 targets: 2 such moves left 0.17% of distance on the
table). Each relocation is exact and costs two route refreshes and one vectorised pricing of
every place (`RuinRecreate._price`), so a pass over 200 targets takes ~20 ms.
"""
from __future__ import annotations

import time
from typing import Callable, Iterable

LAM = 1e6          # warp price while descending: a move that breaks a deadline never pays
GAIN = 1e-6        # m: smaller gains are rounding


def relocate(rr, c: int, lam: float = LAM) -> float:
    """Move target c to its cheapest place (blinks off) if that gains; returns the distance
    gained (0.0: c stays where it was)."""
    n = rr.n
    m = int(rr.own_[c])
    route = rr.routes[m]
    e = n + m
    d0, w0 = float(rr.rd[e]), float(rr.rw[e])
    q0 = route.index(c)
    route.pop(q0)
    rr._unroute([c])
    rr._refresh(m, -1)
    gain = d0 - float(rr.rd[e]) + lam * (w0 - float(rr.rw[e]))
    cost = rr._price(c, lam)
    k = int(cost.argmin())
    dc = float(cost[k])
    if dc < gain - GAIN:
        m2 = k - n if k >= n else int(rr.own_[k])
        q = len(rr.routes[m2]) if k >= n else rr.routes[m2].index(k)
        rr.routes[m2].insert(q, c)
        rr._refresh(m2, c)
        return gain - dc
    route.insert(q0, c)
    rr._refresh(m, c)
    return 0.0


def descend(rr, targets: Iterable[int] | None = None, lam: float = LAM, passes: int = 8,
            until: float | None = None, clock: Callable[[], float] = time.perf_counter) -> float:
    """Relocation passes over `targets` (default: all) until a pass moves none (targets given:
    the next pass tries the moved ones again), or the clock reads `until`. Returns the gain."""
    todo = list(range(rr.n)) if targets is None else list(dict.fromkeys(targets))
    total = 0.0
    for _ in range(passes):
        moved = []
        for c in todo:
            if until is not None and clock() >= until:
                return total
            g = relocate(rr, c, lam)
            if g > 0.0:
                total += g
                moved.append(c)
        if not moved:
            break
        if targets is not None:
            todo = moved
    return total
