"""What `swarm run` and `swarm demo` share: their options, the RunOptions they build from them, the
run itself with its live view, and the closing report a human reads."""
from __future__ import annotations

import argparse
import re
import sys

from groundstation.commands.common import (BAD_INPUT, FAILED, LINK_FAILURE, OK, CliError, add_json, add_plan,
                                           add_signing, add_speed, check_iterations, check_speed, print_json, progress,
                                           signing_key)


def add_options(p: argparse.ArgumentParser, speed: float, seed: int = 0) -> None:
    add_json(p, "the run's result (keys in docs/cli.md)")
    add_speed(p, speed, "emulator time acceleration", zero=False)
    p.add_argument("--record", metavar="FILE.mcap", help="recording file (default logs/<mission>-<time>.mcap)")
    p.add_argument("--no-collab", action="store_true", help="agents never ask for help (for comparison)")
    add_plan(p, seed=seed, objective="deadline", iterations=100000,
             objective_help="planner objective (default deadline: every deadline first, then the paper's weighted "
                            "tardiness + distance - flexibility among on-time plans)",
             iterations_help="annealing iterations (default 100000: the same plan on every machine)")
    p.add_argument("--connect", nargs="+", metavar="SYSID=ADDRESS",
                   help="fly real vehicles instead of the emulator, e.g. 1=udpout:127.0.0.1:14560")
    p.add_argument("--connect-timeout", type=float, default=15.0, metavar="S",
                   help="seconds to wait for every vehicle's first heartbeat (default 15)")
    p.add_argument("--zenoh-connect", metavar="ENDPOINT", help="with --connect: join this Zenoh router "
                   "(where the vehicles' agents are) instead of hosting a hub")
    p.add_argument("--zenoh-listen", metavar="ENDPOINT", help="host the bus on this endpoint "
                   "(default: a free loopback port, printed at start)")
    p.add_argument("--horizon", type=float, metavar="S", help="stop after S mission seconds "
                   "(default 1.5 x the latest deadline + 60)")
    add_signing(p, "sign MAVLink 2 with")
    p.add_argument("--zenoh-secure", metavar="DIR", help="with --zenoh-connect tls/HOST:PORT: join a `swarm router "
                   "--zenoh-secure DIR` bus as identity gcs")


def parse_connect(items: list[str] | None) -> dict[int, str] | None:
    if not items:
        return None
    out = {}
    for it in items:
        m = re.fullmatch(r"(\d{1,3})=(\S+)", it)
        if not m or not 1 <= int(m.group(1)) <= 255:
            raise CliError(f"--connect {it!r}: expected SYSID=ADDRESS with SYSID 1..255, "
                           "e.g. 1=udpout:127.0.0.1:14560", BAD_INPUT)
        out[int(m.group(1))] = m.group(2)
    return out


def report(result: dict, info) -> str:
    """The closing report a human reads."""
    f = info.fleet
    lines = [f"Run of '{result['scenario']}': {result['targets_completed']}/{result['targets']} targets completed, "
             f"{result['late_targets']} late, {result['vehicles']} vehicles",
             f"  collaboration: {result['collaboration_requests']} requests, "
             f"{result['collaborations_granted']} granted",
             f"  sim time {result['sim_time_s']:.1f} s, wall time {result['wall_time_s']:.1f} s"]
    if f is not None:
        for v in f.vehicles.values():
            done = sorted((e["time"], e["target"], e["late"], e["deadline"]) for e in f.done.values()
                          if e["uav"] == v.uav)
            items = ", ".join(f"{t}@{tm:.0f}s{'(LATE, deadline ' + format(dl, 'g') + ')' if late else ''}"
                              for tm, t, late, dl in done)
            lines.append(f"  UAV {v.uav}{' (lost)' if v.lost else ''}: {items or 'no targets'}")
        missing = sorted(set(f.deadlines) - set(f.done))
        if missing:
            lines.append(f"  not completed: targets {missing}")
    lines.append(f"  recording: {result['mcap']} ({result['messages_recorded']} messages); "
                 f"replay it with `swarm replay {result['mcap']}`")
    return "\n".join(lines)


