"""The fleet's first phase, per vehicle and all at once: heard -> mission uploaded -> verified by download.

Why a pipeline and not three fleet-wide phases: a vehicle whose heartbeat came first need not wait for
the slowest one (heartbeats are 1 Hz, so the last arrives up to a second after the first), nor for
every other upload before its verification starts; the links stay busy and the fleet is ready about
when its last vehicle is heard plus one vehicle's transfers. At most `window` transfers are in flight
(a 250-vehicle burst on two cores would starve the loops into protocol timeouts). An upload is tried
three times; a failed or differing read-back is fatal (the operator must know).

Each mission is built for its vehicle's autopilot (fleet_missions: ArduCopter keeps the slack metadata
in DO_SEND_SCRIPT_MESSAGE items and whole-second holds, PX4 gets a metadata Sidecar beside standard
items) and checked against what that autopilot stores before anything is uploaded (a mission it would
refuse, or one over its capacity, is reported before flying: ArduPilot writes items as they arrive, so
a refusal mid-upload leaves half a mission). The read-back is compared under the same autopilot's
storage rules (expected_download: frames 6 -> 3, centimetre altitude, its home as item 0) and strictly
everywhere else. A vehicle whose HEARTBEAT names another family than the scenario's is refused.

Each vehicle is a small state machine; STAGE_NEXT holds every move it may make, checked when it moves:

    quiet --heard--> queued --slot--> upload --ok--> verify --equal--> ready
                       ^                 |failed, vehicle heard: read back   ^
                       |                 v                                   | (its last attempt:
                       +--(retry)------ check ------------------------------+  FleetError instead)

    prep = Preparation(vehicles, missions, scenario, targets, log, timeline, options, wall)
    prep.begin(); pump.until(prep.advance, prep.timeout, "uploading missions")   # FleetError on failure

Pure bookkeeping over the vehicles' MissionClients: it only starts operations and reads their
results, the fleet's selector loop does the IO.
"""
from __future__ import annotations

import logging
from enum import StrEnum
from typing import TYPE_CHECKING, Any, Callable

from groundstation.fleet.errors import FleetError, check_move
from groundstation.fleet.state import LinkState, Phase
from groundstation.missionplan import build_mission_with_sidecar, refusals
from swarmlink.mavlink.autopilots import SIDECAR, Autopilot, by_name, readback_difference
from swarmlink.mavlink.autopilots.holding import readback_verdict
from swarmlink.mavlink.carriers import Sidecar
from swarmlink.mavlink.slackmeta import MissionSchedule, decode, encode_with_sidecar, flavor_for

if TYPE_CHECKING:
    from groundstation.fleet.options import FleetOptions
    from groundstation.fleet.state import RunLog, Targets, Timeline, Vehicles
    from groundstation.scenario import Scenario

log = logging.getLogger("groundstation.fleet")
ATTEMPTS = 3
HEARD = 3.0         # s: a vehicle heard this recently is read back after a failed upload


class Stage(StrEnum):
    QUIET = "quiet"          # not heard yet
    QUEUED = "queued"        # heard, waiting for a transfer slot
    UPLOAD = "upload"        # its mission is being uploaded
    VERIFY = "verify"        # uploaded; being read back
    CHECK = "check"          # an upload failed: reading back what the vehicle now holds
    READY = "ready"          # read back equal: verified


STAGE_NEXT: dict[Stage, frozenset[Stage]] = {
    Stage.QUIET: frozenset({Stage.QUEUED}),
    Stage.QUEUED: frozenset({Stage.UPLOAD}),
    Stage.UPLOAD: frozenset({Stage.VERIFY, Stage.QUEUED, Stage.CHECK}),
    Stage.CHECK: frozenset({Stage.QUEUED, Stage.READY}),    # READY: read back equal after a lost final ACK
    Stage.VERIFY: frozenset({Stage.READY}),
    Stage.READY: frozenset(),
}


def autopilots_of(scenario: Scenario) -> dict[int, Autopilot]:
    """{uav id: the autopilot family its UAV type names} (scenario `[[uav_type]] autopilot`)."""
    return {u.id: by_name(scenario.type_of(u.id).autopilot) for u in scenario.uavs}


