"""What an agent's collaboration FSM sends, and when.

A collaboration round is a chain of bus hops (request -> offers -> award -> acknowledgement), and
past 16 vehicles the agents answering it share one thread (vehicle_agent.pool.AgentPool): whatever
one agent spends on what nobody waits for - the transitions it publishes for the record, its
FSM-input batch (swarmlink.record.fsm) - delays the next agent's answer. So an Outbox puts the
protocol messages on the bus at once and, when `deferred`, keeps the rest until `flush()`, which
the pool calls once every agent's mail is served; a standalone agent flushes after each step.
InsertWork and RemoveWork are the agent's own business (its mission client): handed back.
The metadata sidecar of a mission the agent uploaded (PX4) goes out at once (`sidecar`) and again every
RESEND_EVERY s at `flush()`, RESENDS times (until a newer one replaces it): a bus message can be lost
(a subscription that reaches the router after the first put, a router restart), the ground station's
take_sidecar is idempotent, and without the sidecar it cannot decode the mission the agent flies."""
from __future__ import annotations

import logging
import time
from typing import Any, Callable

from swarmlink.bus import keys as bus_keys
from swarmlink.bus.messages import MissionSidecar
from swarmlink.collab.messages import Transition, publish
from swarmlink.collab.values import InsertWork, RemoveWork

log = logging.getLogger("vehicle_agent")
RESEND_EVERY = 1.0          # wall s between sends of the same sidecar
RESENDS = 10                # sends after the first (10 s: longer than a router restart)


class Outbox:
    def __init__(self, bus: Any, mission: str, tap: Any = None, deferred: bool = False,
                 wall: Callable[[], float] = time.monotonic):
        self.bus, self.mission, self.tap, self.deferred, self.wall = bus, mission, tap, deferred, wall
        self._later: list = []
        self._sidecars: dict[int, tuple[MissionSidecar, float, int]] = {}   # uav -> (message, next send, left)

    def send(self, out: list) -> list:
        """Publish the FSM's actions `out` (peers' first, transitions last); return the local ones."""
        local = []
        for m in sorted(out, key=lambda m: isinstance(m, Transition)):
            if isinstance(m, (InsertWork, RemoveWork)):
                local.append(m)
            elif self.deferred and isinstance(m, Transition):
                self._later.append(m)
            else:
                self._put(m)
        return local

    def flush(self) -> None:
        """What was kept back: the transitions, then the FSM inputs that led to them (one put)."""
        later, self._later = self._later, []
        for m in later:
            self._put(m)
        if self.tap is not None:
            self.tap.flush_due()
        now = self.wall()
        for uav, (m, due, left) in list(self._sidecars.items()):
            if now >= due:
                self._put_sidecar(uav, m)
                if left > 1:
                    self._sidecars[uav] = (m, now + RESEND_EVERY, left - 1)
                else:
                    del self._sidecars[uav]

    def _put(self, m: Any) -> None:
        try:
            publish(self.bus, m, self.mission)      # a request or award: to each UAV it names too
        except Exception as e:                      # a closed bus at shutdown
            log.debug("outbox %s: publish failed: %s", self.mission, e)

    def sidecar(self, uav: int, sidecar: Any, time: float | None) -> None:
        """The Sidecar of a mission this agent uploaded: the ground station decodes its read-back with it."""
        m = MissionSidecar(uav=uav, sidecar=sidecar.to_json(), time=time or 0.0)
        if RESENDS:
            self._sidecars[uav] = (m, self.wall() + RESEND_EVERY, RESENDS)
        self._put_sidecar(uav, m)

    def _put_sidecar(self, uav: int, m: MissionSidecar) -> None:
        try:
            self.bus.publish(bus_keys.uav_sidecar(self.mission, uav), m)
        except Exception as e:                      # a closed bus at shutdown
            log.warning("outbox %s: the sidecar of UAV %s not published: %s", self.mission, uav, e)
