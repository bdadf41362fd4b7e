"""`swarm conformance`: check a MAVLink vehicle against the mission and command protocols."""
from __future__ import annotations

import argparse

HELP = "check a MAVLink vehicle against the mission and command protocols"


def register(p: argparse.ArgumentParser) -> None:
    p.epilog = "Not available yet: lands with issue #3."


def run(args: argparse.Namespace) -> int:
    from groundstation.cli import not_landed

    return not_landed("conformance", 3, "the conformance suite")
