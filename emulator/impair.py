"""Seeded per-vehicle link impairment: loss, duplication, delay and reordering of datagrams.

`Impairer.fate()` says what happens to one datagram: a list of extra delays, one per copy delivered
(empty = lost). Each vehicle and direction has its own random stream derived from the run's seed,
so the same seed and the same traffic give the same fates.
"""
from __future__ import annotations

import random

from .config import Impairment

REORDER_HOLD = 0.03      # s a reordered datagram is held back beyond the link delay


class Impairer:
    def __init__(self, imp: Impairment, seed: int, network: int, sysid: int, direction: int):
        self.imp = imp
        self.rng = random.Random((seed * 1_000_003 + network * 1009 + sysid) * 2 + direction)
        self.dropped = self.duplicated = self.reordered = 0

    def fate(self) -> list[float]:
        imp, r = self.imp, self.rng.random
        if imp.loss and r() < imp.loss:
            self.dropped += 1
            return []
        delay = imp.delay
        if imp.reorder and r() < imp.reorder:
            self.reordered += 1
            delay += REORDER_HOLD + imp.delay
        out = [delay]
        if imp.duplicate and r() < imp.duplicate:
            self.duplicated += 1
            out.append(delay)
        return out
