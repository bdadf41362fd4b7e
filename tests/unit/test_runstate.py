"""The run-state file of a `--connect` run and what `--resume` makes of it: which run is resumable,
when it is written, and the check that a vehicle's mission is one of the run's."""
from __future__ import annotations

import json
import os
from dataclasses import replace

import pytest

from groundstation.fleet.errors import FleetError
from groundstation.fleet.options import RunOptions
from groundstation.fleet.resume import Prior, Reattach
from groundstation.fleet.runstate import FORMAT, ResumeError, StateWriter, find_resumable, resumed
from groundstation.fleet.state import MissionClock, RunState, RunStatus, Targets, Vehicle, Vehicles
from groundstation.scenario import dumps, loads
from swarmlink.mavlink.slackmeta import MissionSchedule, MissionVisit, TargetMeta

from scenario_files import one_uav

SCENARIO = one_uav("rs-unit")


@pytest.fixture
def runtime(tmp_path, monkeypatch):
    d = tmp_path / "rt"
    monkeypatch.setenv("SWARM_RUNTIME_DIR", str(d))
    d.mkdir()
    return d


def _dead_pid() -> int:
    """A process id that is certainly not running: a child that has exited and been reaped."""
    pid = os.fork()
    if pid == 0:
        os._exit(0)
    os.waitpid(pid, 0)
    return pid


def _doc(scenario, pid, **over) -> dict:
    d = {"format": FORMAT, "mission": scenario.mission.name, "started": 1.0, "pid": pid,
         "scenario_toml": dumps(scenario), "plan": {"seed": 3, "objective": "deadline", "plan_iterations": 500,
                                                    "plan_time": None, "routes": [[1, [5]]]},
         "speed": 20.0, "collab": True, "connect": {"1": "udpout:127.0.0.1:14560"}, "zenoh_connect": None,
         "zenoh_secure": None, "hosted_bus": "tcp/127.0.0.1:7999", "recordings": ["/x/first.mcap"],
         "clock": {"start_sim": 12.5, "by_uav": {"1": 12.5}}, "done": [], "added": [], "epochs": {},
         "lost": [], "written_off": [], "sidecars": {}, "collab_rounds": {}}
    d.update(over)
    return d


def _put(runtime, name, doc):
    (runtime / name).write_text(json.dumps(doc))


def test_nothing_to_resume_is_bad_input(runtime):
    with pytest.raises(ResumeError, match="no run of mission 'rs-unit' to resume"):
        find_resumable("rs-unit")
    s = loads(SCENARIO)
    _put(runtime, "state-1-1-0.json", _doc(s, _dead_pid(), mission="other"))
    with pytest.raises(ResumeError, match="no run of mission"):
        find_resumable("rs-unit")


def test_a_run_still_running_or_never_started_is_not_resumed(runtime):
    s = loads(SCENARIO)
    _put(runtime, "state-1-1-0.json", _doc(s, os.getppid()))         # our parent: alive
    with pytest.raises(ResumeError, match="still running"):
        find_resumable("rs-unit")
    _put(runtime, "state-1-1-0.json", _doc(s, _dead_pid(), clock={"start_sim": None, "by_uav": {}}))
    with pytest.raises(ResumeError, match="before its missions started"):
        find_resumable("rs-unit")


def test_the_newest_dead_run_is_resumed_with_its_own_settings(runtime):
    s = loads(SCENARIO)
    dead = _dead_pid()
    _put(runtime, "state-1-1-0.json", _doc(s, dead, started=1.0, recordings=["/x/old.mcap"]))
    _put(runtime, "state-1-2-0.json", _doc(s, dead, started=2.0))
    o, prior = resumed(s, RunOptions(resume=True, seed=0, speed=1.0))
    assert prior.mcap == "/x/first.mcap" and prior.start_sim == 12.5 and prior.start_by_uav == {1: 12.5}
    assert (o.seed, o.plan_iterations, o.speed, o.connect) == (3, 500, 20.0, {1: "udpout:127.0.0.1:14560"})
    assert o.zenoh_listen == "tcp/127.0.0.1:7999"                     # the dead run's own hub, hosted again
    o2, _ = resumed(s, RunOptions(resume=True, connect={1: "udpout:10.0.0.9:14550"}, zenoh_connect="tcp/h:1"))
    assert o2.connect == {1: "udpout:10.0.0.9:14550"} and o2.zenoh_connect == "tcp/h:1" and o2.zenoh_listen is None


