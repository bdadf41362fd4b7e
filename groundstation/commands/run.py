"""`swarm run`: plan, emulate, upload and fly a scenario with agents, and record it."""
from __future__ import annotations

import argparse

from groundstation.commands import flight
from groundstation.commands.common import add_foxglove

HELP = "plan, emulate, upload and fly a scenario with agents, and record it"
DESCRIPTION = """Plan a scenario, start the emulator (one emulated autopilot per UAV), one collaboration agent
per UAV and a Zenoh hub on loopback, upload every mission over MAVLink in parallel (verified by
download), take off and start all missions together, monitor them until every target is done,
and record everything to MCAP (default logs/<mission>-<time>.mcap).

  swarm run missions/demo.toml --speed 20
  swarm run missions/demo.toml --json --speed 20 --record logs/demo.mcap
  swarm run missions/sn1.toml --connect 1=udpout:127.0.0.1:14560 2=udpout:127.0.0.1:14561
  swarm run missions/demo.toml --speed 5 --foxglove     # watch it in Foxglove: ws://localhost:8765
  swarm run missions/sn1.toml --resume                  # after the ground station of a --connect run died

While it runs, from another terminal: `swarm status [--watch]`, `swarm command pause|resume|rtl|land
[--uav K]`, `swarm target add --position X Y Z --deadline D` (they find the run from any directory
through the user's live-run files, or --zenoh-connect ENDPOINT as printed at start).
With --json the run's JSON object (its keys: docs/cli.md) is the last thing printed on stdout;
-v logs the runtime's decisions on stderr.

--resume picks up a `--connect` run whose ground station died (killed, crashed) while its vehicles
fly on: their missions are read back (not uploaded), progress comes from the vehicles, ownership
after handovers from the agents, and what only the ground station knew from the run-state file it
kept in the user's runtime directory. The plan's settings, speed, vehicles and bus are the dead
run's unless given again (--signing-key must be given again: the file holds no secret). It records
into a new file whose metadata names the one it continues; its JSON covers the whole mission."""


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", metavar="SCENARIO", help="scenario file, or the name of a shipped one (demo, sn1..sn5, "
                   "stress)")
    flight.add_options(p, speed=1.0)
    add_foxglove(p, "the run")
    p.add_argument("--resume", action="store_true", help="pick up the --connect run of this scenario whose ground "
                   "station died, with its vehicles still flying (exit 2 when there is none)")


def run(args: argparse.Namespace) -> int:
    return flight.execute(args, args.scenario)
