"""`python -m vehicle_agent` (and `swarm agent`, the same program) as its own process beside an emulated
autopilot, talking Zenoh to a hub: it follows the mission the ground station uploads, publishes its
state and reports the target done."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from emulator import Emulator, RealClock
from groundstation import scenario as sc
from groundstation.fleet.prepare import autopilots_of, fleet_missions
from groundstation.missionplan import plan_message
from groundstation.planner import build
from groundstation.planner.evaluator import evaluate
from swarmlink.bus import keys as bus_keys
from swarmlink.bus import Bus
from swarmlink.bus.config import open_hub
from swarmlink.bus.messages import GcsPlan, UavState
from swarmlink.collab.messages import TargetDone
from swarmlink.mavlink.gcs import Gcs

from scenario_files import one_uav
from test_agent_collab import emulator_config, start_mission

SCENARIO = one_uav("cli-it")

VEHICLE_AGENT = ["-m", "vehicle_agent"]
SWARM_AGENT = ["-m", "groundstation", "agent"]


@pytest.mark.parametrize("with_file, entry", [(True, VEHICLE_AGENT), (False, VEHICLE_AGENT), (True, SWARM_AGENT)])
def test_standalone_agent_process(tmp_path, with_file, entry):
    path = tmp_path / "one.toml"
    path.write_text(SCENARIO)
    s = sc.load(path)
    plan = evaluate(build(s), [[0]], solver="fixed")
    emu = Emulator(emulator_config(s), clock=RealClock(speed=8.0)).start()
    hub_session, hub_cfg = open_hub()
    hub = Bus(hub_session, name="hub")
    got: dict = {"state": None, "done": None}
    ev = threading.Event()

    def on(key, m):
        if isinstance(m, UavState):
            got["state"] = m
        elif isinstance(m, TargetDone):
            got["done"] = m
            ev.set()

    hub.subscribe(bus_keys.mission_all("cli-it"), on)
    host, port = emu.address(1)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    where = ["--scenario", str(path)] if with_file else ["--mission", "cli-it"]   # else: from the plan message
    proc = subprocess.Popen([sys.executable, *entry, "--uav", "1", "--mavlink", f"udpout:{host}:{port}",
                             "--zenoh-connect", hub_cfg.endpoint, *where],
                            stderr=subprocess.PIPE, text=True, env=env)
    stop_plan = threading.Event()

    def publish_plan():                     # the ground station repeats its plan for late joiners
        msg = GcsPlan(plan=plan_message(s, plan))
        while not stop_plan.wait(0.3):
            hub.publish(bus_keys.gcs("cli-it", "plan"), msg)

    threading.Thread(target=publish_plan, daemon=True).start()
    g = Gcs(f"udpout:{host}:{port}", target=(1, 1))
    try:
        g.connect(timeout=10)
        time.sleep(1.0)                                   # let the agent see the vehicle on the ground
        assert g.upload(fleet_missions(s, plan, autopilots_of(s))[0][1]).ok
        start_mission(g)
        assert ev.wait(60), f"no target_done; agent said: {proc.stderr.read() if proc.poll() is not None else ''}"
    finally:
        stop_plan.set()
        proc.send_signal(signal.SIGTERM)
        try:
            rc = proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            rc = proc.wait()
        g.close()
        hub.close()
        emu.stop()
    assert rc == 0, proc.stderr.read()
    assert got["done"].uav == 1 and got["done"].target == 5 and not got["done"].late
    assert got["state"] is not None and got["state"].uav == 1
