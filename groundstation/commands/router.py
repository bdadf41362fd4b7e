"""`swarm router`: host a Zenoh router for a multi-machine deployment."""
from __future__ import annotations

import argparse
import signal
import sys
import threading

HELP = "host a Zenoh router for a multi-machine deployment"
DESCRIPTION = """Host a Zenoh router (there is no installable zenohd here): a session in mode "router"
listening on --listen. Ground stations, agents and `swarm replay --republish` on other machines join
it with `--zenoh-connect tcp/HOST:PORT`. Multicast scouting stays off. Stop with Ctrl-C or SIGTERM."""


def register(p: argparse.ArgumentParser) -> None:
    from swarmlink.bus_config import DEFAULT_ROUTER

    p.add_argument("--listen", metavar="tcp/HOST:PORT", default=DEFAULT_ROUTER,
                   help=f"endpoint to listen on (default {DEFAULT_ROUTER}; tcp/0.0.0.0:7447 to serve other machines)")


def run(args: argparse.Namespace) -> int:
    from groundstation.cli import CliError
    from swarmlink.bus_config import BusConfig, BusConfigError, open_session

    try:
        session = open_session(BusConfig.router(args.listen))
    except BusConfigError as e:
        raise CliError(str(e), 2) from None
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"swarm router: Zenoh router listening on {args.listen} (zid {session.zid()})", file=sys.stderr, flush=True)
    try:
        while not stop.wait(1.0):
            pass
    finally:
        session.close()
    print("swarm router: stopped", file=sys.stderr)
    return 0
