"""`swarm status` against a run's bus, as another process: the run's StatusBoard serves its last table to
a get on Zenoh's own thread, so the answer does not wait for the run's loop to publish again; a run that
only publishes is still answered through the subscription. The command imports what it needs and no
more (no planner, numpy or emulator: they cost a loaded machine most of a second before the question)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

from groundstation.cli import main
from groundstation.fleet.messages import FleetStatus, status_key
from groundstation.fleet.ops import StatusBoard
from groundstation.fleet.state import MissionClock, RunStatus, Targets, Vehicles
from swarmlink.bus import Bus
from swarmlink.bus.config import open_hub
from swarmlink.record.summary import RunTally

ROOT = Path(__file__).resolve().parents[2]
# what `swarm status` must not load: the planner and its numeric stack, the other sides of a deployment
HEAVY = ("numpy", "scipy", "groundstation.planner", "groundstation.scenario", "groundstation.fleet.runtime",
         "vehicle_agent", "emulator", "pymavlink", "mcap")
CHILD = """
import json, sys
from groundstation.cli import main
rc = main(sys.argv[2:])
with open(sys.argv[1], "w") as f:
    json.dump({"rc": rc, "modules": sorted(sys.modules)}, f)
"""


def _hub() -> tuple[Bus, str]:
    session, config = open_hub()
    return Bus(session, name="gcs"), config.endpoint


def _board(bus: Bus, mission: str) -> StatusBoard:
    vehicles = Vehicles({})
    return StatusBoard(mission, RunStatus(), MissionClock(vehicles), Targets({1: 90.0, 2: 120.0}, {}),
                       vehicles, RunTally(mission, 0, 2), bus=bus)


def test_status_is_answered_by_the_runs_queryable_while_its_loop_publishes_nothing(tmp_path):
    hub, endpoint = _hub()
    board = _board(hub, "q-it")
    try:
        board.publish()              # the loop's one publication; after it the "loop" is stuck (never again)
        out = tmp_path / "child.json"
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
        r = subprocess.run([sys.executable, "-c", CHILD, str(out), "status", "--json", "--zenoh-connect",
                            endpoint,
                            "--mission", "q-it", "--timeout", "20"],
                           capture_output=True, text=True, timeout=120, env=env)
        child = json.loads(out.read_text())
    finally:
        board.close()
        hub.close()
    assert child["rc"] == 0, r.stderr
    st = json.loads(r.stdout.strip().splitlines()[-1])
    assert (st["mission"], st["state"], st["targets"], st["targets_completed"]) == ("q-it", "connecting", 2, 0)
    assert isinstance(st["age_s"], float) and st["age_s"] >= 0.0      # the reply says how old its table is
    loaded = [m for m in child["modules"] if m.split(".")[0] in HEAVY or m.startswith(HEAVY)]
    assert not loaded, loaded


def test_status_of_a_run_that_only_publishes_comes_through_the_subscription(capsys):
    hub, endpoint = _hub()
    stop = threading.Event()

    def publish():                   # no queryable on this bus: only the periodic publications
        while not stop.wait(0.05):
            hub.publish(status_key("p-it"), FleetStatus(mission="p-it", time=3.0, state="flying", targets=4,
                                                         targets_completed=1, late_targets=0))
    th = threading.Thread(target=publish, daemon=True)
    th.start()
    try:
        rc = main(["status", "--json", "--zenoh-connect", endpoint, "--mission", "p-it", "--timeout", "20"])
    finally:
        stop.set()
        th.join(5)
        hub.close()
    assert rc == 0
    st = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (st["state"], st["targets_completed"], st["age_s"]) == ("flying", 1, 0.0)

