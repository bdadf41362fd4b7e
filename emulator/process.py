"""The emulator in a child process: the same Emulator, with its own interpreter (and its own GIL).

Why: `swarm run` hosts the ground-station loop, the agents and the recorder in one process; with
the emulator's 250 vehicles (and their telemetry) in it as well, every mission round trip waited
for the interpreter. A child process gets the other core.

    emu = EmulatorProcess(config, speed=20).start()   # child up, every vehicle's socket bound
    emu.address(sysid=3)                              # ('127.0.0.1', port), as Emulator.address
    emu.error                                         # the child's loop failure (text), or None
    emu.stop()                                        # always: stops and reaps the child

Wire, one line each way (the child is ours, the config is plain frozen dataclasses):
parent -> child stdin: base64(pickle((config, speed))), then "quit" or end of file (the parent is
gone: the child stops too, so a killed `swarm run` leaves no orphan). Child -> parent stdout: JSON
lines {"ready": [[network, sysid, host, port], ...]} or {"error": text}, later {"error": text} if
the loop fails, and {"stopped": sim_s, "rx": n, "tx": n} at the end. The child's log lines
(stderr) are re-logged by the parent under "emulator". Ctrl-C: the child ignores SIGINT (the
terminal sends it to the whole process group) and stops when the parent closes its stdin.
"""
from __future__ import annotations

import base64
import json
import logging
import pickle
import queue
import signal
import subprocess
import sys
import threading

from swarmlink.childproc import LOG_FORMAT, ChildLog, child_env, stop_child

from .config import EmulatorConfig

log = logging.getLogger("emulator")


class EmulatorProcessError(RuntimeError):
    """The child did not come up (bad config, a port in use, an import error); the message says why."""


class EmulatorProcess:
    def __init__(self, config: EmulatorConfig, speed: float = 1.0, *, start_timeout: float = 60.0,
                 python: str = sys.executable):
        self.config, self.speed, self.start_timeout, self.python = config, speed, start_timeout, python
        self.proc: subprocess.Popen | None = None
        self._lines: queue.Queue = queue.Queue()
        self._addresses: dict[tuple[int, int], tuple[str, int]] = {}
        self._threads: list[threading.Thread] = []
        self._stderr = ChildLog(log)
        self.error: str | None = None
        self.stats: dict = {}

    # ---- lifecycle --------------------------------------------------------------------------------
    def spawn(self) -> "EmulatorProcess":
        """Start the child and hand it the config, without waiting for it (start() waits)."""
        if self.proc is not None:
            return self
        self.config.validate()
        self.proc = subprocess.Popen([self.python, "-m", "emulator.process"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, close_fds=True,
                                     env=child_env())
        self._threads = [threading.Thread(target=self._read_stdout, name="emulator-out", daemon=True),
                         threading.Thread(target=self._read_stderr, name="emulator-err", daemon=True)]
        for t in self._threads:
            t.start()
        try:
            self.proc.stdin.write(base64.b64encode(pickle.dumps((self.config, self.speed))) + b"\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            pass                                 # gone already: start() says why
        return self

    def start(self) -> "EmulatorProcess":
        """The child up, every vehicle's socket bound (spawned first if spawn() was not called)."""
        if self._addresses:
            return self
        try:
            self.spawn()
            msg = self._next(self.start_timeout)
            if msg is None or "ready" not in msg:
                why = (msg or {}).get("error") or self._stderr.why_gone()
                raise EmulatorProcessError(f"the emulator process did not start: {why}")
            for net, sysid, host, port in msg["ready"]:
                self._addresses[(net, sysid)] = (host, port)
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self, timeout: float = 5.0) -> None:
        """Ask the child to stop, wait for it, kill it if it does not go; idempotent."""
        p, self.proc = self.proc, None
        if p is None:
            return
        stop_child(p, timeout, "emulator", log)
        for t in self._threads:
            t.join(1.0)
        while not self._lines.empty():
            self._take(self._lines.get_nowait())
        if p.returncode not in (0, -signal.SIGKILL) and self.error is None:
            self.error = f"emulator process exited with status {p.returncode}: {self._stderr.why_gone()}"

    def __enter__(self) -> "EmulatorProcess":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    def address(self, sysid: int, network: int = 0) -> tuple[str, int]:
        try:
            return self._addresses[(network, sysid)]
        except KeyError:
            raise KeyError(f"no vehicle with system id {sysid} on network {network}") from None

    def poll_error(self) -> str | None:
        """The child's loop failure, if it reported one since (non-blocking)."""
        while not self._lines.empty():
            self._take(self._lines.get_nowait())
        return self.error

    # ---- the pipes --------------------------------------------------------------------------------
    def _next(self, timeout: float) -> dict | None:
        try:
            return self._lines.get(timeout=timeout)
        except queue.Empty:
            return None

    def _take(self, msg) -> None:
        if msg is None:
            return
        if "error" in msg and self.error is None:
            self.error = msg["error"]
            log.error("emulator process: %s", msg["error"])
        if "stopped" in msg:
            self.stats = msg

    def _read_stdout(self) -> None:
        for raw in self.proc.stdout if self.proc else ():
            try:
                msg = json.loads(raw)
            except ValueError:
                log.warning("emulator process said: %s", raw.decode(errors="replace").rstrip())
                continue
            if isinstance(msg, dict):
                self._lines.put(msg)
        self._lines.put(None)                  # end of output: the child is gone

    def _read_stderr(self) -> None:
        self._stderr.read(self.proc.stderr if self.proc else None)


# ---- the child --------------------------------------------------------------------------------------
def _say(obj) -> None:
    sys.stdout.write(json.dumps(obj) + "\n")
    sys.stdout.flush()


def main() -> int:
    from .clock import RealClock
    from .config import ConfigError
    from .runner import Emulator

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format=LOG_FORMAT)
    line = sys.stdin.buffer.readline()
    if not line.strip() or line.strip() == b"quit":
        return 0                                   # stopped (or gone) before configuring us
    try:
        config, speed = pickle.loads(base64.b64decode(line))
        emu = Emulator(config.validate(), clock=RealClock(speed))
        emu.start()
    except (ConfigError, OSError, ValueError, pickle.UnpicklingError, EOFError) as e:
        _say({"error": str(e) or type(e).__name__})
        return 1
    quit_ = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: quit_.set())

    def read_stdin():
        for cmd in sys.stdin.buffer:
            if cmd.strip() == b"quit":
                break
        quit_.set()                            # "quit" or end of file: the parent is done (or gone)
    threading.Thread(target=read_stdin, name="stdin", daemon=True).start()
    try:
        _say({"ready": [[v.network, v.sysid, *emu.address(v.sysid, v.network)] for v in config.vehicles]})
        reported = False
        while not quit_.wait(0.25):
            if emu.error is not None and not reported:
                reported = True
                _say({"error": f"emulator loop failed: {emu.error!r}"})
    except BrokenPipeError:
        pass
    finally:
        emu.stop()
    try:
        _say({"stopped": round(emu.sim_time, 3), "rx": emu.net.rx_datagrams, "tx": emu.net.tx_datagrams})
    except BrokenPipeError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
