"""`swarm emulate`: run N emulated MAVLink autopilots on UDP loopback."""
from __future__ import annotations

import argparse

HELP = "run N emulated MAVLink autopilots on UDP loopback"


def register(p: argparse.ArgumentParser) -> None:
    p.epilog = "Not available yet: lands with issue #4."


def run(args: argparse.Namespace) -> int:
    from groundstation.cli import not_landed

    return not_landed("emulate", 4, "the emulator")
