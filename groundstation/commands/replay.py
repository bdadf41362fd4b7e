"""`swarm replay`: summarise, plot, export or republish an MCAP recording."""
from __future__ import annotations

import argparse
import sys

from groundstation.commands.common import (BAD_INPUT, FAILED, CliError, add_foxglove, add_json, add_speed,
                                           check_foxglove, check_speed, print_json, progress)

HELP = "summarise, plot, export or republish an MCAP recording"
DESCRIPTION = """Summarise a recording made by `swarm run --record` (or any recorder user), from the file alone.

Without options: a human summary (per UAV targets done against deadlines and against their planned
ends, collaborations, link statistics). --json prints the same keys as `swarm run --json` (with
planned_vs_flown: each target's planned and flown end, the max and median relative error). A
truncated or damaged file (e.g. a run killed mid-flight) is read up to its last complete chunk: the
summary covers what was read, the reason is printed on stderr and the exit status is 1. --check exits
4 when a re-run decision differs.
--foxglove serves the recording to Foxglove as a live run (the channels `swarm run --foxglove` serves),
once a viewer has subscribed, paced by --speed: Foxglove, Open connection -> Foxglove WebSocket ->
the ws:// URL printed."""


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE.mcap", help="the recording")
    add_json(p, "the `swarm run --json` object of the recording")
    p.add_argument("--tlog", metavar="OUT",
                   help="write the MAVLink traffic as a .tlog (MAVProxy, MAVExplorer, pymavlink)")
    p.add_argument("--link", action="append", metavar="NAME", help="with --tlog: only this link (repeatable)")
    p.add_argument("--direction", choices=("rx", "tx"), help="with --tlog: only frames received (rx) or sent (tx)")
    p.add_argument("--plot", metavar="OUT.png", help="plot flown tracks vs the plan, and planned vs actual Gantt")
    p.add_argument("--republish", action="store_true", help="play the bus samples and telemetry back onto a live bus")
    add_speed(p, 1.0, "with --republish or --foxglove: time acceleration", zero=True)
    p.add_argument("--zenoh-connect", metavar="tcp/HOST:PORT", default=None,
                   help="with --republish: the Zenoh router or hub to publish to "
                        "(default tcp/127.0.0.1:7447, `swarm router`)")
    p.add_argument("--check", action="store_true",
                   help="re-run the collaboration FSMs on the recorded inputs; exit 4 if a decision differs")
    add_foxglove(p, "the recording")


def run(args: argparse.Namespace) -> int:
    from groundstation import replay
    from swarmlink.record.reader import RecordingError

    say = progress(args)
    check_speed(args.speed, zero=True)
    check_foxglove(args)
    try:
        rp = replay.load(args.file, tracks=bool(args.plot))
    except RecordingError as e:
        raise CliError(str(e), BAD_INPUT) from None
    except OSError as e:
        raise CliError(f"{args.file}: cannot read: {e.strerror or e}", BAD_INPUT) from None
    status = 0
    if rp.recording.error:
        print(f"swarm replay: warning: {args.file}: {rp.recording.error}; "
              f"summarising the {rp.recording.messages} messages read", file=sys.stderr)
        status = 1
    if args.tlog:
        from swarmlink.record.tlog import export_tlog

        n, _ = export_tlog(args.file, args.tlog, set(args.link) if args.link else None,
                           {args.direction} if args.direction else None)
        say(f"wrote {n} MAVLink frames to {args.tlog}")
    if args.plot:
        from groundstation.replay_plot import plot
        plot(rp, args.plot)
        say(f"wrote {args.plot}")
    if args.republish:
        from swarmlink.bus import Bus
        from swarmlink.bus.config import DEFAULT_ROUTER, BusConfig, BusConfigError
        from swarmlink.record.republish import republish

        try:
            bus = Bus.open(BusConfig.client(args.zenoh_connect or DEFAULT_ROUTER), name="replay")
        except BusConfigError as e:
            raise CliError(str(e), BAD_INPUT) from None
        with bus:
            n, _ = republish(args.file, bus, speed=args.speed)
        say(f"republished {n} samples to {args.zenoh_connect or DEFAULT_ROUTER}")
    if args.foxglove:
        n = _serve_foxglove(args, say)
        say(f"served {n} messages to Foxglove")
    if args.check:
        from groundstation.replay_check import check

        res = check(args.file)
        print(res.report())
        if res.differences:
            status = max(status, 4)
    if args.json:
        print_json(replay.run_json(rp, args.file))
    elif not (args.tlog or args.plot or args.republish or args.check or args.foxglove):
        print(replay.report(rp, args.file))
    return status


def _serve_foxglove(args: argparse.Namespace, say) -> int:
    """Serve the recording until it has played out (Ctrl-C stops it); returns the messages served."""
    from groundstation.replay import serve_foxglove
    from swarmlink.record.live import Limits, LiveServer

    try:
        live = LiveServer(args.foxglove_host, args.foxglove_port, limits=Limits(traffic_hz=args.foxglove_traffic))
    except Exception as e:                  # the SDK's error for a taken port or a bad host
        raise CliError(f"cannot serve Foxglove on {args.foxglove_host}:{args.foxglove_port}: {e}", FAILED) from None

    def ready(server) -> None:              # printed even with -q: it is what the operator needs
        print(f"swarm replay: serving {args.file} to Foxglove on {server.url} (Foxglove: Open connection -> "
              "Foxglove WebSocket); playing once a viewer subscribes", file=sys.stderr, flush=True)
    res = serve_foxglove(args.file, server=live, speed=args.speed, on_ready=ready, wait_viewer=None)
    if res["dropped"]:
        say(f"{res['dropped']} messages dropped (the viewer was behind)")
    return res["messages"]
