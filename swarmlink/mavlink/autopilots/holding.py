"""What a vehicle holds after an upload that failed, found by reading its mission back.

Why: an upload that ends early leaves different things on different autopilots - ArduPilot writes
items as they arrive (the new items 0..k-1, then the old ones up to the new count), PX4 keeps the old
mission until the new one is complete - and a ground station must say which, from what it reads back,
not from what it believes the autopilot does. Pure: the missions in, a Holding out.

    h = holding(new, old, got, ap.storage)   # new: as uploaded; old, got: as downloaded (None: unknown)
    h.kind in ("new", "old", "partial", "other", "empty"); h.written; h.describe()
    h, ok = readback_verdict(op.result, new, got, ap.storage, old)   # the failed upload a success after all?

`readback_verdict` is the one rule every upload asks after a failure (`swarm mission upload`, the run's
start-up uploads, its re-plan uploads in flight, an agent's handover edit): a failure once the last
item was out (`Result.after_last`) with a read-back that is the whole new mission was only a lost
final ACK (ArduPilot answers the re-sent last item with MAV_MISSION_ERROR once it stored the mission).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from ..items import MissionItem
from .storage import MissionStorage, item_difference, readback_difference

__all__ = ["Holding", "holding", "readback_verdict"]


@dataclass(frozen=True)
class Holding:
    kind: str                  # new (all of it), old (intact), partial, other, empty
    count: int                 # items the vehicle holds
    written: int = 0           # partial: items 0..written-1 are the new mission's
    old_after: bool = False    # partial: the items after them are the old mission's
    old_known: bool = True     # the mission before the upload was read (else "old" cannot be told)

    def describe(self) -> str:
        if self.kind == "new":
            return f"the whole new mission ({self.count} items, read back equal: only the final ACK was lost)"
        if self.kind == "old":
            return f"old mission intact ({self.count} items)"
        if self.kind == "empty":
            return "no mission (0 items)"
        if self.kind == "partial":
            k = self.written
            rest = ""
            if self.count > k:
                rest = (f", then items {k}..{self.count - 1} of the old one" if self.old_after else
                        f", then items {k}..{self.count - 1} of {'neither' if self.old_known else 'another one'}")
            return f"partial mission: items 0..{k - 1} of the new one{rest} ({self.count} items)"
        if not self.old_known:
            return f"a mission that is not the new one ({self.count} items: the old one, if unchanged)"
        return f"a mission that is neither the new nor the old one ({self.count} items)"


def _same(a: MissionItem, b: MissionItem, k: int, skip_home: bool) -> bool:
    if skip_home and k == 0:
        return a.command == b.command
    return not item_difference(a.with_seq(k), b.with_seq(k))


def holding(new: Sequence[MissionItem], old: Sequence[MissionItem] | None, got: Sequence[MissionItem],
            storage: MissionStorage) -> Holding:
    """Which of `new` (as uploaded) and `old` (as read back before the upload) `got` is made of, under
    the storage's rules (its download transforms; item 0 only by command where it is the home)."""
    skip = storage.home_item
    n = len(got)
    if not n:
        return Holding("empty", 0)
    expected = []
    for k, it in enumerate(new):                 # what the store keeps of each, up to one it refuses
        if storage.check(it, index=k, count=len(new)) is not None:
            break
        expected.append(storage.stored(it).with_seq(k))
    if len(expected) == len(new) and not readback_difference(expected, list(got), skip_home=skip):
        return Holding("new", n)
    if old is not None and not readback_difference(list(old), list(got), skip_home=skip):
        return Holding("old", n)
    k = 0
    start = 1 if skip else 0        # the home item is the vehicle's on both: it proves nothing
    while k < min(n, len(expected)) and _same(expected[k], got[k], k, skip):
        k += 1
    known = old is not None
    if k <= start:
        return Holding("other", n, old_known=known)
    after = known and len(old) >= n and all(_same(old[j], got[j], j, skip) for j in range(k, n))
    return Holding("partial", n, written=k, old_after=after and n > k, old_known=known)


def readback_verdict(result, new: Sequence[MissionItem], got: Sequence[MissionItem], storage: MissionStorage,
                     old: Sequence[MissionItem] | None = None) -> tuple[Holding, bool]:
    """What the vehicle holds after the failed upload `result` of `new` (read back as `got`), and whether
    the upload succeeded after all: it failed after its last item was sent and the vehicle holds the
    whole new mission, so only the final ACK was lost. Never True for a failure before the last item."""
    h = holding(new, old, got, storage)
    return h, bool(getattr(result, "after_last", False)) and h.kind == "new"
