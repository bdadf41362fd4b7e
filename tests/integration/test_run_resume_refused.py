"""`swarm run --resume` refuses what it cannot honestly pick up: a vehicle whose mission is not the one
the run uploaded is an error naming it (exit 3: the run cannot go on), never a guess; with no run to
resume it is bad input (exit 2) before anything starts. The first run here dies by an exception in
its status hook while flying (the run-state stays, as after a kill)."""
from __future__ import annotations

import pytest

from emulator import Emulator, RealClock
from groundstation import scenario as sc
from groundstation.cli import main
from groundstation.fleet.embedded import scenario_config
from groundstation.fleet.run import RunOptions, fly

from scenario_files import toml


class Died(Exception):
    pass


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

        def die(fleet):
            if fleet.state_writer is not None and fleet.state_writer.writes:
                raise Died("the ground station dies while flying")
        with pytest.raises(Died):
            fly(s, RunOptions(connect={1: addr}, speed=20.0, plan_iterations=500, record=str(tmp_path / "a.mcap")),
                on_status=die)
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
