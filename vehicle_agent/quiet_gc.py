"""Keep Python's cyclic garbage collector out of the collaboration rounds.

An agent process holds tens of thousands of long-lived objects once it is set up (imported modules,
pymavlink's message classes, compiled validators, each agent's cached flights and profile, Zenoh
wrappers). Every full collection walks all of them: measured in bench/bus.py, 50 agents in one
process, it is what lifts a round's p99 to ~2x its p90. `settle()` - called once set-up is over -
moves everything built so far into the permanent generation (gc.freeze: never scanned, never
freed; nothing there is garbage anyway) and lets the young generation fill further before a
collection, so the collections left only walk what the run itself allocates.
"""
from __future__ import annotations

import gc

YOUNG = 10_000     # allocations between two young-generation collections (CPython's default: 700)


def settle() -> None:
    gc.collect()                 # what set-up left as garbage goes now, not into the frozen heap
    gc.freeze()
    _, older, oldest = gc.get_threshold()
    gc.set_threshold(YOUNG, older, oldest)
