"""`swarm run`: plan, emulate, upload and fly a scenario with agents, and record it."""
from __future__ import annotations

import argparse

HELP = "plan, emulate, upload and fly a scenario with agents, and record it"


def register(p: argparse.ArgumentParser) -> None:
    p.epilog = "Not available yet: lands with issue #6."


def run(args: argparse.Namespace) -> int:
    from groundstation.cli import not_landed

    return not_landed("run", 6, "the fleet runtime")
