"""`swarm run` with the emulator and the agents in child processes (what it does past 16 vehicles): the
same whole run as test_run_lost (a vehicle fails, its targets go to the others), its agent stopped
by the child, every link recorded (the agents' frames come back over a pipe), both children reaped."""
from __future__ import annotations

from groundstation import scenario as sc
from groundstation.fleet.run import RunInfo, RunOptions, fly
from test_run_lost import SCENARIO, _events
from waiting import wait_until


def test_child_processes_run_completes_a_lost_vehicles_targets(tmp_path, monkeypatch, caplog):
    import logging
    caplog.set_level(logging.INFO, logger="vehicle_agent")
    import groundstation.fleet.embedded as fe
    started = []
    real = fe.Embedded.start

    def spy(self):
        out = real(self)
        started.append((self.emulator, self.agent_proc))
        return out
    monkeypatch.setattr(fe.Embedded, "start", spy)
    s = sc.loads(SCENARIO, "lost.toml")
    info = RunInfo()
    mcap = str(tmp_path / "lost.mcap")

    def linked(f):
        # The run does not wait for the agents (they matter from the plan on), but UAV 1 fails 6 s into
        # the mission, 0.3 wall s at x20: its agent must have heard its autopilot before the run connects,
        # however long the child takes to start, for its link to be in the recording.
        up = wait_until(lambda: all(f"agent {u}: autopilot link up" in caplog.text for u in (1, 2, 3)), 60.0)
        assert up, caplog.text
    r = fly(s, RunOptions(speed=20, record=mcap, live_file=False, plan_iterations=5000, emulator="process",
                          agent_mode="process"), info=info, on_fleet=linked)
    ((emu, agents),) = started
    assert type(emu).__name__ == "EmulatorProcess" and emu.proc is None and emu.error is None   # reaped
    assert type(agents).__name__ == "AgentProcess" and agents.proc is None and agents.error is None
    assert "vehicle_agent: stopping the agent of UAV 1" in caplog.text       # said by the child
    assert info.fleet.vehicles[1].lost
    assert r["targets_completed"] == 4 and r["late_targets"] == 0, r
    assert [e["state"] for e in _events(mcap, "link") if e["uav"] == 1] == ["up", "lost"]
    from swarmlink.record.reader import Recording, iter_messages
    topics = {ch.topic for ch, _ in iter_messages(mcap, Recording(mcap))}
    for u in (1, 2, 3):
        assert {f"/mavlink/uav{u}/rx", f"/mavlink/uav{u}/tx", f"/mavlink/agent{u}/rx"} <= topics
    assert info.agent_errors == 0


def test_the_in_process_emulator_and_agents_still_fly_a_run(tmp_path):
    from scenario_files import toml
    s = sc.loads(toml("thread-it", uavs={1: (0, 0, 30), 2: (200, 0, 30)},
                      targets={1: ((40, 0, 30), 150.0), 2: ((200, 40, 30), 150.0)}), "thread.toml")
    info = RunInfo()
    r = fly(s, RunOptions(speed=20, record=str(tmp_path / "t.mcap"), live_file=False, plan_iterations=2000,
                          emulator="thread", agent_mode="thread"), info=info)
    assert r["targets_completed"] == 2 and r["late_targets"] == 0, r
    assert info.agent_errors == 0
