"""The parent's side of our child processes (the emulator, the agent pool): the environment they
start in, and their stderr - log lines "LEVEL name: text" - re-logged here, the last lines kept to
say why a child is gone."""
from __future__ import annotations

import logging
import os
import subprocess
from typing import IO, Iterable

LEVELS = {"DEBUG": logging.DEBUG, "INFO": logging.INFO, "WARNING": logging.WARNING, "ERROR": logging.ERROR,
          "CRITICAL": logging.CRITICAL}
LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"     # what a child's logging.basicConfig uses


def child_env() -> dict:
    """This environment, with the directory holding our packages first on the child's path (a run
    started from anywhere, installed or not, finds the same code)."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([root] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    return env


class ChildLog:
    """`read(stderr)` on a thread: each line re-logged on `log` at its own level (unknown: WARNING)."""

    def __init__(self, log: logging.Logger, keep: int = 20):
        self.log, self.keep = log, keep
        self.tail: list[str] = []

    def read(self, stream: IO[bytes] | Iterable[bytes] | None) -> None:
        for raw in stream or ():
            line = raw.decode(errors="replace").rstrip()
            self.tail = (self.tail + [line])[-self.keep:]
            level, _, text = line.partition(" ")
            self.log.log(LEVELS.get(level, logging.WARNING), "%s", text if level in LEVELS else line)

    def why_gone(self) -> str:
        tail = [s for s in self.tail if s.strip()]
        return tail[-1] if tail else "no output"


def stop_child(p: subprocess.Popen, timeout: float, what: str, log: logging.Logger) -> None:
    """Ask a child that reads "quit" on stdin to stop (then end its stdin: it stops on end of file
    too), wait up to `timeout` s, kill it if it is still there."""
    try:
        if p.poll() is None:
            p.stdin.write(b"quit\n")
            p.stdin.flush()
    except (BrokenPipeError, OSError, ValueError):
        pass
    try:
        p.stdin.close()
    except (BrokenPipeError, OSError):
        pass
    try:
        p.wait(timeout)
    except subprocess.TimeoutExpired:
        log.warning("%s process %d did not stop within %.0f s: killing it", what, p.pid, timeout)
        p.kill()
        p.wait()
