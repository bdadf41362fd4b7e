"""`swarm`: the operator's command line. Thin: each subcommand lives in groundstation/commands/<name>.py,
registers its own arguments and calls library code that the tests call too.

Conventions (design.md section 3): with --json the JSON object is the last thing printed on stdout,
progress and logs go to stderr; a bad scenario or bad argument exits 2 with a one-line reason.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# Order here is the order in `swarm --help`.
COMMANDS = ("plan", "emulate", "run", "demo", "status", "command", "target", "mission",
            "conformance", "replay", "keys", "router")


class CliError(Exception):
    """An operator-facing failure: printed as one line, exit with `status`."""

    def __init__(self, message: str, status: int = 1):
        super().__init__(message)
        self.status = status


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm",
        description="MAVLink swarm mission control: plan target allocation with slack, emulate "
                    "autopilots, fly and monitor a swarm, record and replay every message.",
        epilog="Run `swarm COMMAND --help` for the options of each command. Quick start: `swarm demo`.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        mod = importlib.import_module(f"groundstation.commands.{name}")
        sp = sub.add_parser(name, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                            formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.register(sp)
        sp.set_defaults(_run=mod.run)
    return p


def main(argv: list[str] | None = None) -> int:
    from groundstation.scenario import ScenarioError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args._run(args)
    except ScenarioError as e:
        print(f"swarm {args.command}: error: {e}", file=sys.stderr)
        return 2
    except CliError as e:
        print(f"swarm {args.command}: error: {e}", file=sys.stderr)
        return e.status
    except KeyboardInterrupt:
        print(f"swarm {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(status or 0)


def not_landed(command: str, issue: int, what: str) -> int:
    """For subcommands whose issue has not landed: say so and fail, never print fake output."""
    print(f"swarm {command}: not available yet: {what} lands with issue #{issue}.", file=sys.stderr)
    return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
