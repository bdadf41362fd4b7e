"""A real `swarm run` (emulator, agents, Zenoh hub, recorder) replayed from its MCAP file alone."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest
from scenario_files import toml

# target 2 is workable from t = 40 s only (a ready time): whoever takes it arrives sooner and must wait
READY, WORK = 40.0, 10.0
SCENARIO = toml("replay-it", uavs={1: (0, 0, 30), 2: (150, 150, 30)},
                targets={1: ((60, 0, 30), 150.0), 2: ((60, 120, 30), 80.0), 3: ((150, 90, 30), 100.0)}) \
    .replace("deadline = 80.0", f"deadline = 80.0\nready = {READY}")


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
    # planned against flown, from the recording: each target's planned end (target_done.planned_end) and
    # the end seen; the ready target's work was flown after its wait (a NAV_DELAY), not on arrival
    pvf = ran["planned_vs_flown"]
    rows = {r["target"]: r for r in pvf["targets"]}
    assert sorted(rows) == [1, 2, 3]
    for r in rows.values():
        assert abs(r["error_s"] - (r["flown_end"] - r["planned_end"])) <= 0.0015 and r["relative_error"] >= 0.0
    assert rows[2]["planned_end"] >= READY + WORK - 1e-3 and rows[2]["flown_end"] >= READY + WORK - 0.5
    assert pvf["max_relative_error"] == max(r["relative_error"] for r in rows.values())
    assert "Planned vs flown end (3 targets)" in human.stdout and "planned t=" in human.stdout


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
