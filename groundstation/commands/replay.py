"""`swarm replay`: summarise, plot, export or republish an MCAP recording."""
from __future__ import annotations

import argparse

HELP = "summarise, plot, export or republish an MCAP recording"


def register(p: argparse.ArgumentParser) -> None:
    p.epilog = "Not available yet: lands with issue #8."


def run(args: argparse.Namespace) -> int:
    from groundstation.cli import not_landed

    return not_landed("replay", 8, "replay")
