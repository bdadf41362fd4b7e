"""`swarm target add` on the swarm-offer path, on a live run (real emulator, agents, Zenoh, MCAP):
the new target is right beside UAV 1, which is flying a long leg to its own far target. Re-planning
can only put it after that target (the ground station never moves the visit in progress) - too late;
so the ground station offers it to the swarm, UAV 1's agent finds it fits its slack if it turns now,
takes it, and it is done before its deadline. The command's reply and the run's events say so."""
from __future__ import annotations

import json
import threading
import time

from groundstation import scenario as sc
from groundstation.cli import main
from groundstation.fleet_run import RunInfo, fly
from swarmlink.record_reader import Recording, iter_messages
from scenario_files import toml

SCENARIO = toml("offer-it", uavs={1: (0, 0, 30), 2: (0, 1000, 30)},
                targets={1: ((400, 0, 30), 300.0), 2: ((0, 1100, 30), 300.0)})


def wait(pred, timeout=30.0):
    end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.01)


def test_target_added_is_offered_to_the_swarm_and_done_on_time(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    s = sc.loads(SCENARIO, "offer.toml")
    info, box = RunInfo(), {}
    mcap = str(tmp_path / "offer.mcap")

    def go():
        try:
            box["r"] = fly(s, speed=10, record=mcap, plan_iterations=2000, info=info)
        except BaseException as e:      # reported by the test thread
            box["e"] = e
    th = threading.Thread(target=go, daemon=True)
    th.start()
    try:
        wait(lambda: info.fleet is not None and info.fleet.state == "flying" and info.fleet.mission_time() > 2
             and all(v.agent_state for v in info.fleet.vehicles.values()) or "e" in box)
        assert "e" not in box, box.get("e")
        f = info.fleet
        deadline = round(f.mission_time() + 40.0, 1)
        assert main(["target", "add", "--position", "80", "30", "30", "--deadline", str(deadline),
                     "--mission", "offer-it", "--timeout", "10"]) == 0
        said = capsys.readouterr().out
        assert "target 3 -> UAV 1" in said and "by swarm offer" in said and "cannot be met" not in said, said
        th.join(120)
    finally:
        if info.fleet is not None and th.is_alive():
            info.fleet.stop_requested = True
            th.join(30)
    assert "e" not in box, box.get("e")
    r = box["r"]
    assert r["targets"] == 3 and r["targets_completed"] == 3 and r["late_targets"] == 0, r
    assert r["collaboration_requests"] >= 1 and r["collaborations_granted"] >= 1, r
    done = info.fleet.done[3]
    assert done["uav"] == 1 and done["time"] <= deadline, done

    rec = Recording(mcap)
    added = [json.loads(m.data) for ch, m in iter_messages(mcap, rec) if ch.topic == "/events/target_added"]
    assert [a["path"] for a in added] == ["offered", "offer"], added
    assert added[0]["finish"] > deadline and added[1]["uav"] == 1 and added[1]["request_id"].startswith("0.")
    assert main(["replay", mcap, "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == r
    assert main(["replay", mcap, "--check"]) == 0            # the ground station's FSM (UAV 0) re-run too
    assert "3 agents" in capsys.readouterr().out
