"""The run-state file: what a `swarm run --connect` keeps on disk so that `swarm run --resume` can pick
the swarm back up after the ground station died (SIGKILL, a crash, a power cut).

What it keeps, and why only that: the vehicles are the truth about what they fly (their missions,
read back on resume, and MISSION_CURRENT for how far they got) and the agents about who owns what
after handovers (their Claims on the bus). What only the ground station knows is kept here: the
scenario it flew and how its plan was made (the same seeded plan is made again), where the vehicles
and the bus are, each vehicle's clock at mission time 0, the targets done with when and by whom (a
mission only says a target lies behind the vehicle), the targets operators added, the epochs handed
out, the vehicles lost, the metadata sidecars of PX4 missions (their autopilot stores none), the
collaboration rounds counted so far and the recordings of the run.

One JSON file per run beside the live-run files (groundstation.liverun.runtime_dir), written
atomically (a temporary file, then os.replace: a kill mid-write leaves the previous state) when what
it holds changed, looked at every status period, and at least every REFRESH s with the mission time
(a target it had not seen done by then was done later). The run removes it when it ends by itself; it stays
when the ground station was killed, or interrupted or failed while the vehicles fly their missions.

    path, doc = find_resumable("demo")       # ResumeError: none, or its ground station still runs
    writer = StateWriter(path, base, targets, vehicles, clock, sidecars, tally, run)
    writer.tick()                             # every status period: written if something changed
    writer.remove()                           # the run finished
"""
from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from groundstation import liverun
from groundstation.fleet.state import RunState

if TYPE_CHECKING:
    from groundstation.fleet.options import RunOptions
    from groundstation.fleet.resume import Prior
    from groundstation.fleet.runtime import Fleet
    from groundstation.fleet.state import MissionClock, RunStatus, Targets, Vehicles
    from groundstation.scenario import Scenario

log = logging.getLogger("groundstation.fleet")
FORMAT = 1
REFRESH = 1.0              # wall s: written at least this often (its mission time bounds what was done after)


class ResumeError(ValueError):
    """Nothing to resume: no run-state of the mission, its ground station still runs, or it is not
    this scenario's (bad input: the command line asks for what is not there)."""


def new_path() -> Path:
    """A fresh state file path for this run (keyed by process and time, like the live-run file)."""
    folder = liverun.runtime_dir()
    n = 0
    while True:
        p = folder / f"state-{os.getpid()}-{time.time_ns()}-{n}.json"
        if not p.exists():
            return p
        n += 1


def states(mission: str | None = None) -> list[tuple[Path, dict]]:
    """Every readable run-state (of `mission` when given), oldest first."""
    out = []
    for p in liverun.runtime_dir().glob("state-*.json"):
        try:
            d = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(d, dict) and d.get("format") == FORMAT and (mission is None or d.get("mission") == mission):
            out.append((p, d))
    return sorted(out, key=lambda x: x[1].get("started", 0.0))


def find_resumable(mission: str) -> tuple[Path, dict]:
    """The run of `mission` to resume: the newest whose ground station is gone and whose missions
    were started. ResumeError when there is none or its ground station still runs."""
    found = states(mission)
    if not found:
        raise ResumeError(f"no run of mission {mission!r} to resume ({liverun.runtime_dir()} holds no run-state "
                          "of it: only a `swarm run --connect` that started its missions leaves one)")
    path, doc = found[-1]
    if liverun.alive(doc.get("pid")) and doc.get("pid") != os.getpid():
        raise ResumeError(f"the run of mission {mission!r} is still running (pid {doc['pid']}): "
                          "`swarm status` follows it; stop it first to take it over")
    if not isinstance(doc.get("clock"), dict) or doc["clock"].get("start_sim") is None:
        raise ResumeError(f"the run of mission {mission!r} (pid {doc.get('pid')}) died before its missions "
                          "started: start it again without --resume")
    return path, doc


def _write(path: Path, doc: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc), encoding="utf-8")
    os.replace(tmp, path)


