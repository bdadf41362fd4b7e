"""`swarm`: the operator's command line. Thin: this module builds the parser and maps exceptions to
exit statuses; each subcommand lives in groundstation/commands/<name>.py, registers its own arguments
and calls library code that the tests call too; what they share is groundstation/commands/common.py.

Conventions (docs/cli.md): with --json the JSON object is the last thing printed on stdout, progress
and logs go to stderr; -v/-q and --version on every command; exit 0 ok, 1 failed, 2 bad input (one
line saying why), 3 could not go on (`run`: no vehicle reachable, missions refused), 130 interrupted.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from groundstation.commands.common import BAD_INPUT, INTERRUPTED, CliError, add_shared, add_version, logging_for

# Order here is the order in `swarm --help`.
COMMANDS = ("plan", "emulate", "run", "demo", "status", "command", "target", "mission",
            "conformance", "replay", "keys", "router", "agent")

__all__ = ["COMMANDS", "CliError", "build_parser", "main"]


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole parser, or with `only` the parser of that one command: a command line names its command
    first, and registering the others would import what they need (the planner, numpy, the emulator)
    for nothing; `swarm status` on a loaded machine paid ~0.9 s of imports for it."""
    p = argparse.ArgumentParser(
        prog="swarm",
        description="MAVLink swarm mission control: plan target allocation with slack, emulate "
                    "autopilots, fly and monitor a swarm, record and replay every message.",
        epilog="Run `swarm COMMAND --help` for the options of each command. Quick start: `swarm demo`.")
    add_version(p, "swarm")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS if only is None else (only,):
        mod = importlib.import_module(f"groundstation.commands.{name}")
        sp = sub.add_parser(name, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                            formatter_class=argparse.RawDescriptionHelpFormatter)
        add_shared(sp)
        mod.register(sp)
        sp.set_defaults(_run=mod.run)
    return p


def _scenario_error(e: BaseException) -> bool:
    """Whether `e` is a ScenarioError, without importing the scenario package (and numpy) to ask: a
    command that never loaded it cannot have raised one."""
    model = sys.modules.get("groundstation.scenario.model")
    return model is not None and isinstance(e, model.ScenarioError)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    only = argv[0] if argv and argv[0] in COMMANDS else None   # else: --help, --version or a typo
    args = build_parser(only).parse_args(argv)
    try:
        with logging_for(args):
            status = args._run(args)
    except CliError as e:
        print(f"swarm {args.command}: error: {e}", file=sys.stderr)
        return e.status
    except KeyboardInterrupt:
        print(f"swarm {args.command}: interrupted", file=sys.stderr)
        return INTERRUPTED
    except Exception as e:
        if not _scenario_error(e):
            raise
        print(f"swarm {args.command}: error: {e}", file=sys.stderr)
        return BAD_INPUT
    return int(status or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
