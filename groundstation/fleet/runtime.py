"""The fleet runtime's facade: one object that builds and wires the collaborators of a run.

    fleet = Fleet(scenario, plan, {1: "udpout:127.0.0.1:14560", ...}, bus=bus, recorder=rec,
                  options=FleetOptions(speed=20))
    result = fleet.run()        # the `swarm run --json` object
    fleet.vehicles[1].lost, fleet.done, fleet.state, fleet.mission_time(), fleet.timeline   # while or after
    fleet.close()

It holds no behaviour of its own: each concern is a collaborator handed what it needs (the map is in
groundstation/fleet/__init__.py), and what callers read here is the shared run state
(groundstation.fleet.state) they are wired with. `stop_requested = True` ends the run at the next
loop turn (the CLI on ^C, tests).
"""
from __future__ import annotations

import time
from typing import Callable

from groundstation.fleet.adds import TargetAdds
from groundstation.fleet.custody import Custody
from groundstation.fleet.errors import FleetError
from groundstation.fleet.launch import Launch
from groundstation.fleet.link import FleetIO
from groundstation.fleet.loop import Chores, Outcome, Pump, RunLoop
from groundstation.fleet.lost import LinkWatch
from groundstation.fleet.missionops import MissionOps
from groundstation.fleet.ops import Operator, StatusBoard
from groundstation.fleet.options import FleetOptions
from groundstation.fleet.placer import Placer
from groundstation.fleet.planpub import PlanPublisher
from groundstation.fleet.prepare import Preparation, autopilots_of, fleet_missions
from groundstation.fleet.progress import Progress
from groundstation.fleet.resume import Prior, Reattach, Rejoin, carry_over
from groundstation.fleet.state import (MissionClock, RunLog, RunState, RunStatus, Targets, Timeline, Vehicle,
                                       Vehicles)
from groundstation.fleet.track import Tracker
from groundstation.scenario import Scenario
from swarmlink.record.summary import RunTally

__all__ = ["Fleet", "FleetError", "FleetOptions", "Vehicle"]


