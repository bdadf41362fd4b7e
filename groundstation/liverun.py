"""The live runs of this user: one small file per `swarm run`, so `swarm status`, `swarm command` and
`swarm target add` find the run from any directory, and two runs never overwrite each other's.

Why a per-user runtime directory and not ./logs: the operator's terminal is seldom in the directory the
run was started from, and two runs in one directory used to share one file. Each file is keyed by the
run (its process id and start time) and lists its mission, bus endpoint, recording and process id; a
file whose process is gone is stale and ignored (and removed).

    path = register("demo", "tcp/127.0.0.1:7447", "logs/demo.mcap")    # swarm run, at start
    unregister(path)                                                  # swarm run, at the end
    runs()                       -> [{"mission", "endpoint", "mcap", "pid", "started", "file"}, ...]
    find(mission=None)           -> the one run meant (LiveRunError: none, or several and no way to tell)

The directory: $SWARM_RUNTIME_DIR, else $XDG_RUNTIME_DIR/swarm-bridge, else <tmp>/swarm-bridge-<uid>,
created private to the user (0700). The run-state files `swarm run --resume` reads live there too
(state-*.json, groundstation.fleet.runstate); unlike a live-run file, one whose process is gone is
what a resume looks for, so it is never removed as stale.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

__all__ = ["LiveRunError", "runtime_dir", "register", "unregister", "runs", "find"]


class LiveRunError(Exception):
    """No live run, or several and nothing says which one is meant."""


def runtime_dir() -> Path:
    base = os.environ.get("SWARM_RUNTIME_DIR")
    if base:
        d = Path(base)
    elif os.environ.get("XDG_RUNTIME_DIR"):
        d = Path(os.environ["XDG_RUNTIME_DIR"]) / "swarm-bridge"
    else:
        import tempfile                 # here: `swarm status` should not pay for it where it is not needed
        uid = os.getuid() if hasattr(os, "getuid") else os.getlogin()
        d = Path(tempfile.gettempdir()) / f"swarm-bridge-{uid}"
    d.mkdir(parents=True, exist_ok=True, mode=0o700)
    return d


def register(mission: str, endpoint: str, mcap: str) -> Path:
    """Write this run's file (atomically) and return its path."""
    started = time.time()
    folder = runtime_dir()
    n = 0
    while True:     # one process may start two runs within a clock tick (tests do): never share a file
        path = folder / f"run-{os.getpid()}-{time.time_ns()}-{n}.json"
        try:
            path.touch(exist_ok=False)
            break
        except FileExistsError:
            n += 1
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"mission": mission, "endpoint": endpoint, "mcap": os.path.abspath(mcap),
                               "pid": os.getpid(), "started": started, "cwd": os.getcwd()}))
    tmp.replace(path)
    return path


def unregister(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


def alive(pid) -> bool:
    """Whether the process a run's file names still runs (a JSON pid that is no positive int does not)."""
    if not isinstance(pid, int) or isinstance(pid, bool) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def runs() -> list[dict]:
    """The live runs, oldest first; stale files (their process gone) are removed."""
    out = []
    for p in sorted(runtime_dir().glob("run-*.json")):
        try:
            d = json.loads(p.read_text())
        except (OSError, ValueError):
            continue
        if not isinstance(d, dict) or not isinstance(d.get("endpoint"), str):
            continue
        if not alive(d.get("pid")):
            unregister(p)
            continue
        out.append(dict(d, file=str(p)))
    return sorted(out, key=lambda d: d.get("started", 0.0))


def find(mission: str | None = None) -> dict:
    """The live run meant: the only one (of `mission` when given)."""
    live = runs()
    if mission is not None:
        live = [d for d in live if d.get("mission") == mission]
    if not live:
        where = f" of mission {mission!r}" if mission else ""
        raise LiveRunError(f"no live run{where} found ({runtime_dir()}): start `swarm run` or give "
                           "--zenoh-connect ENDPOINT")
    if len(live) > 1:
        listed = ", ".join(f"{d.get('mission')} (pid {d.get('pid')}, {d['endpoint']})" for d in live)
        hint = "--zenoh-connect ENDPOINT" if mission else "--mission NAME or --zenoh-connect ENDPOINT"
        raise LiveRunError(f"{len(live)} live runs: {listed}; give {hint}")
    return live[0]
