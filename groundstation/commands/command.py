"""`swarm command`: send pause/resume/rtl/land to the live swarm."""
from __future__ import annotations

import argparse

HELP = "send pause/resume/rtl/land to the live swarm"


def register(p: argparse.ArgumentParser) -> None:
    p.epilog = "Not available yet: lands with issue #6."


def run(args: argparse.Namespace) -> int:
    from groundstation.cli import not_landed

    return not_landed("command", 6, "the fleet runtime")