def test_another_scenario_under_the_same_name_is_refused(runtime):
    s = loads(SCENARIO)
    _put(runtime, "state-1-1-0.json", _doc(s, _dead_pid()))
    other = loads(SCENARIO.replace("deadline = 100.0", "deadline = 90.0"))
    with pytest.raises(ResumeError, match="is not the scenario"):
        resumed(other, RunOptions(resume=True))


def test_the_recording_resumed_is_never_overwritten(runtime):
    s = loads(SCENARIO)
    _put(runtime, "state-1-1-0.json", _doc(s, _dead_pid()))
    with pytest.raises(ResumeError, match="would be overwritten"):
        resumed(s, RunOptions(resume=True, record="/x/../x/first.mcap"))


def test_a_signed_run_is_resumed_only_with_its_key(runtime):
    s = loads(SCENARIO)
    _put(runtime, "state-1-1-0.json", _doc(s, _dead_pid(), signed=True))
    with pytest.raises(ResumeError, match="give --signing-key"):
        resumed(s, RunOptions(resume=True))
    o, _ = resumed(s, RunOptions(resume=True, signing_key=bytes(32)))
    assert o.signing_key == bytes(32)


def test_a_damaged_state_is_a_clear_error(runtime):
    s = loads(SCENARIO)
    _put(runtime, "state-1-1-0.json", _doc(s, _dead_pid(), plan={"seed": "x"}))
    with pytest.raises(ResumeError, match="damaged"):
        resumed(s, RunOptions(resume=True))
    with pytest.raises(FleetError, match="damaged"):
        Prior(_doc(s, 1, clock={"start_sim": 1.0, "by_uav": {"1": "soon"}}), "f.json")


class _Tally:
    requests: dict = {}
    granted: dict = {}


class _Unheard:
    """A vehicle link that has heard nothing yet (no clock)."""
    def sim_now(self):
        return None


def _shared(scenario):
    targets = Targets.of(scenario)
    vehicles = Vehicles({1: Vehicle(1, _Unheard(), None)})
    return targets, vehicles, MissionClock(vehicles), RunStatus(RunState.FLYING)


def test_written_when_something_changed_and_replaces_the_resumed_one(tmp_path):
    s = loads(SCENARIO)
    targets, vehicles, clock, run = _shared(s)
    old = tmp_path / "state-old.json"
    old.write_text("{}")
    w = StateWriter(tmp_path / "state-new.json", {"format": FORMAT, "mission": "rs-unit"}, targets, vehicles, clock,
                    run, {1: None}, lambda u: [], _Tally(), replaces=old)
    w.tick()
    assert w.writes == 0 and not w.path.exists() and old.exists()      # missions not started: nothing to resume
    clock.start_sim = 40.0
    vehicles[1].start_sim = 41.0
    w.tick()
    w.tick()
    assert w.writes == 1 and not old.exists()
    d = json.loads(w.path.read_text())
    assert d["clock"] == {"start_sim": 40.0, "by_uav": {"1": 41.0}} and d["done"] == [] and d["pid"] == os.getpid()
    targets.record_done({"time": 9.0, "uav": 1, "target": 5, "deadline": 100.0, "late": False, "owner": 1})
    targets.add(6, (1.0, 2.0, 3.0), 80.0)
    w.base["scenario_targets"] = [5]
    w.tick()
    d = json.loads(w.path.read_text())
    assert w.writes == 2 and [f["target"] for f in d["done"]] == [5]
    assert d["added"] == [{"target": 6, "position": [1.0, 2.0, 3.0], "deadline": 80.0}]
    assert not list(tmp_path.glob("*.tmp"))
    w.remove()
    assert not w.path.exists()


def _visit(target, position, deadline):
    return MissionVisit(TargetMeta(target, deadline, 0.0, 0.0, 0.0, 0.0), position, 6.0)


