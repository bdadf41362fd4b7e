"""`swarm mission`: upload, download or clear a vehicle's MAVLink mission."""
from __future__ import annotations

import argparse

HELP = "upload, download or clear a vehicle's MAVLink mission"


def register(p: argparse.ArgumentParser) -> None:
    p.epilog = "Not available yet: lands with issue #3."


def run(args: argparse.Namespace) -> int:
    from groundstation.cli import not_landed

    return not_landed("mission", 3, "mission transfer")
