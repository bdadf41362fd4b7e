"""`swarm target`: add a target to the live swarm at execution time."""
from __future__ import annotations

import argparse

HELP = "add a target to the live swarm at execution time"


def register(p: argparse.ArgumentParser) -> None:
    p.epilog = "Not available yet: lands with issue #6."


def run(args: argparse.Namespace) -> int:
    from groundstation.cli import not_landed

    return not_landed("target", 6, "the fleet runtime")
