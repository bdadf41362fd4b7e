"""`swarm status`: show the live swarm's state (from another terminal)."""
from __future__ import annotations

import argparse

HELP = "show the live swarm's state (from another terminal)"


def register(p: argparse.ArgumentParser) -> None:
    p.epilog = "Not available yet: lands with issue #6."


def run(args: argparse.Namespace) -> int:
    from groundstation.cli import not_landed

    return not_landed("status", 6, "the fleet runtime")
