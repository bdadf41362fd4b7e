"""What every `swarm` command shares: CliError and the exit statuses, the option groups (one spelling
and one meaning per flag: the vocabulary table of docs/cli.md), progress lines and JSON output.

Output rules: results go to stdout (a table, or with --json one JSON object, the last thing printed);
progress lines and logs go to stderr; -q leaves only errors there.
"""
from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Callable

from swarmlink.cliflags import add_verbosity, add_version, logging_for  # noqa: F401 (the CLI's too)

# Exit statuses (docs/cli.md has the table per command).
OK, FAILED, BAD_INPUT, LINK_FAILURE, INTERRUPTED = 0, 1, 2, 3, 130

MISSION_TYPES = {"mission": 0, "fence": 1, "rally": 2}     # MAV_MISSION_TYPE of each name
MAX_RUN_SPEED = 1000.0


class CliError(Exception):
    """An operator-facing failure: printed as one line, the command exits with `status`."""

    def __init__(self, message: str, status: int = FAILED):
        super().__init__(message)
        self.status = status


# ---- shared flags on every command and sub-command ------------------------------------------------
def add_shared(p: argparse.ArgumentParser, nested: bool = False) -> None:
    """--version, -v/-q: on every command (cli.py) and every ACTION of one (`actions`)."""
    add_version(p, "swarm")
    add_verbosity(p, nested=nested)


def actions(p: argparse.ArgumentParser) -> Callable[[str, str], argparse.ArgumentParser]:
    """The ACTION sub-commands of a command (`swarm mission upload`, `swarm keys new`): returns
    `add(name, help)`, which makes one with the shared flags."""
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)

    def add(name: str, help: str) -> argparse.ArgumentParser:
        a = sub.add_parser(name, help=help, description=help)
        add_shared(a, nested=True)
        return a
    return add


# ---- output ----------------------------------------------------------------------------------------
def progress(args: argparse.Namespace) -> Callable[[str], None]:
    """A function printing one progress line on stderr, or nothing with -q."""
    if getattr(args, "quiet", False):
        return lambda text: None
    return lambda text: print(text, file=sys.stderr, flush=True)


def print_json(obj: Any) -> None:
    print(json.dumps(obj), flush=True)


def add_json(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--json", action="store_true", help=f"print {what} as one JSON object, the last thing on stdout")


# ---- the planner ------------------------------------------------------------------------------------
def add_plan(p: argparse.ArgumentParser, *, seed: int, objective: str, iterations: int | None,
             objective_help: str, iterations_help: str) -> None:
    """--objective, --seed (always the planner's), --iterations (old spellings --max-iter, --plan-iterations)."""
    from groundstation.planner import OBJECTIVES
    p.add_argument("--objective", choices=OBJECTIVES, default=objective, help=objective_help)
    p.add_argument("--seed", type=int, default=seed, metavar="N", help=f"the planner's random seed (default {seed})")
    p.add_argument("--iterations", "--max-iter", "--plan-iterations", dest="iterations", type=int,
                   default=iterations, metavar="N", help=iterations_help)


def check_iterations(n: int | None) -> None:
    if n is not None and n <= 0:
        raise CliError(f"--iterations must be positive, got {n}", BAD_INPUT)


# ---- time acceleration -------------------------------------------------------------------------------
def add_speed(p: argparse.ArgumentParser, default: float, what: str, zero: bool) -> None:
    """--speed X, sim seconds per wall second. 0 means "as fast as possible" wherever the flag is; a
    command that cannot do that (`zero=False`) refuses it."""
    tail = "0 = as fast as possible" if zero else f"0 < X <= {MAX_RUN_SPEED:g}"
    p.add_argument("--speed", type=float, default=default, metavar="X", help=f"{what} (default {default:g}; {tail})")


def check_speed(speed: float, zero: bool) -> None:
    if zero:
        if not speed >= 0:
            raise CliError(f"--speed must be >= 0 (0 = as fast as possible), got {speed:g}", BAD_INPUT)
        return
    if speed == 0:
        raise CliError("--speed 0 (as fast as possible) is for `swarm emulate` and `swarm replay --republish`: "
                       f"a run's agents and timeouts keep wall time, give 0 < X <= {MAX_RUN_SPEED:g}", BAD_INPUT)
    if not 0 < speed <= MAX_RUN_SPEED:
        raise CliError(f"--speed must be > 0 and <= {MAX_RUN_SPEED:g}", BAD_INPUT)


# ---- MAVLink signing ---------------------------------------------------------------------------------
def add_signing(p: argparse.ArgumentParser, use: str) -> None:
    """--signing-key FILE / --signing-passphrase TEXT; `use` says what the key does here."""
    p.add_argument("--signing-key", metavar="FILE", help=f"{use} this key (32 bytes raw or 64 hex "
                   "digits, see `swarm keys new`)")
    p.add_argument("--signing-passphrase", metavar="TEXT", help="the same with key SHA-256(TEXT), as MAVProxy's "
                   "`signing setup TEXT` (a key file is safer: command lines are visible to other users)")


def signing_key(args: argparse.Namespace) -> bytes | None:
    """The key of --signing-key FILE or --signing-passphrase TEXT, or None; bad ones exit 2."""
    from swarmlink.mavlink.signing import SigningKeyError, key_from
    try:
        return key_from(getattr(args, "signing_key", None), getattr(args, "signing_passphrase", None))
    except SigningKeyError as e:
        raise CliError(str(e), BAD_INPUT) from None


# ---- one MAVLink vehicle (mission, conformance) ------------------------------------------------------
def add_vehicle(p: argparse.ArgumentParser) -> None:
    p.add_argument("--target", metavar="SYS[:COMP]", help="vehicle system (and component) id; default: the "
                   "first autopilot that sends a HEARTBEAT")
    p.add_argument("--sysid", type=int, default=255, metavar="ID", help="our MAVLink system id (default 255)")
    p.add_argument("--connect-timeout", type=float, default=10.0, metavar="S",
                   help="seconds to wait for the vehicle's HEARTBEAT (default 10)")
    p.add_argument("--timeout", type=float, default=1.5, metavar="S",
                   help="seconds to wait for each answer of the protocol (default 1.5)")
    add_signing(p, "sign MAVLink 2 with")


def parse_target(s: str | None) -> tuple[int, int] | None:
    if s is None:
        return None
    try:
        parts = [int(v) for v in s.split(":")]
    except ValueError:
        raise CliError(f"--target {s!r}: expected SYS or SYS:COMP", BAD_INPUT) from None
    if not 1 <= parts[0] <= 255 or len(parts) > 2:
        raise CliError(f"--target {s!r}: expected SYS (1-255) or SYS:COMP", BAD_INPUT)
    return (parts[0], parts[1] if len(parts) == 2 else 1)


def mission_types(text: str) -> tuple[str, ...]:
    """--types: a comma list of mission, fence, rally, or `all` (argparse type: bad ones exit 2)."""
    names = [t.strip() for t in text.split(",") if t.strip()]
    if names == ["all"]:
        return tuple(MISSION_TYPES)
    bad = [t for t in names if t not in MISSION_TYPES]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown mission type {(bad or [text])[0]!r} "
                                         "(a comma list of mission, fence, rally; or all)")
    return tuple(dict.fromkeys(names))


