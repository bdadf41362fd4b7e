"""`swarm plan`: allocate and schedule targets to UAVs, with slack margins."""
from __future__ import annotations

import argparse

HELP = "allocate and schedule targets to UAVs, with slack margins"


def register(p: argparse.ArgumentParser) -> None:
    p.epilog = "Not available yet: lands with issue #5."


def run(args: argparse.Namespace) -> int:
    from groundstation.cli import not_landed

    return not_landed("plan", 5, "the planner")