def fleet_missions(scenario: Scenario, plan: Any, autopilots: dict[int, Autopilot], version: int = 0
                   ) -> tuple[dict[int, list], dict[int, Sidecar | None]]:
    """({uav: mission items}, {uav: its metadata Sidecar, None where the mission carries it}), each
    mission built for its vehicle's autopilot; FleetError if one would be refused or does not fit."""
    by_uav = {int(getattr(r.uav, "id", r.uav)): r for r in plan.routes}
    missions: dict[int, list] = {}
    sidecars: dict[int, Sidecar | None] = {}
    for u in scenario.uavs:
        ap = autopilots[u.id]
        flavor = flavor_for(ap)
        route = by_uav.get(u.id)
        if route is None:
            items, sc = encode_with_sidecar(MissionSchedule(start=u.start, visits=(), end=scenario.mission.end),
                                            scenario.mission.origin, flavor, ap.storage)
        else:
            items, sc = build_mission_with_sidecar(scenario, route, version=version, flavor=flavor,
                                                   storage=ap.storage)
        missions[u.id], sidecars[u.id] = items, (sc if ap.carrier == SIDECAR else None)
    bad = {}
    for u in scenario.uavs:
        bad.update(refusals({u.id: missions[u.id]}, autopilots[u.id].storage))
    if bad:
        raise FleetError("mission(s) the autopilot would refuse, not uploaded: "
                         + "; ".join(f"UAV {u}: {why}" for u, why in sorted(bad.items())[:5]))
    return missions, sidecars


