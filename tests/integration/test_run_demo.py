"""`swarm demo` end to end (emulator, 5 agents, Zenoh hub, MCAP) through the real CLI: every target
completed, no deadline missed with collaboration on, the result keys of docs/runtime.md exactly,
and `swarm replay --json` of the recording prints the same object.

At x8 (~30 s; the demo itself runs at x5): x20 keeps every deadline on a quiet machine, but on a
loaded shared machine each mission item of an agent's handover upload can take 60-250 ms of wall
time, many mission seconds at x20, so the outcome would depend on the load; x20 runs are
bench/fleet.py's business."""
from __future__ import annotations

import json

from groundstation import liverun
from groundstation.cli import main

KEYS = ["scenario", "vehicles", "targets", "targets_completed", "late_targets", "collaboration_requests",
        "collaborations_granted", "sim_time_s", "wall_time_s", "mcap", "messages_recorded", "planned_vs_flown"]


def test_demo_keeps_every_deadline_with_collaboration(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)                   # logs/ goes to this test's own folder
    mcap = str(tmp_path / "demo.mcap")
    assert main(["demo", "--json", "--speed", "8", "--record", mcap]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    r = json.loads(out[-1])
    assert list(r) == KEYS
    assert r["scenario"] == "demo" and r["vehicles"] == 5 and r["targets"] == 20
    assert r["targets_completed"] == 20 and r["late_targets"] == 0, r
    assert r["collaboration_requests"] >= 1 and r["collaborations_granted"] >= 1, r
    assert r["mcap"] == mcap and r["messages_recorded"] > 1000
    assert 0 < r["sim_time_s"] < 300 and r["wall_time_s"] > 0
    assert not liverun.runs()                                     # the live-run file is removed when the run ends
    assert main(["replay", mcap, "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == r