class Fleet:
    def __init__(self, scenario: Scenario, plan, addresses: dict[int, str], *, bus=None, recorder=None,
                 options: FleetOptions = FleetOptions(), on_lost: Callable[[int], None] | None = None,
                 on_status: Callable[[Fleet], None] | None = None, signing_key: bytes | None = None,
                 wall: Callable[[], float] = time.monotonic, run_extra: dict | None = None,
                 prior: Prior | None = None):
        """on_lost(uav) when a vehicle is declared lost; on_status(fleet) every status period;
        run_extra: the recording's run metadata extras (written again if operators add targets);
        prior: the run-state of a run to resume (groundstation.fleet.resume): the vehicles' missions are
        read back instead of uploaded, and nothing takes off or starts."""
        missing = sorted(u.id for u in scenario.uavs if u.id not in addresses)
        if missing:
            raise FleetError(f"no MAVLink address for UAV(s) {missing}")
        o = scenario.mission.origin
        origin = (o.lat, o.lon, o.alt)
        name = scenario.mission.name
        self.autopilots = autopilots_of(scenario)
        self.state_writer = None               # a StateWriter (groundstation.fleet.runstate), set by fly()
        self.io = FleetIO({u: a for u, a in addresses.items() if any(x.id == u for x in scenario.uavs)},
                          origin, speed=options.speed, recorder=recorder, signing_key=signing_key, wall=wall,
                          autopilots=self.autopilots)
        try:
            self._wire(scenario, plan, origin, name, bus, recorder, options, on_lost, on_status, wall, run_extra,
                       prior)
        except BaseException:
            if getattr(self, "placer", None) is not None:
                self.placer.close()            # its worker process
            self.io.close()
            raise

    def _wire(self, scenario, plan, origin, name, bus, recorder, options, on_lost, on_status, wall, run_extra,
              prior):
        # the shared run state
        self.targets = targets = Targets.of(scenario)
        owner = {v.target: r.uav for r in plan.routes for v in r.schedule}
        records = {}
        for u in scenario.uavs:
            ty = scenario.type_of(u.id)
            tracker = Tracker(u.id, None, (ty.detect, ty.handle, ty.assess), targets.deadlines, owner)
            records[u.id] = Vehicle(u.id, self.io[u.id], tracker)
        self.vehicles = vehicles = Vehicles(records)
        self.clock = clock = MissionClock(vehicles)
        self.phases = Timeline(wall)
        self.run_status = run = RunStatus()
        tally = recorder.tally if recorder is not None else RunTally(name, len(scenario.uavs), len(scenario.targets))
        log = RunLog(recorder, tally, clock)
        if recorder is not None and scenario.obstacles:     # the map draws the paths flown around obstacles
            from groundstation.missionplan import schedule_of
            log.routes({int(getattr(r.uav, "id", r.uav)): schedule_of(scenario, r) for r in plan.routes},
                       "flight paths around obstacles")
        # while flying: transfers, progress, placement, lost links, added targets
        uploads, sidecars = fleet_missions(scenario, plan, self.autopilots)   # each for its autopilot, checked
        self.missions = missions = MissionOps(vehicles, scenario, origin, log, clock, wall, sidecars)
        if prior is not None:
            carry_over(prior, targets, vehicles, log, missions, clock)
        progress = Progress(vehicles, targets, log, clock, missions)
        self.placer = placer = Placer(scenario, plan, vehicles, targets, missions, log)
        placer.replanner.start()               # its worker imports the planner while the run connects
        links = LinkWatch(vehicles, targets, clock, log, placer, options, wall, on_lost)
        adds = TargetAdds(scenario, targets, vehicles, placer, missions, log, clock, bus=bus, collab=options.collab,
                          speed=options.speed, wall=wall)
        self.custody = custody = Custody(vehicles, targets, missions, placer, log, clock, adds.claims, wall)
        for v in vehicles.values():
            v.link.listeners.append(progress.on_mavlink)
        # the bus side: telemetry, operator commands, status, the plan
        self.bridge = self.operator = None
        if bus is not None:                    # live telemetry on mavlink/<sysid>/<compid>/<MSG>
            from groundstation.fleet.bridge import TelemetryBridge
            self.bridge = TelemetryBridge(bus)
            for v in vehicles.values():
                v.link.listeners.append(self.bridge)
            self.operator = Operator(bus, name, vehicles, log, clock, adds, progress, missions)
        self.status = StatusBoard(name, run, clock, targets, vehicles, tally, recorder, bus)
        plan_pub = PlanPublisher(bus, scenario, plan, clock, vehicles, wall, sidecars)
        # the phases over one selector loop
        chores = Chores(run, plan_pub, self.operator, self.status, lambda: self._status_tick(on_status),
                        options.status_period, wall)
        pump = Pump(self.io, chores)
        if prior is None:
            prep = Preparation(vehicles, uploads, scenario, targets, log, self.phases, options, wall, sidecars)
            launch = Launch(scenario, vehicles, self.io, pump, run, clock, self.phases, plan_pub, options.speed)
        else:
            prep = Reattach(vehicles, targets, missions, log, self.phases, options, wall, prior.mission_time,
                            ask=plan_pub.publish if bus is not None else None)
            launch = Rejoin(prior, run, clock, self.phases, plan_pub)
        self.loop = RunLoop(run=run, pump=pump, preparation=prep, launch=launch, links=links, adds=adds,
                            missions=missions, placer=placer, custody=custody, clock=clock, targets=targets,
                            vehicles=vehicles, chores=chores,
                            horizon=options.horizon, plan_end=plan.makespan,
                            takeoff=options.takeoff and prior is None,
                            grace=recorder is not None and bus is not None)
        self.outcome = Outcome(scenario, plan, recorder, log, clock, self.phases, targets, vehicles, run_extra)

    def _status_tick(self, on_status: Callable[[Fleet], None] | None) -> None:
        """Every status period: the run-state file (when kept) and the caller's hook."""
        if self.state_writer is not None:
            self.state_writer.tick()
        if on_status is not None:
            on_status(self)

    # -- the run -------------------------------------------------------------------------------
    def run(self) -> dict:
        """Every phase; returns the `swarm run --json` object (without the recorder's mcap fields filled
        when there is no recorder)."""
        self.loop.fly()
        return self.outcome.result()

    def close(self) -> None:
        self.placer.close()
        self.status.close()
        if self.operator is not None:
            self.operator.close()
        if self.bridge is not None:
            self.bridge.close()
        self.io.close()

    # -- what callers read -----------------------------------------------------------------------
    @property
    def state(self) -> RunState:
        return self.run_status.state

    @property
    def stop_requested(self) -> bool:
        return self.run_status.stop_requested

    @stop_requested.setter
    def stop_requested(self, value: bool) -> None:
        self.run_status.stop_requested = value

    @property
    def done(self) -> dict[int, dict]:
        """target -> its target_done event fields."""
        return self.targets.done

    @property
    def deadlines(self) -> dict[int, float]:
        return self.targets.deadlines

    @property
    def timeline(self) -> dict[str, float]:
        """phase -> wall seconds since the runtime was created (groundstation.fleet.state.Phase)."""
        return self.phases.marks

    def mission_time(self) -> float:
        return self.clock.now()

    def snapshot(self) -> dict:
        """The FleetStatus fields of the run now (what the live view renders)."""
        return self.status.snapshot()

