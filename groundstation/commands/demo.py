"""`swarm demo`: run missions/demo.toml end to end with a human-readable report."""
from __future__ import annotations

import argparse

HELP = "run missions/demo.toml end to end with a human-readable report"


def register(p: argparse.ArgumentParser) -> None:
    p.epilog = "Not available yet: lands with issue #6."


def run(args: argparse.Namespace) -> int:
    from groundstation.cli import not_landed

    return not_landed("demo", 6, "the fleet runtime")
