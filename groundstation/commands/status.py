"""`swarm status`: show the live swarm's state (from another terminal)."""
from __future__ import annotations

import argparse
import json
import sys
import time

from groundstation.commands.common import CliError, add_bus, add_json

HELP = "show the live swarm's state (from another terminal)"
DESCRIPTION = """Print the live run's table (one row per UAV: mode, position, current target, its deadline
and slack, agent state), once or with --watch until the run ends. The run answers at once with its
latest status (--json: its age in wall seconds, age_s), even while its loop is busy. The run is found from
any directory (each `swarm run` registers itself in the user's runtime directory; --mission NAME picks
one of several) or through --zenoh-connect ENDPOINT (printed by `swarm run`)."""


def register(p: argparse.ArgumentParser) -> None:
    add_bus(p)
    p.add_argument("--watch", action="store_true", help="keep redrawing until the run ends (Ctrl-C to stop)")
    add_json(p, "the status (with --watch: one object per line, the last one the final state)")


def _age(attachment: bytes) -> float | None:
    """The age (wall s) a run's reply says its status has; None when it does not say."""
    try:
        return round(float(attachment.decode()), 2)
    except (UnicodeDecodeError, ValueError):
        return None


def run(args: argparse.Namespace) -> int:
    import queue

    from groundstation.commands.live import open_live
    from groundstation.commands.liveview import LiveView, render
    from groundstation.fleet.messages import FleetStatus, status_key
    bus, mission = open_live(args)
    try:
        # Both ways at once: the run's queryable answers at once with its last status (and its age), on
        # the run's Zenoh thread whatever its loop is doing; the publications follow (--watch), and are the
        # answer where no reply comes (a run without the queryable, a bus whose access control denies gets).
        answers: queue.SimpleQueue = queue.SimpleQueue()       # (FleetStatus, age s)
        key = status_key(mission)
        bus.subscribe(key, lambda _k, m: answers.put((m, 0.0)), types=(FleetStatus,))
        bus.ask(key, lambda _k, m, att: answers.put((m, _age(att))), timeout=args.timeout, types=(FleetStatus,))
        view = LiveView(sys.stdout, line_period=0.0) if args.watch else None
        deadline = time.monotonic() + args.timeout
        got = None
        while True:
            try:
                m, age = answers.get(timeout=0.2)
            except queue.Empty:
                if time.monotonic() > deadline:
                    if got is None:
                        raise CliError(f"no status from mission {mission!r} within {args.timeout:g} s")
                    break
                continue
            if got is not None and m.time < got.time:          # the reply, after a newer publication
                continue
            got = m
            deadline = time.monotonic() + args.timeout
            st = dict({k: getattr(got, k) for k in got.__dataclass_fields__}, age_s=age)
            if not args.watch:
                break
            if args.json:
                print(json.dumps(st), flush=True)
            else:
                view.update(st) if view.tty else print(render(st) + "\n", flush=True)
            if got.state == "finished":
                break
        if not args.watch:
            old = st["age_s"] is not None and st["age_s"] >= 1.0
            print(json.dumps(st) if args.json else render(st) + (f"\n(as of {st['age_s']:.1f} s ago)" if old else ""))
    except KeyboardInterrupt:
        pass
    finally:
        bus.close()
    return 0