def run_options(args: argparse.Namespace):
    """The RunOptions of the command line (bad values exit 2)."""
    from groundstation.fleet.run import RunOptions

    check_speed(args.speed, zero=False)
    if not args.connect_timeout > 0:
        raise CliError("--connect-timeout must be positive", BAD_INPUT)
    check_iterations(args.iterations)
    connect = parse_connect(args.connect)
    if args.zenoh_connect and not connect:
        raise CliError("--zenoh-connect needs --connect (the embedded run hosts its own bus)", BAD_INPUT)
    if args.zenoh_secure and not args.zenoh_connect:
        raise CliError("--zenoh-secure needs --zenoh-connect tls/HOST:PORT (a `swarm router --zenoh-secure` bus)",
                       BAD_INPUT)
    if hasattr(args, "foxglove"):                  # `swarm run` has the live view's flags
        from groundstation.commands.common import check_foxglove
        check_foxglove(args)
    fox = {k: getattr(args, k) for k in ("foxglove", "foxglove_host", "foxglove_port", "foxglove_traffic")
           if hasattr(args, k)}
    return RunOptions(**fox, speed=args.speed, collab=not args.no_collab, record=args.record, seed=args.seed,
                      connect=connect, zenoh_connect=args.zenoh_connect, zenoh_listen=args.zenoh_listen,
                      zenoh_secure=args.zenoh_secure, horizon=args.horizon, signing_key=signing_key(args),
                      plan_iterations=args.iterations, objective=args.objective,
                      connect_timeout=args.connect_timeout, resume=getattr(args, "resume", False))


def exit_status(result: dict, info) -> int:
    """0: every target done on time (whoever did it: a lost vehicle's targets finished by its peers count);
    3: targets left because no vehicle was left to fly them; 1: late or missing targets."""
    if result["targets_completed"] == result["targets"] and not result["late_targets"]:
        return OK
    fleet = info.fleet
    if fleet is not None and not fleet.vehicles.alive():
        return LINK_FAILURE
    return FAILED


def execute(args: argparse.Namespace, scenario_path: str, human_intro: str | None = None) -> int:
    from groundstation import scenario as sc
    from groundstation.commands.liveview import LiveView
    from groundstation.fleet import FleetError
    from groundstation.fleet.ops import status_snapshot
    from groundstation.fleet.run import ResumeError, RunInfo, fly
    from swarmlink.bus.config import BusConfigError
    from swarmlink.mavlink.transport import TransportError

    from groundstation.scenario import shipped
    opts = run_options(args)
    s = sc.load(shipped.resolve(scenario_path))
    if args.quiet:                                  # errors only: no live table, no phases
        on_status, on_phase = None, progress(args)
    else:
        view = LiveView(sys.stderr)
        if human_intro:
            view.message(human_intro)
        on_status, on_phase = (lambda f: view.update(status_snapshot(f))), view.message
    info = RunInfo()
    try:
        result = fly(s, opts, on_status=on_status, on_phase=on_phase, info=info)
    except ResumeError as e:                        # nothing to resume: nothing started
        raise CliError(str(e), BAD_INPUT) from None
    except KeyboardInterrupt:
        _print_so_far(args, info)                   # the run started: what it did until now (status 130)
        raise
    except (FleetError, BusConfigError, TransportError, OSError) as e:
        _print_so_far(args, info)
        raise CliError(str(e), LINK_FAILURE) from None   # the run could not go on (or not start)
    if args.json:
        print_json(result)
    else:
        print(report(result, info))
    return exit_status(result, info)


def _print_so_far(args: argparse.Namespace, info) -> None:
    if info.result is None:
        return
    if args.json:
        print_json(info.result)
    else:
        print(report(info.result, info))