def test_a_mission_not_of_the_run_is_named():
    s = loads(SCENARIO)
    targets, vehicles, _, _ = _shared(s)
    r = Reattach(vehicles, targets, None, None, None, replace(RunOptions().fleet_options()), lambda: 0.0)

    def why(*visits):
        return r.mismatch(MissionSchedule(start=(0.0, 0.0, 20.0), visits=visits, end="loiter"))
    assert why(_visit(5, (50.0, 0.0, 20.0), 100.0)) == ""
    assert why(_visit(5, (50.2, 0.1, 20.0), 100.0)) == ""             # the encoding's centimetres
    assert "not one of the run's" in why(_visit(9, (50.0, 0.0, 20.0), 100.0))
    assert "the run's is at" in why(_visit(5, (80.0, 0.0, 20.0), 100.0))
    assert "deadline 90 s" in why(_visit(5, (50.0, 0.0, 20.0), 90.0))


def test_what_the_dead_run_knew_is_carried_into_the_new_recording():
    """Its targets done and collaboration rounds are recorded again (the summary covers the whole
    mission, each counted once), its added targets and lost vehicles are this run's."""
    from groundstation.fleet.resume import carry_over
    from groundstation.fleet.state import RunLog
    from groundstation.fleet.track import Tracker
    from swarmlink.record.summary import RunTally
    s = loads(SCENARIO)
    targets = Targets.of(s)
    vehicles = Vehicles({1: Vehicle(1, None, Tracker(1, None, (2.0, 2.0, 2.0), targets.deadlines))})
    tally = RunTally("rs-unit", 1, 1)
    log = RunLog(None, tally, MissionClock(vehicles))
    done = {"time": 30.0, "uav": 1, "target": 5, "deadline": 100.0, "late": False, "owner": 1}
    req = {"kind": "collab_request", "time": 20.0, "request_id": "r1", "uav": 1, "target": 5}
    granted = {"kind": "collab_granted", "time": 21.0, "request_id": "r1", "uav": 1, "helper": 1, "target": 5}
    prior = Prior(_doc(s, 1, done=[done], added=[{"target": 6, "position": [1, 2, 3], "deadline": 70}],
                       epochs={"5": 2}, next_id=7, lost=[1], written_off=[1],
                       collab_rounds={"requests": [req, {"kind": "collab_request", "time": "late"}],
                                      "granted": [granted]}), "f.json")
    carry_over(prior, targets, vehicles, log, None)
    assert targets.done == {5: done} and vehicles[1].tracker.done == {5}
    assert targets.deadlines == {5: 100.0, 6: 70.0} and targets.new_id() == 7 and targets.epochs == {5: 2}
    assert vehicles[1].lost and vehicles[1].written_off and vehicles[1].start_sim == 12.5
    got = tally.summary("", 0)
    assert (got["targets_completed"], got["collaboration_requests"], got["collaborations_granted"]) == (1, 1, 1)
    carry_over(prior, targets, vehicles, log, None)                 # twice: still counted once
    assert tally.summary("", 0)["targets_completed"] == 1


def test_targets_done_while_no_ground_station_ran_are_bounded_in_time():
    """Behind MISSION_CURRENT and not seen done by the dead run: done between its last look and now.
    Reported at now; late only when the deadline was before the last look (between: unknown, on time)."""
    from groundstation.fleet.resume import done_unseen
    from groundstation.fleet.track import Tracker
    visits = tuple(replace(_visit(t, (10.0 * t, 0.0, 20.0), dl), waypoint_seq=seq)
                   for t, dl, seq in ((1, 30.0, 2), (2, 50.0, 4), (3, 90.0, 6), (4, 95.0, 8)))
    tr = Tracker(1, MissionSchedule(start=(0.0, 0.0, 20.0), visits=visits), (2.0, 2.0, 2.0),
                 {1: 30.0, 2: 50.0, 3: 90.0, 4: 95.0}, owner={1: 1, 2: 1, 3: 2, 4: 1})
    tr.done.add(1)                                       # the dead run saw it
    got = done_unseen(tr, 7, since=60.0, now=80.0, deadlines=tr.deadlines)   # flying to target 4's waypoint
    assert [(f["target"], f["time"], f["late"], f["owner"]) for f in got] == [(2, 80.0, True, 1), (3, 80.0, False, 2)]
    assert done_unseen(tr, 2, 60.0, 80.0, tr.deadlines) == []                # at target 1's waypoint: nothing behind
