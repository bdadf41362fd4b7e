"""AgentPool: many vehicle agents stepped round-robin by one thread.

For fleets where a thread per agent (each waking every `poll_wait`) would cost more than the
agents' own work; each agent's `step(0.0)` never blocks.
"""
from __future__ import annotations

import logging
import threading
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from vehicle_agent.agent import VehicleAgent

log = logging.getLogger("vehicle_agent")


class AgentPool:
    """agents: VehicleAgent objects (not started); `start()` runs them, `stop()` stops them all."""

    def __init__(self, agents: list["VehicleAgent"], poll_wait: float = 0.005):
        self.agents, self.poll_wait = list(agents), poll_wait
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.errors = 0

    def start(self) -> "AgentPool":
        self._thread = threading.Thread(target=self._run, name="agent-pool", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            for a in self.agents:
                try:
                    a.step(0.0)
                except Exception:
                    self.errors += 1
                    a.errors += 1
                    log.exception("agent %s: step failed", a.uav)
            self._stop.wait(self.poll_wait)

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        for a in self.agents:
            a.stop()