class Preparation:
    def __init__(self, vehicles: Vehicles, missions: dict[int, list], scenario: Scenario, targets: Targets,
                 log: RunLog, timeline: Timeline, options: FleetOptions, wall: Callable[[], float],
                 sidecars: dict[int, Sidecar | None] | None = None):
        """sidecars: {uav: its mission's metadata Sidecar} where the autopilot stores no carrier (shared
        with MissionOps, which replaces them with the missions it uploads)."""
        self.vehicles, self.missions, self.scenario, self.targets = vehicles, missions, scenario, targets
        self.sidecars = sidecars if sidecars is not None else {}
        self.log, self.timeline, self.wall = log, timeline, wall
        self.connect_timeout, self.window = options.connect_timeout, options.window
        self.stage = {u: Stage.QUIET for u in vehicles}
        self.queue: list[int] = []
        self.ops: dict[int, Any] = {}
        self.attempts = {u: 0 for u in vehicles}
        self.failed: dict[int, Any] = {}         # the Result of an upload being checked (Stage.CHECK)
        self.timeout = options.connect_timeout + 60 + 0.4 * len(vehicles)
        self.t0 = wall()

    def begin(self) -> None:
        """The connect timeout counts from now."""
        self.t0 = self.wall()

    def _move(self, u: int, to: Stage) -> None:
        self.stage[u] = check_move(STAGE_NEXT, f"UAV {u} preparation", self.stage[u], to)

    def _count(self, stage: Stage) -> int:
        return sum(1 for s in self.stage.values() if s is stage)

    def advance(self) -> bool:
        """One look at every vehicle; True when all are verified."""
        for u, s in self.stage.items():
            if s is Stage.QUIET and self.vehicles[u].link.heard:
                other = self.vehicles[u].link.family_mismatch()
                if other:
                    raise FleetError(f"UAV {u}: {other}; set `autopilot` on its [[uav_type]]")
                self._move(u, Stage.QUEUED)
                self.queue.append(u)
                self.log.event("link", time=0.0, uav=u, state=LinkState.UP.value)
        if not self.timeline.has(Phase.CONNECTED):
            if not self._count(Stage.QUIET):
                self.timeline.mark(Phase.CONNECTED)
            elif self.wall() - self.t0 > self.connect_timeout:
                quiet = [u for u, s in self.stage.items() if s is Stage.QUIET]
                names = ", ".join(f"{u} ({self.vehicles[u].link.address})" for u in quiet[:8])
                raise FleetError(f"no heartbeat within {self.connect_timeout:g} s from UAV {names}")
        for u, op in list(self.ops.items()):
            if op.done:
                del self.ops[u]
                self._finished(u, op)
        while self.queue and len(self.ops) < self.window:
            u = self.queue.pop(0)
            self.attempts[u] += 1
            self._move(u, Stage.UPLOAD)
            self.ops[u] = self.vehicles[u].link.mission.upload(self.missions[u])
        if not self.timeline.has(Phase.UPLOADED) and all(s in (Stage.VERIFY, Stage.READY)
                                                         for s in self.stage.values()):
            self.timeline.mark(Phase.UPLOADED)
        done = all(s is Stage.READY for s in self.stage.values())
        if done:
            self.timeline.mark(Phase.VERIFIED)
        return done

    def _heard(self, u: int) -> bool:
        at = self.vehicles[u].link.mission.heard_at
        return at is not None and self.wall() - at < HEARD

    def _retry(self, u: int, why: str, held: str) -> None:
        """Upload again (whatever the vehicle holds is replaced), or, after the last attempt, stop the
        run saying what the vehicle holds: a half-written mission must never be flown unnoticed."""
        if self.attempts[u] >= ATTEMPTS:
            raise FleetError(f"mission upload to UAV {u} failed: {why}; the vehicle now holds {held}")
        self.log.say(f"UAV {u}: mission upload failed ({why}); it holds {held}: uploading again", "warning")
        self._move(u, Stage.QUEUED)
        self.queue.append(u)

    def _finished(self, u: int, op) -> None:
        v = self.vehicles[u]
        if self.stage[u] is Stage.UPLOAD:
            if op.result.ok:
                v.items = list(self.missions[u])
                self.log.event("mission_uploaded", time=0.0, uav=u, items=len(v.items))
                self._move(u, Stage.VERIFY)
                self.ops[u] = v.link.mission.download()      # keeps its slot: verified right away
            elif self._heard(u):
                self.failed[u] = op.result
                self._move(u, Stage.CHECK)
                self.ops[u] = v.link.mission.download()      # what did the failed upload leave there?
            else:
                self._retry(u, op.result.message, "an unknown mission (the vehicle is not heard)")
            return
        if self.stage[u] is Stage.CHECK:
            failed = self.failed.pop(u)
            h, stored = readback_verdict(failed, self.missions[u], op.items, v.link.autopilot.storage) \
                if op.result.ok else (None, False)
            if stored:
                # the read-back decides: ArduPilot answers a re-sent last item with ERROR when only the final
                # ACK was lost; the mission read back is the new one, so it is verified, not uploaded again
                v.items = list(self.missions[u])
                self.log.say(f"UAV {u}: {failed.message}; it holds {h.describe()}: verified by the read-back")
                self.log.event("mission_uploaded", time=0.0, uav=u, items=len(v.items), confirmed_by="readback")
                self._verify(u, op)
                return
            held = h.describe() if h is not None else f"an unknown mission (the read-back failed: {op.result.message})"
            self._retry(u, failed.message, held)
            return
        if not op.result.ok:
            raise FleetError(f"mission download from UAV {u} failed: {op.result.message}")
        self._verify(u, op)

    def _verify(self, u: int, op) -> None:
        """The read-back equals what the autopilot stores of the mission uploaded: the vehicle is ready."""
        v = self.vehicles[u]
        ap = v.link.autopilot
        diff = readback_difference(ap.storage.expected_download(v.items), list(op.items), skip_home=ap.home_item)
        if diff:
            raise FleetError(f"UAV {u}: the mission read back differs from what {ap.name} stores of the one "
                             f"uploaded: {diff}")
        v.items = list(op.items)             # as the vehicle keeps it (what later downloads compare with)
        v.tracker.set_schedule(decode(op.items, self.scenario.mission.origin, flavor_for(ap), self.sidecars.get(u)))
        for vis in v.tracker.schedule.visits:
            self.targets.epochs[vis.target] = max(self.targets.epochs.get(vis.target, 0), vis.meta.version)
        self._move(u, Stage.READY)

