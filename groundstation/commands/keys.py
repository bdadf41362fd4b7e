"""`swarm keys`: create MAVLink 2 signing keys."""
from __future__ import annotations

import argparse

HELP = "create MAVLink 2 signing keys"


def register(p: argparse.ArgumentParser) -> None:
    p.epilog = "Not available yet: lands with issue #9."


def run(args: argparse.Namespace) -> int:
    from groundstation.cli import not_landed

    return not_landed("keys", 9, "signing")