def add_types(p: argparse.ArgumentParser, default: str, help: str) -> None:
    p.add_argument("--types", "--type", dest="types", type=mission_types, default=mission_types(default),
                   metavar="LIST", help=f"{help} (mission, fence, rally as a comma list, or all; default {default})")


# ---- the live run's bus (status, command, target) ----------------------------------------------------
def add_bus(p: argparse.ArgumentParser) -> None:
    p.add_argument("--zenoh-connect", metavar="ENDPOINT", help="the live run's bus (default: the live run "
                   "of this user, found from any directory)")
    p.add_argument("--mission", metavar="NAME", help="mission name: picks the live run of "
                   "that mission (default: the only live run's; with --zenoh-connect, the live run's on that endpoint, "
                   "else 'demo')")
    p.add_argument("--timeout", type=float, default=5.0, metavar="S",
                   help="seconds to wait for the run's answer (default 5)")
    p.add_argument("--zenoh-secure", metavar="DIR", help="the run is on a `swarm router --zenoh-secure DIR` bus: "
                   "join it as identity observer (status) or operator (command, target)")


def add_foxglove(p: argparse.ArgumentParser, what: str) -> None:
    """--foxglove [--foxglove-host H --foxglove-port P]: serve `what` to Foxglove over its WebSocket protocol."""
    p.add_argument("--foxglove", action="store_true",
                   help=f"serve {what} live to Foxglove (Open connection -> Foxglove WebSocket -> the printed URL)")
    p.add_argument("--foxglove-host", default="127.0.0.1", metavar="HOST",
                   help="with --foxglove: address to listen on (default 127.0.0.1, loopback only)")
    p.add_argument("--foxglove-port", type=int, default=8765, metavar="PORT",
                   help="with --foxglove: port to listen on (default 8765, Foxglove's; 0 = any free port)")
    p.add_argument("--foxglove-traffic", type=float, default=1.0, metavar="HZ",
                   help="with --foxglove: at most HZ messages a second on each traffic channel (raw and decoded "
                        "MAVLink, bus samples) to viewers; 0 = every one (default 1; the recording keeps all)")


def check_foxglove(args: argparse.Namespace) -> None:
    if not 0 <= args.foxglove_port <= 65535:
        raise CliError(f"--foxglove-port must be 0..65535, got {args.foxglove_port}", BAD_INPUT)
    if not args.foxglove_traffic >= 0:
        raise CliError(f"--foxglove-traffic must be >= 0 (0 = every message), got {args.foxglove_traffic}", BAD_INPUT)
    if not args.foxglove and (args.foxglove_host != "127.0.0.1" or args.foxglove_port != 8765
                              or args.foxglove_traffic != 1.0):
        raise CliError("--foxglove-host/--foxglove-port/--foxglove-traffic need --foxglove", BAD_INPUT)
