"""`swarm router`: host a Zenoh router for a multi-machine deployment."""
from __future__ import annotations

import argparse

HELP = "host a Zenoh router for a multi-machine deployment"


def register(p: argparse.ArgumentParser) -> None:
    p.epilog = "Not available yet: lands with issue #7."


def run(args: argparse.Namespace) -> int:
    from groundstation.cli import not_landed

    return not_landed("router", 7, "the bus")
