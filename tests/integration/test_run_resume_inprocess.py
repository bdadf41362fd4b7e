"""`swarm run --resume` against an emulator in this process, the first run dying by an exception in its
status hook while flying (its run-state stays, as after a kill): a PX4 swarm - whose missions hold no
slack metadata - is picked up with the sidecars the run-state kept; a vehicle whose mission is not the
one the run uploaded is an error naming it (exit 3: the run cannot go on), never a guess; with no run
to resume it is bad input (exit 2) before anything starts."""
from __future__ import annotations

import json
import threading

import pytest

from emulator import Emulator, RealClock
from groundstation import liverun
from groundstation import scenario as sc
from groundstation.cli import main
from groundstation.fleet.embedded import scenario_config
from groundstation.fleet.run import RunOptions, fly

from live_run import wait
from scenario_files import toml


class Died(Exception):
    pass


def _states(runtime) -> list[dict]:
    return [json.loads(p.read_text()) for p in runtime.glob("state-*.json")]


def _die(fleet):
    if fleet.state_writer is not None and fleet.state_writer.writes and fleet.done:
        raise Died("the ground station dies while flying")


def test_a_px4_swarm_is_resumed_with_the_sidecars_the_run_kept(tmp_path, monkeypatch, capsys):
    runtime = tmp_path / "runtime"
    monkeypatch.setenv("SWARM_RUNTIME_DIR", str(runtime))
    path = tmp_path / "px4.toml"
    text = toml("px4-it", uavs={1: (0, 0, 20), 2: (0, 60, 20)},
                targets={1: ((60, 0, 20), 300.0), 2: ((200, 0, 20), 300.0), 3: ((60, 60, 20), 300.0),
                         4: ((200, 60, 20), 300.0)})
    path.write_text(text.replace('name = "quad"', 'name = "quad"\nautopilot = "px4"', 1))
    s = sc.load(path)
    assert s.type_of(1).autopilot == "px4"
    emu = Emulator(scenario_config(s, 0), clock=RealClock(20.0)).start()
    added = {}

    def operator():                # from "another terminal": a target known only now, re-planned onto a UAV
        wait(lambda: liverun.runs() and any(len(d["done"]) for d in _states(runtime)), 60)
        added["rc"] = main(["target", "add", "--position", "130", "30", "20", "--deadline", "300", "--id", "9",
                            "-q", "--timeout", "20"])

    def die_once_uploaded(fleet):  # ... and the ground station dies once that UAV flies its new mission
        if fleet.state_writer is not None and 9 in fleet.deadlines and fleet.done and \
                not any(fleet.missions.busy(u) or fleet.missions.pending(u) for u in fleet.vehicles):
            _die(fleet)
    try:
        addrs = {u.id: "udpout:%s:%d" % emu.address(u.id) for u in s.uavs}
        th = threading.Thread(target=operator, daemon=True)
        th.start()
        with pytest.raises(Died):
            fly(s, RunOptions(connect=addrs, speed=20.0, plan_iterations=500, record=str(tmp_path / "a.mcap")),
                on_status=die_once_uploaded)
        th.join(30)
        assert added.get("rc") == 0
        (state,) = _states(runtime)
        assert set(state["sidecars"]) == {"1", "2"} and 1 <= len(state["done"]) < 5
        assert [a["target"] for a in state["added"]] == [9]
        capsys.readouterr()
        rc = main(["run", str(path), "--resume", "--json", "-q", "--record", str(tmp_path / "b.mcap")])
        got = capsys.readouterr()
    finally:
        emu.stop()
    r = json.loads(got.out)
    # the added target's mission decoded with the sidecar of the run's own re-upload (the plan's no longer fits)
    assert rc == 0 and r["targets"] == 5 and r["targets_completed"] == 5 and r["late_targets"] == 0, (r, got.err)
    assert not list(runtime.glob("state-*.json"))


def test_a_mission_that_is_not_the_runs_is_refused(tmp_path, monkeypatch, capsys):
    runtime = tmp_path / "runtime"
    monkeypatch.setenv("SWARM_RUNTIME_DIR", str(runtime))
    path = tmp_path / "refused.toml"
    path.write_text(toml("refused-it", uavs={1: (0, 0, 20)}, targets={1: ((80, 0, 20), 300.0),
                                                                        2: ((400, 0, 20), 300.0)}))
    s = sc.load(path)
    emu = Emulator(scenario_config(s, 0), clock=RealClock(20.0)).start()
    try:
        addr = "udpout:%s:%d" % emu.address(1)

        with pytest.raises(Died):
            fly(s, RunOptions(connect={1: addr}, speed=20.0, plan_iterations=500, record=str(tmp_path / "a.mcap")),
                on_status=_die)
        assert len(list(runtime.glob("state-*.json"))) == 1               # kept: the vehicle flies on
        assert main(["mission", "clear", "--from", addr, "-q"]) == 0       # someone else's hand on it
        capsys.readouterr()
        rc = main(["run", str(path), "--resume", "-q", "--record", str(tmp_path / "b.mcap")])
        err = capsys.readouterr().err
        assert rc == 3 and "UAV 1: its mission" in err and "not one this run uploaded" in err, err
        assert "Traceback" not in err
        assert len(list(runtime.glob("state-*.json"))) == 1               # still there to resume once it is put right
    finally:
        emu.stop()


def test_nothing_to_resume_exits_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SWARM_RUNTIME_DIR", str(tmp_path / "runtime"))
    path = tmp_path / "none.toml"
    path.write_text(toml("none-it", uavs={1: (0, 0, 20)}, targets={1: ((80, 0, 20), 300.0)}))
    assert main(["run", str(path), "--resume", "--json"]) == 2
    got = capsys.readouterr()
    assert "no run of mission 'none-it' to resume" in got.err and got.out == ""
