"""A real `swarm run` (emulator, agents, Zenoh hub, recorder) replayed from its MCAP file alone."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

SCENARIO = """
[mission]
name = "replay-it"
origin = { lat = 47.397742, lon = 8.545594, alt = 488.0 }

[[uav_type]]
name = "quad"
cruise_speed = 10.0
max_accel = 2.5
detect = 3.0
handle = 4.0
assess = 3.0

[[uav]]
id = 1
type = "quad"
start = [0.0, 0.0, 30.0]

[[uav]]
id = 2
type = "quad"
start = [150.0, 150.0, 30.0]

[[target]]
id = 1
position = [60.0, 0.0, 30.0]
deadline = 150.0

[[target]]
id = 2
position = [60.0, 120.0, 30.0]
deadline = 80.0

[[target]]
id = 3
position = [150.0, 90.0, 30.0]
deadline = 100.0
"""


def swarm(*args, timeout=180):
    return subprocess.run([sys.executable, "-m", "groundstation", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=os.path.dirname(os.path.dirname(os.path.dirname(__file__))))


@pytest.fixture
def scenario(tmp_path):
    p = tmp_path / "replay-it.toml"
    p.write_text(SCENARIO)
    return str(p)


def test_replay_json_of_a_real_run_equals_the_runs_json(scenario, tmp_path):
    mcap = str(tmp_path / "run.mcap")
    r = swarm("run", scenario, "--json", "--speed", "20", "--record", mcap)
    assert r.returncode == 0, r.stderr[-2000:]
    ran = json.loads(r.stdout.strip().splitlines()[-1])
    assert ran["mcap"] == mcap and ran["targets_completed"] == 3
    rp = swarm("replay", mcap, "--json")
    assert rp.returncode == 0, rp.stderr
    assert json.loads(rp.stdout.strip().splitlines()[-1]) == ran
    human = swarm("replay", mcap)
    assert "Result: 3/3 targets completed" in human.stdout and "uav1 rx:" in human.stdout


def test_a_sigkilled_run_leaves_a_recoverable_recording(scenario, tmp_path):
    mcap = tmp_path / "killed.mcap"
    p = subprocess.Popen([sys.executable, "-m", "groundstation", "run", scenario, "--speed", "5",
                          "--record", str(mcap)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and not (mcap.exists() and mcap.stat().st_size > 60000):
            time.sleep(0.1)
        assert mcap.exists() and mcap.stat().st_size > 60000, "the run did not record"
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=10)
    rp = swarm("replay", str(mcap), "--json")
    assert rp.returncode == 1
    assert "truncated" in rp.stderr or "without a footer" in rp.stderr
    got = json.loads(rp.stdout.strip().splitlines()[-1])
    assert got["scenario"] == "replay-it" and got["vehicles"] == 2 and got["messages_recorded"] > 500
