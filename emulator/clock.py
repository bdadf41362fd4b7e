"""Injectable simulation clocks: real time, accelerated, or lockstep (advanced only by a driver).

The emulator's flight physics and telemetry schedule run on sim time, in fixed ticks; the clock
only says how sim time maps to the wall. Link-level timeouts (peer expiry, protocol retries) stay on
the wall clock, because the programs on the other end of the socket live there.
"""
from __future__ import annotations

import math
import time


class Clock:
    """Maps sim time to wall time. `wall_deadline(t)` is when sim time t is due (None: never, on its own)."""

    lockstep = False

    def start(self, sim_now: float) -> None:
        raise NotImplementedError

    def wall_deadline(self, sim_t: float) -> float | None:
        raise NotImplementedError


class RealClock(Clock):
    """Real time times `speed` (1.0 = real time, 10 = ten times faster, math.inf = as fast as possible)."""

    def __init__(self, speed: float = 1.0, wall=time.monotonic):
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed = float(speed)
        self.wall = wall
        self._wall0 = None
        self._sim0 = 0.0

    def start(self, sim_now: float) -> None:
        self._wall0, self._sim0 = self.wall(), sim_now

    def wall_deadline(self, sim_t: float) -> float | None:
        if self._wall0 is None:
            self.start(0.0)
        if math.isinf(self.speed):
            return self._wall0
        return self._wall0 + (sim_t - self._sim0) / self.speed

    def resync(self, sim_now: float) -> None:
        """After falling far behind, stop trying to catch up (keeps a slow machine from bursting)."""
        self.start(sim_now)


class LockstepClock(Clock):
    """Sim time never advances on its own: the driver calls Emulator.step()/advance()."""

    lockstep = True

    def start(self, sim_now: float) -> None:
        pass

    def wall_deadline(self, sim_t: float) -> float | None:
        return None