class StateWriter:
    """Keeps the run's state file up to date from the shared run state (groundstation.fleet.state).

    base: what does not change while it runs (mission, scenario, plan settings, addresses, bus,
    recordings); sidecars: {uav: Sidecar | None} as the mission operations keep them; heard(uav):
    the sidecars agents published of their own missions; tally: the recorder's RunTally (its
    collaboration rounds); replaces: the state file of the run this one resumes, removed once this
    one is written with its missions flying."""

    def __init__(self, path: Path, base: dict, targets: Targets, vehicles: Vehicles, clock: MissionClock,
                 run: RunStatus, sidecars: dict, heard: Callable[[int], list], tally: Any,
                 replaces: Path | None = None):
        self.path, self.base, self.targets, self.vehicles, self.clock, self.run = \
            path, base, targets, vehicles, clock, run
        self.sidecars, self.heard, self.tally, self.replaces = sidecars, heard, tally, replaces
        self._last: Any = None
        self._at = 0.0
        self.writes = 0

    def _fingerprint(self) -> tuple:
        """Cheap: what changes when the state that matters does."""
        tg, ta = self.targets, self.tally
        return (self.clock.started, len(tg.done), len(tg.deadlines), sum(tg.epochs.values()),
                tuple((v.lost, v.written_off) for v in self.vehicles.values()),
                tuple(id(s) for s in self.sidecars.values()),
                tuple(len(self.heard(u)) and id(self.heard(u)[0]) for u in self.vehicles),
                len(getattr(ta, "requests", ())), len(getattr(ta, "granted", ())))

    def document(self) -> dict:
        tg, ta = self.targets, self.tally
        scenario_ids = set(self.base.get("scenario_targets", ()))
        cars: dict[str, list[str]] = {}
        for u in self.vehicles:
            mine = self.sidecars.get(u)
            got = ([mine] if mine is not None else []) + [s for s in self.heard(u) if s is not mine]
            if got:
                cars[str(u)] = [s.to_json() for s in got]
        return dict(self.base, pid=os.getpid(), saved=time.time(), state=self.run.state.value,
                    mission_time=self.clock.now(),
                    clock={"start_sim": self.clock.start_sim,
                           "by_uav": {str(v.uav): v.start_sim for v in self.vehicles.values()}},
                    done=[tg.done[t] for t in sorted(tg.done)],
                    added=[{"target": t, "position": list(tg.positions[t]), "deadline": tg.deadlines[t]}
                           for t in sorted(tg.deadlines) if t not in scenario_ids],
                    epochs={str(t): e for t, e in sorted(tg.epochs.items())}, next_id=tg.next_id,
                    lost=sorted(v.uav for v in self.vehicles.values() if v.lost),
                    written_off=sorted(v.uav for v in self.vehicles.values() if v.written_off),
                    sidecars=cars,
                    collab_rounds={"requests": list(getattr(ta, "requests", {}).values()),
                            "granted": list(getattr(ta, "granted", {}).values())})

    def tick(self) -> None:
        """Written when something that matters changed since the last write (never fatal)."""
        if not self.clock.started or self.run.state not in (RunState.FLYING, RunState.FINISHED):
            return                          # nothing to resume before the missions flew (or were re-attached)
        fp = self._fingerprint()
        if fp == self._last and time.monotonic() - self._at < REFRESH:
            return
        try:
            _write(self.path, self.document())
        except (OSError, TypeError, ValueError) as e:
            log.warning("run-state %s not written: %s", self.path, e)
            return
        self._last, self.writes, self._at = fp, self.writes + 1, time.monotonic()
        if self.replaces is not None:       # this run carries the mission on now
            try:
                self.replaces.unlink()
            except OSError:
                pass
            self.replaces = None

    def remove(self) -> None:
        for p in (self.path, self.path.with_suffix(".tmp")):
            try:
                p.unlink()
            except OSError:
                pass


# -- what fly() asks of the run-state (groundstation.fleet.run) ---------------------------------------
def _routes(plan) -> list:
    return [[int(getattr(r.uav, "id", r.uav)), [int(t) for t in r.targets]] for r in plan.routes]


