"""Take-off and mission start, all vehicles at once, each the way its autopilot does it.

take_off(): each vehicle's take-off steps from the autopilot seam (swarmlink.mavlink.autopilots):
stock ArduCopter GUIDED, arm, MAV_CMD_NAV_TAKEOFF (it cannot arm in AUTO with AUTO_OPTIONS 0); PX4
arm, MAV_CMD_NAV_TAKEOFF (AUTO.TAKEOFF, an AMSL altitude). A vehicle already up there - a real one the
operator launched - is left alone. The plan goes on the bus once all are off the ground (the agents
read their missions while the vehicles climb); it returns once all are at altitude.
start(): each vehicle's mission start (ArduCopter AUTO, PX4 MAV_CMD_MISSION_START) on every vehicle
together; that instant is mission time 0 (MissionClock.start), and the plan is published again with it.

Each vehicle's steps run in order (a Command through its CommandClient, a Wait on its telemetry),
every vehicle in parallel; a refused command is fatal (FleetError), as a run with a vehicle that will
not fly cannot keep its plan.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

from groundstation.fleet.errors import FleetError
from groundstation.fleet.state import Phase, RunState
from swarmlink.mavlink.autopilots import Command, Step, Wait
from swarmlink.mavlink.command_client import TIMEOUT
from swarmlink.mavlink.items import mavlink as M

if TYPE_CHECKING:
    from groundstation.fleet.link import FleetIO, VehicleLink
    from groundstation.fleet.loop import Pump
    from groundstation.fleet.planpub import PlanPublisher
    from groundstation.fleet.state import MissionClock, RunStatus, Timeline, Vehicles
    from groundstation.scenario import Scenario

CLIMB_RATE = 2.5           # m/s the time allowance of the climb assumes
SETTLED = 0.2             # m/s: a climb slower than this is over (the start altitude is held)
# commands sent again (as a new command) when all their re-sends went unanswered while the vehicle is
# still heard: a mode change and arming are harmless to repeat (a repeated NAV_TAKEOFF is refused in
# flight, so it is not); at x20 with 50 agents reading their missions at once, a link's answers came
# 4 s late and a mission start gave up on live vehicles
AGAIN = frozenset({M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_COMPONENT_ARM_DISARM})
AGAIN_ROUNDS = 3
HEARD_WITHIN = 5.0         # wall s: a vehicle whose heartbeat came this recently is still heard


def holds(link: VehicleLink, wait: Wait) -> bool:
    """True once the vehicle's telemetry shows what a Wait step waits for."""
    if wait.condition == "armed":
        return link.armed
    if wait.condition == "airborne":
        return link.altitude > 1.0
    if wait.condition == "altitude":
        return link.altitude >= wait.value - 1.0
    if wait.condition == "mode":
        return link.custom_mode == int(wait.value)
    raise ValueError(f"unknown wait condition {wait.condition!r}")


def heard(link: VehicleLink) -> bool:
    """Its heartbeat came within HEARD_WITHIN wall s."""
    return link.last_hb_wall is not None and link.wall() - link.last_hb_wall < HEARD_WITHIN


class Launch:
    def __init__(self, scenario: Scenario, vehicles: Vehicles, io: FleetIO, pump: Pump, run: RunStatus,
                 clock: MissionClock, timeline: Timeline, plan_pub: PlanPublisher, speed: float):
        self.vehicles, self.io, self.pump, self.run, self.clock = vehicles, io, pump, run, clock
        self.timeline, self.plan_pub, self.speed = timeline, plan_pub, speed
        self.alt = {u.id: u.start[2] for u in scenario.uavs}
        self.ground = scenario.mission.origin.alt       # home AMSL until a vehicle reports its own

    def take_off(self) -> None:
        """Each autopilot's take-off to the start altitude: all vehicles at once; wait until all are up."""
        self.run.move(RunState.TAKING_OFF)
        alt = self.alt
        steps = {}
        for v in self.vehicles.values():
            if v.link.armed and v.link.altitude > alt[v.uav] - 1.0:
                continue                     # already flying (a real vehicle the operator launched)
            home = v.link.home_amsl if v.link.home_amsl is not None else self.ground
            steps[v.uav] = v.link.autopilot.takeoff_steps(alt[v.uav], home)
        self._steps(steps, "arm and take-off", 30 + 0.05 * len(steps))
        self.timeline.mark(Phase.TAKE_OFF_ACCEPTED)
        climb = max(alt.values()) / CLIMB_RATE + 10
        self.pump.until(lambda: all(v.link.armed and v.link.altitude > 1.0 for v in self.vehicles.values()),
                        climb / self.speed + 30, "waiting for every vehicle to leave the ground")
        self.timeline.mark(Phase.FLYING)
        self.plan_pub.publish()              # the agents read their missions while the vehicles climb
        # at its altitude and no longer climbing: the plan has every UAV leave its start at mission time 0,
        # and the last climber still 0.3 m short would start its mission up to ~0.6 s late
        self.pump.until(lambda: all(v.link.altitude >= alt[v.uav] - 0.3 and abs(v.link.climb) < SETTLED
                                    for v in self.vehicles.values()),
                        climb / self.speed + 30, "waiting for every vehicle to reach its start altitude")

    def start(self) -> None:
        """Every vehicle's mission start together: mission time 0. The plan goes on the bus with that instant."""
        self.clock.start(self.io.sim_now())
        steps = {v.uav: v.link.autopilot.mission_start_steps() for v in self.vehicles.values()}
        self._steps(steps, "mission start", 30 + 0.05 * len(steps))
        self.run.move(RunState.FLYING)
        self.timeline.mark(Phase.STARTED)
        self.plan_pub.publish()

    def _steps(self, per_vehicle: dict[int, tuple[Step, ...]], what: str, timeout: float) -> None:
        """Run each vehicle's steps in order, all vehicles at once; raise if a command is refused."""
        queues = {u: list(steps) for u, steps in per_vehicle.items()}
        ops: dict[int, Any] = {}
        sent: dict[int, Command] = {}
        again = {u: 0 for u in per_vehicle}
        failed: list[str] = []

        def advance() -> bool:
            for u, q in queues.items():
                link = self.vehicles[u].link
                op = ops.get(u)
                if op is not None and op.done:
                    if op.result.ok:
                        ops.pop(u)
                    elif op.result.status == TIMEOUT and sent[u].command in AGAIN and again[u] < AGAIN_ROUNDS \
                            and heard(link):
                        again[u] += 1
                        ops.pop(u)
                        q.insert(0, sent[u])          # the same step again, as a new command
                    else:
                        failed.append(f"UAV {u} ({link.autopilot.name}): {op.result.message}")
                        q.clear()
                        ops.pop(u)
                while u not in ops and q:
                    step = q[0]
                    if isinstance(step, Command):
                        q.pop(0)
                        sent[u] = step
                        ops[u] = link.commands.send_long(step.command, step.params)
                    elif holds(link, step):
                        q.pop(0)
                    else:
                        break
            return not ops and all(not q for q in queues.values())
        self.pump.until(advance, timeout, what)
        if failed:
            raise FleetError(f"{what} refused: " + "; ".join(failed[:5]))
