"""The agent's metadata sidecars: where its slack metadata lives when the autopilot stores no carrier (PX4).

Why the agent keeps them: the mission on the autopilot is the agent's durable memory, but a PX4
mission holds only standard items, so the metadata (targets, deadlines, slack, epochs) travels beside
it (swarmlink.mavlink.carriers.sidecar). The agent takes each Sidecar the ground station publishes
with its plan (`plan["sidecars"][uav]`) and each one it makes for its own uploads, and writes the
newest to `path` (when given) so a restarted agent recovers it. A sidecar is only ever applied to the
mission whose identity it carries (checksum of the items as stored, item count): never to another.

    store = SidecarStore(path)
    store.keep(Sidecar.from_json(text))
    store.find(downloaded_items, home_item=False)    # the Sidecar of exactly this mission, or None
    store.unknown_to(plan_sidecar_json, items)       # what to answer a ground station's plan with, or None
"""
from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Sequence

from swarmlink.mavlink.carriers import MissionFormatError, Sidecar, mission_identity

log = logging.getLogger("vehicle_agent")
KEEP = 4                   # sidecars remembered: the ground station's and the agent's last few uploads


class SidecarStore:
    def __init__(self, path: str | Path | None = None):
        self.path = Path(path) if path else None
        self._kept: list[Sidecar] = []
        if self.path is not None and self.path.exists():
            try:
                self._kept.append(Sidecar.from_json(self.path.read_text(encoding="utf-8")))
            except (OSError, MissionFormatError) as e:
                log.warning("sidecar file %s not used: %s", self.path, e)

    def keep(self, sidecar: Sidecar) -> None:
        """Remember `sidecar` (the newest first) and persist it."""
        self._kept = [sidecar] + [s for s in self._kept if s.identity != sidecar.identity][:KEEP - 1]
        if self.path is not None:
            tmp = self.path.with_suffix(self.path.suffix + ".tmp")
            try:
                tmp.write_text(sidecar.to_json(), encoding="utf-8")
                os.replace(tmp, self.path)            # a crash mid-write leaves the previous one
            except OSError as e:
                log.warning("could not persist the sidecar to %s: %s", self.path, e)

    def keep_json(self, text: str) -> bool:
        """A sidecar from the bus; False (and nothing kept) when it does not parse."""
        try:
            self.keep(Sidecar.from_json(text))
        except MissionFormatError as e:
            log.warning("sidecar from the ground station refused: %s", e)
            return False
        return True

    def find(self, items: Sequence, home_item: bool = False) -> Sidecar | None:
        """The kept Sidecar that belongs to exactly this (downloaded) mission, or None."""
        ident = mission_identity(list(items), home_item=home_item)
        for s in self._kept:
            if s.identity.matches(ident):
                return s
        return None

    def unknown_to(self, theirs: object, items: Sequence, home_item: bool = False) -> Sidecar | None:
        """The kept Sidecar of this mission when a ground station's plan carries another one (`theirs`:
        its JSON, or anything else: none): it cannot decode the mission without it (an agent's edit made
        while no ground station ran). None when it has it already, or when this store has none."""
        mine = self.find(items, home_item)
        if mine is None:
            return None
        try:
            known = Sidecar.from_json(theirs).identity if isinstance(theirs, str) else None
        except MissionFormatError:
            known = None
        return None if mine.identity == known else mine
