"""`swarm conformance`: check a MAVLink vehicle against the mission and command protocols."""
from __future__ import annotations

import argparse
import json
import sys

HELP = "check a MAVLink vehicle against the mission and command protocols"
DESCRIPTION = """Check any MAVLink vehicle (our emulator, ArduPilot or PX4 SITL, a real autopilot over a
radio) against the mission and command microservices: heartbeat and identity, AUTOPILOT_VERSION,
upload/download/clear/set-current round trips for mission, fence and rally, the rejection codes of bad
transfers, and command acknowledgement.  It never changes an armed vehicle and restores the missions it
found.  Prints a pass/fail table (or JSON with --json); exit 0 only if nothing failed.

  swarm conformance udpout:127.0.0.1:14560"""


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("address", metavar="ADDRESS", help="pymavlink connection string, e.g. udpout:127.0.0.1:14560")
    p.add_argument("--target", metavar="SYS[:COMP]", help="vehicle ids (default: first autopilot heard)")
    p.add_argument("--sysid", type=int, default=255, help="our system id (default 255)")
    p.add_argument("--connect-timeout", type=float, default=10.0, metavar="S")
    p.add_argument("--timeout", type=float, default=1.5, metavar="S", help="protocol timeout (default 1.5 s)")
    p.add_argument("--types", default="mission,fence,rally", help="mission types to check (default all three)")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    from groundstation.cli import CliError
    from groundstation.commands.mission import _target, load_key
    from groundstation.conformance import run_conformance
    from swarmlink.mavlink.transport import TransportError

    names = {"mission": 0, "fence": 1, "rally": 2}
    try:
        types = tuple(names[t.strip()] for t in args.types.split(",") if t.strip())
    except KeyError as e:
        raise CliError(f"--types: unknown mission type {e.args[0]!r} (mission, fence, rally)", 2) from None
    key = load_key(args.signing_key) if args.signing_key else None
    log = (lambda s: print(s, file=sys.stderr)) if args.json else (lambda s: None)
    try:
        report = run_conformance(args.address, target=_target(args.target), sysid=args.sysid,
                                 connect_timeout=args.connect_timeout, timeout=args.timeout, types=types, log=log,
                                 signing_key=key)
    except TransportError as e:
        raise CliError(str(e), 2) from None
    if args.json:
        print(json.dumps(report.as_dict()))
    else:
        v = report.vehicle
        if v:
            print(f"vehicle {v['sysid']}:{v['compid']} {v['type']} {v['autopilot']} on {args.address}")
        width = max(len(c.name) for c in report.checks)
        for c in report.checks:
            print(f"{c.name:<{width}}  {c.result.upper():4s}  {c.detail}")
        d = report.as_dict()
        print(f"{d['passed']} passed, {d['failed']} failed, {d['skipped']} skipped")
    return 0 if report.ok else 1
