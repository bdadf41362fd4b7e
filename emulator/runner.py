"""Emulator: the sans-IO Emulation, its UDP shell and a clock, run in one background thread.

    emu = Emulator(EmulatorConfig(vehicles=grid(10), base_ports=(0,)), clock=RealClock(speed=10))
    emu.start()                       # sockets open, loop thread running
    emu.address(sysid=3)              # ('127.0.0.1', port) to point a GCS at
    emu.state(sysid=3)                # ground truth: position, mode, mission progress ...
    emu.stop()

With a LockstepClock sim time moves only in `step(n)` / `advance(seconds)` / `run_until(pred)`
(the network is still served between steps, so a test's GCS can talk to the vehicles).
All emulation state is touched only by the loop thread (or, before start(), by the caller);
public methods hand work to the loop and wait, so they are safe from any thread.
"""
from __future__ import annotations

import logging
import math
import queue
import socket
import threading
import time

from .clock import Clock, RealClock
from .config import EmulatorConfig
from .core import Emulation
from .net import Network

log = logging.getLogger("emulator")
MAX_BURST = 50            # ticks run back to back before the sockets are looked at again ...
BURST_WALL = 0.01         # ... or wall s of them: a slow or starved machine (each tick costs more) must not
                          # keep a ground station's mission item waiting behind a catch-up of 50 ticks
RESYNC_AFTER = 2.0        # wall s behind schedule after which the clock gives up catching up


class Emulator:
    def __init__(self, config: EmulatorConfig, clock: Clock | None = None, wall=time.monotonic):
        self.emu = Emulation(config)
        self.clock = clock or RealClock(1.0)
        self.wall = wall
        self.net = Network(self.emu, wall)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._jobs: queue.Queue = queue.Queue()
        self._wake_r = self._wake_w = None
        self.error: BaseException | None = None
        self.loop_wall_busy = 0.0

    # ---- lifecycle --------------------------------------------------------------------------------
    def start(self) -> "Emulator":
        self.net.open()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self.net.add_reader(self._wake_r, self._drain_wake)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        if self._thread is None:
            return
        self._stop.set()
        self._wake()
        self._thread.join(timeout)
        self._thread = None
        self.net.close()
        for s in (self._wake_r, self._wake_w):
            s.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # ---- calls into the loop ----------------------------------------------------------------------
    def call(self, fn, timeout: float = 30.0):
        """Run fn(emulation) on the loop thread (or here, if not started) and return its result."""
        if not self.running:
            return fn(self.emu)
        done = threading.Event()
        box = {}

        def job():
            try:
                box["r"] = fn(self.emu)
            except BaseException as e:  # noqa: BLE001 - re-raised in the caller's thread
                box["e"] = e
            done.set()
        self._jobs.put(job)
        self._wake()
        if not done.wait(timeout):
            raise TimeoutError("emulator loop did not answer")
        if "e" in box:
            raise box["e"]
        return box.get("r")

    def step(self, n: int = 1) -> float:
        """Advance n ticks (lockstep driving); returns the new sim time."""
        def run(emu):
            for _ in range(n):
                emu.tick(self.wall())
                self._flush()
            return emu.t
        return self.call(run)

    def advance(self, seconds: float) -> float:
        return self.step(max(1, int(round(seconds / self.emu.tick_s))))

    def run_until(self, pred, max_sim_s: float = 3600.0, chunk: int = 20) -> bool:
        """Step until pred(emulator) is true (checked every `chunk` ticks) or max_sim_s passes."""
        end = self.emu.t + max_sim_s
        while self.emu.t < end:
            if pred(self):
                return True
            self.step(chunk)
        return bool(pred(self))

    # ---- ground truth -----------------------------------------------------------------------------
    def _index(self, sysid: int, network: int = 0) -> int:
        try:
            return self.emu.index[(network, sysid)]
        except KeyError:
            raise KeyError(f"no vehicle with system id {sysid} on network {network}") from None

    def state(self, sysid: int, network: int = 0) -> dict:
        i = self._index(sysid, network)
        return self.call(lambda emu: emu.state(i))

    def states(self) -> list[dict]:
        return self.call(lambda emu: [emu.state(i) for i in range(emu.n)])

    def positions(self):
        return self.call(lambda emu: emu.fleet.pos.copy())

    def address(self, sysid: int, network: int = 0) -> tuple[str, int]:
        return self.net.address(self._index(sysid, network))

    # ---- live interventions -------------------------------------------------------------------------
    def disturb(self, sysid: int, kind: str, duration: float = math.inf, factor: float = 1.0,
                network: int = 0) -> None:
        """Apply a disturbance now (hold / slow / link_loss / failure), as a scenario's would at its time."""
        from .config import DISTURBANCE_KINDS, Disturbance
        if kind not in DISTURBANCE_KINDS:
            raise ValueError(f"unknown disturbance kind {kind!r} (known: {', '.join(DISTURBANCE_KINDS)})")
        i = self._index(sysid, network)
        d = Disturbance(sysid, 0.0, kind, duration, factor, network)
        self.call(lambda emu: emu._disturb(i, d, emu.t))

    def set_impairment(self, sysid: int, impairment, network: int = 0) -> None:
        """Change one vehicle's link impairment (both directions) from now on."""
        from .impair import Impairer
        i = self._index(sysid, network)
        seed = self.emu.config.seed

        def apply(emu):
            on = impairment.active
            self.net.imp_out[i] = Impairer(impairment, seed, network, sysid, 0) if on else None
            self.net.imp_in[i] = Impairer(impairment, seed, network, sysid, 1) if on else None
        self.call(apply)

    @property
    def sim_time(self) -> float:
        return self.emu.t

    # ---- the loop ---------------------------------------------------------------------------------
    def _wake(self) -> None:
        try:
            self._wake_w.send(b"x")
        except OSError:
            pass

    def _drain_wake(self) -> None:
        try:
            while self._wake_r.recv(4096):
                pass
        except (BlockingIOError, InterruptedError):
            pass

    def _flush(self) -> None:
        out = self.emu.take_output()
        if out and self.net.socks:          # not started: nobody to send to
            self.net.send(out)

    def _run(self) -> None:
        emu, clock, net = self.emu, self.clock, self.net
        clock.start(emu.t)
        lock = clock.lockstep
        try:
            while not self._stop.is_set():
                wall = self.wall()
                timeout = 0.1
                if not lock:
                    due = clock.wall_deadline(emu.t + emu.tick_s)
                    timeout = min(timeout, max(0.0, due - wall))
                nd = net.next_delayed()
                if nd is not None:
                    timeout = min(timeout, max(0.0, nd - wall))
                if emu._transfers:
                    timeout = min(timeout, 0.02)
                net.serve(timeout)
                while not self._jobs.empty():
                    self._jobs.get_nowait()()
                wall = self.wall()
                emu.poll(wall)
                if not lock:
                    burst, until = 0, wall + BURST_WALL
                    while burst < MAX_BURST and clock.wall_deadline(emu.t + emu.tick_s) <= wall:
                        emu.tick(wall)
                        self._flush()
                        burst += 1
                        if self.wall() >= until:
                            break
                    if burst and not math.isinf(getattr(clock, "speed", 1.0)):
                        lag = wall - clock.wall_deadline(emu.t)
                        if lag > RESYNC_AFTER:
                            log.warning("emulator %.1f s behind real time: resyncing the clock", lag)
                            clock.resync(emu.t)
                self._flush()
        except BaseException as e:  # noqa: BLE001 - reported by the owner, never silently lost
            self.error = e
            log.exception("emulator loop stopped")