def resumed(scenario: Scenario, o: RunOptions) -> tuple[RunOptions, Prior]:
    """The options of the run to resume (its plan's settings, speed and collaboration; its vehicles and
    bus unless given again) and its run-state; ResumeError when there is none or it is another scenario's."""
    from groundstation.fleet.resume import Prior
    from groundstation.scenario import dumps
    path, doc = find_resumable(scenario.mission.name)
    if doc.get("scenario_toml") != dumps(scenario):
        raise ResumeError(f"{scenario.source or scenario.mission.name} is not the scenario the run of pid "
                          f"{doc.get('pid')} flew (same mission name {scenario.mission.name!r}, other content): "
                          "resume it with the scenario it was started with")
    if o.record and any(os.path.abspath(o.record) == os.path.abspath(str(r)) for r in doc.get("recordings", [])):
        raise ResumeError(f"--record {o.record} is a recording of the run being resumed: it would be overwritten; "
                          "the resumed run records into a new file (it names the one it continues)")
    if doc.get("signed") and o.signing_key is None:
        raise ResumeError(f"the run of pid {doc.get('pid')} signed its MAVLink (its vehicles accept only signed "
                          "packets): give --signing-key or --signing-passphrase again (the run-state holds no key)")
    try:
        p = doc["plan"]
        connect = o.connect or {int(u): str(a) for u, a in doc["connect"].items()}
        hosted = doc.get("hosted_bus") if not (o.zenoh_connect or o.zenoh_listen) else None
        o = replace(o, seed=int(p["seed"]), objective=str(p["objective"]), plan_iterations=p["plan_iterations"],
                    plan_time=p["plan_time"], speed=float(doc["speed"]), collab=bool(doc["collab"]),
                    connect=connect, zenoh_connect=o.zenoh_connect or doc.get("zenoh_connect"),
                    zenoh_secure=o.zenoh_secure or doc.get("zenoh_secure"),
                    zenoh_listen=o.zenoh_listen or hosted)
    except (KeyError, TypeError, ValueError) as e:
        raise ResumeError(f"the run-state file {path} is damaged ({type(e).__name__}: {e})") from None
    return o, Prior(doc, path)


def prior_plan(scenario: Scenario, prior: Prior):
    """The dead run's plan, its routes scored again by the planner's evaluator, or None (then the seeded
    planner makes it again): a resume must not spend the seconds of annealing (the demo's 100000
    iterations: about 10 s) while no ground station serves the swarm. None when a target of the
    scenario is in no route or a route names a UAV or target the scenario does not have."""
    from groundstation.planner.evaluator import evaluate
    from groundstation.planner.instance import build
    from groundstation.planner.solver import DEFAULT_BETA, DEFAULT_GAMMA
    p = prior.doc.get("plan", {})
    inst = build(scenario)
    try:
        routes: list[list[int]] = [[] for _ in range(inst.m)]
        for uav, targets in p["routes"]:
            routes[inst.uindex(int(uav))] = [inst.tindex(int(t)) for t in targets]
        objective, seed = str(p["objective"]), int(p["seed"])
    except (KeyError, TypeError, ValueError, IndexError):
        return None
    if sorted(j for r in routes for j in r) != list(range(inst.n)):
        return None
    return evaluate(inst, routes, objective=objective, solver="sa", seed=seed, beta=DEFAULT_BETA,
                    gamma=DEFAULT_GAMMA)


def same_plan(plan, prior: Prior) -> None:
    """The seeded planner makes the same plan again; say so when it did not (the missions flown are
    the vehicles' anyway: the plan only warm-starts re-plans and names each target's planned UAV)."""
    if prior.doc.get("plan", {}).get("routes") != _routes(plan):
        log.warning("the plan made again differs from the resumed run's (another planner version?): "
                    "the vehicles' missions are flown as they are")


def state_writer(scenario: Scenario, plan, o: RunOptions, fleet: Fleet, recorder, endpoint: str,
                 prior: Prior | None) -> StateWriter:
    """The run-state writer of a `--connect` run (its vehicles outlive this process)."""
    from groundstation.scenario import dumps
    base = {"format": FORMAT, "mission": scenario.mission.name, "started": time.time(),
            "source": scenario.source, "scenario_toml": dumps(scenario),
            "scenario_targets": [t.id for t in scenario.targets],
            "plan": {"seed": o.seed, "objective": o.objective, "plan_iterations": o.plan_iterations,
                     "plan_time": o.plan_time, "routes": _routes(plan)},
            "speed": o.speed, "collab": o.collab, "connect": {str(u): a for u, a in (o.connect or {}).items()},
            "zenoh_connect": o.zenoh_connect, "zenoh_secure": o.zenoh_secure,
            "hosted_bus": None if o.zenoh_connect else endpoint, "signed": o.signing_key is not None,
            "recordings": (prior.recordings if prior is not None else []) + [recorder.path]}
    return StateWriter(new_path(), base, fleet.targets, fleet.vehicles, fleet.clock, fleet.run_status,
                       fleet.missions.sidecars, fleet.missions.heard_sidecars, recorder.tally,
                       replaces=prior.path if prior is not None else None)
