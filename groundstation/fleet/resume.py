"""Re-attach to a swarm in flight: the first phase of `swarm run --resume`, in place of connect ->
upload -> verify (groundstation.fleet.prepare) and take-off -> start (groundstation.fleet.launch).

The vehicles are the truth: each one's mission is downloaded and decoded (its slack metadata from the
carrier in the mission, or a PX4 vehicle's from the sidecars the dead ground station kept or its
agent published), and must be one of this run's - every visit a target of the run, at the target's
position with its deadline - else the run cannot go on (FleetError: exit 3), as flying a mission
the run did not make would be a guess. How far each vehicle got comes from its MISSION_CURRENT and
MISSION_ITEM_REACHED afterwards (groundstation.fleet.progress), who owns which target after handovers
from the agents' Claims (groundstation.fleet.custody). What only the ground station knew comes from
its run-state file (groundstation.fleet.runstate): the clocks at mission time 0, the targets done and
added, epochs, lost vehicles, the collaboration rounds so far, its last look's mission time. A target
done while no ground station ran is reported when its vehicle is first found past it (`done_unseen`):
at that time, an upper bound, and late only if its deadline came before the dead run's last look.

    quiet --heard--> reading --matches the run--> ready       (a vehicle the run had lost: ready at once)

    prior = Prior(doc)                            # the run-state document
    carry_over(prior, targets, vehicles, log, missions, clock)   # done, added, lost, clocks, sidecars
    Reattach(...) / Rejoin(...)                   # RunLoop's preparation / launch on a resumed run
"""
from __future__ import annotations

import logging
import math
from enum import StrEnum
from typing import TYPE_CHECKING, Any, Callable

from groundstation.fleet.errors import FleetError, check_move
from groundstation.fleet.state import LinkState, Phase, RunState
from swarmlink.mavlink.autopilots import SIDECAR
from swarmlink.mavlink.carriers import MissionFormatError, Sidecar

if TYPE_CHECKING:
    from groundstation.fleet.missionops import MissionOps
    from groundstation.fleet.options import FleetOptions
    from groundstation.fleet.planpub import PlanPublisher
    from groundstation.fleet.state import MissionClock, RunLog, RunStatus, Targets, Timeline, Vehicles

log = logging.getLogger("groundstation.fleet")
ATTEMPTS = 3               # downloads tried per vehicle
POSITION_TOLERANCE = 0.5   # m between a mission's target waypoint and the run's target (1e-7 deg is 1 cm)
DEADLINE_TOLERANCE = 0.01  # s (the carriers keep deadlines to the millisecond)


class Prior:
    """The run-state document of the run being resumed, read defensively (a hand-edited or damaged
    file is a FleetError naming the key, never a traceback)."""

    def __init__(self, doc: dict, path: Any = None):
        self.doc, self.path = doc, path
        try:
            clock = doc["clock"]
            self.start_sim = float(clock["start_sim"])
            self.start_by_uav = {int(u): (None if s is None else float(s)) for u, s in clock["by_uav"].items()}
            self.done = [dict(f) for f in doc.get("done", [])]
            self.added = [(int(a["target"]), tuple(float(x) for x in a["position"]), float(a["deadline"]))
                          for a in doc.get("added", [])]
            self.epochs = {int(t): int(e) for t, e in doc.get("epochs", {}).items()}
            self.next_id = int(doc.get("next_id", 1))
            self.lost = {int(u) for u in doc.get("lost", [])}
            self.written_off = {int(u) for u in doc.get("written_off", [])}
            self.sidecars = {int(u): [str(s) for s in cars] for u, cars in doc.get("sidecars", {}).items()}
            collab = doc.get("collab_rounds", {})
            self.collab = [dict(e) for e in collab.get("requests", []) + collab.get("granted", [])]
            self.recordings = [str(p) for p in doc.get("recordings", [])]
            self.mission_time = float(doc.get("mission_time", 0.0))   # the dead run's last look (a lower bound)
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise FleetError(f"the run-state file {path} is damaged ({type(e).__name__}: {e})") from None

    @property
    def mcap(self) -> str:
        """The recording the resumed run continues (its last)."""
        return self.recordings[-1] if self.recordings else ""


def carry_over(prior: Prior, targets: Targets, vehicles: Vehicles, log_: RunLog, missions: MissionOps,
               clock: MissionClock | None = None) -> None:
    """What the dead ground station knew, into this run: its added targets, epochs, the targets done
    (recorded again, so this recording's summary covers the whole mission), its collaboration rounds,
    the vehicles it had lost, the clocks at mission time 0 (what is logged while re-attaching has its
    mission time) and the PX4 sidecars it knew."""
    if clock is not None:
        clock.start_sim = prior.start_sim
    for tid, pos, dl in prior.added:
        targets.add(tid, pos, dl)
    targets.next_id = max(targets.next_id, prior.next_id)
    for t, e in prior.epochs.items():
        targets.epochs[t] = max(targets.epochs.get(t, 0), e)
    for f in prior.done:
        if f.get("target") in targets.deadlines and targets.record_done(f):
            log_.event("target_done", **f)
            v = vehicles.get(f.get("uav"))
            if v is not None:
                v.tracker.done.add(f["target"])
    for ev in prior.collab:
        kind = ev.pop("kind", None)
        if kind in ("collab_request", "collab_granted"):
            try:
                log_.event(kind, **ev)
            except ValueError as e:            # EventError: a damaged entry is dropped, the run goes on
                log.warning("run-state: %s entry dropped: %s", kind, e)
    for v in vehicles.values():
        v.start_sim = prior.start_by_uav.get(v.uav)
        v.lost = v.uav in prior.lost
        v.written_off = v.uav in prior.written_off
        kept = prior.sidecars.get(v.uav, [])
        if not kept or v.link.autopilot.carrier != SIDECAR:
            continue
        for text in reversed(kept):           # the ground station's own last: tried first
            missions.take_sidecar(v.uav, text)
        try:
            missions.sidecars[v.uav] = Sidecar.from_json(kept[0])
        except MissionFormatError:
            pass
    where = f" from {prior.mcap}" if prior.mcap else ""
    log_.say(f"resumed{where}: {len(targets.done)} targets done before, vehicles lost {sorted(prior.lost)}")


class Stage(StrEnum):
    QUIET = "quiet"          # not heard yet
    READING = "reading"      # its mission is being downloaded
    SIDECAR = "sidecar"      # read, a sidecar-carrier mission nobody here has the sidecar of: its agent is asked
    READY = "ready"          # its mission is one of this run's


STAGE_NEXT: dict[Stage, frozenset[Stage]] = {
    Stage.QUIET: frozenset({Stage.READING, Stage.READY}),
    Stage.READING: frozenset({Stage.READING, Stage.SIDECAR, Stage.READY}),
    Stage.SIDECAR: frozenset({Stage.READY}),
    Stage.READY: frozenset(),
}
SIDECAR_WAIT = 10.0        # wall s an agent has to answer with the sidecar of the mission it changed
ASK_EVERY = 2.0            # wall s between two asks (the plan, which an agent answers: vehicle_agent.agent)


class Reattach:
    """Preparation's place on a resumed run (the same begin / advance / timeout the run loop calls)."""

    def __init__(self, vehicles: Vehicles, targets: Targets, missions: MissionOps, log: RunLog,
                 timeline: Timeline, options: FleetOptions, wall: Callable[[], float], since: float = 0.0,
                 ask: Callable[[], None] | None = None):
        """since: the mission time of the dead run's last look (what it had not seen done was done later).
        ask(): asks the agents for their missions' sidecars (the plan publication: an agent answers a plan
        that does not carry the sidecar of the mission it flies with that sidecar); None: nobody to ask."""
        self.vehicles, self.targets, self.missions, self.log, self.timeline, self.wall = \
            vehicles, targets, missions, log, timeline, wall
        self.since, self.ask = since, ask
        self.waiting: dict[int, tuple[list, float, str]] = {}   # uav -> (its items, since when, why undecodable)
        self._asked = -1e9
        self.connect_timeout, self.window = options.connect_timeout, options.window
        self.stage = {u: Stage.QUIET for u in vehicles}
        self.ops: dict[int, Any] = {}
        self.placing: dict[int, Any] = {}     # uav -> its decoded mission, waiting for a MISSION_CURRENT
        self.attempts = {u: 0 for u in vehicles}
        self.timeout = options.connect_timeout + 60 + 0.4 * len(vehicles)
        self.t0 = wall()

    def begin(self) -> None:
        self.t0 = self.wall()
        for u, v in self.vehicles.items():
            if v.lost:                       # lost before the crash: LinkWatch notices if it comes back
                self._move(u, Stage.READY)

    def _move(self, u: int, to: Stage) -> None:
        self.stage[u] = check_move(STAGE_NEXT, f"UAV {u} re-attach", self.stage[u], to)

    def advance(self) -> bool:
        """One look at every vehicle; True when every mission was read and found to be this run's."""
        for u, s in self.stage.items():
            v = self.vehicles[u]
            if s is Stage.QUIET and v.link.heard and len(self.ops) < self.window:
                other = v.link.family_mismatch()
                if other:
                    raise FleetError(f"UAV {u}: {other}; set `autopilot` on its [[uav_type]]")
                self.log.event("link", time=self.log.clock.now(), uav=u, state=LinkState.UP.value)
                self._read(u)
        quiet = [u for u, s in self.stage.items() if s is Stage.QUIET]
        if not quiet and not self.timeline.has(Phase.CONNECTED):
            self.timeline.mark(Phase.CONNECTED)
        elif quiet and self.wall() - self.t0 > self.connect_timeout:
            names = ", ".join(f"{u} ({self.vehicles[u].link.address})" for u in quiet[:8])
            raise FleetError(f"no heartbeat within {self.connect_timeout:g} s from UAV {names}: "
                             "the swarm to resume is not there")
        for u, op in list(self.ops.items()):
            if op.done:
                del self.ops[u]
                self._finished(u, op)
        for u in list(self.waiting):
            self._sidecar_came(u)
        for u in list(self.placing):
            self._place(u)
        done = all(s is Stage.READY for s in self.stage.values())
        if done and not self.timeline.has(Phase.VERIFIED):
            self.timeline.mark(Phase.VERIFIED)
            read = sum(1 for v in self.vehicles.values() if not v.lost)
            self.log.say(f"re-attached: {read} missions read back, each the run's, {self.wall() - self.t0:.1f} s "
                         "after the first look")
        return done

    def _read(self, u: int) -> None:
        self.attempts[u] += 1
        self._move(u, Stage.READING)
        self.ops[u] = self.vehicles[u].link.mission.download()

    def _finished(self, u: int, op) -> None:
        v = self.vehicles[u]
        if not op.result.ok:
            if self.attempts[u] >= ATTEMPTS:
                raise FleetError(f"mission download from UAV {u} failed: {op.result.message}")
            self._read(u)
            return
        items = list(op.items)
        try:
            schedule = self.missions.decode(u, items)
        except ValueError as e:
            if v.link.autopilot.carrier != SIDECAR or self.ask is None:
                raise FleetError(f"UAV {u}: its mission ({len(items)} items) is not one this run uploaded: "
                                 f"{e}") from None
            # an agent changed it while no ground station ran: its sidecar is with that agent only
            self._move(u, Stage.SIDECAR)
            self.waiting[u] = (items, self.wall(), str(e))
            self._ask()
            return
        self._take(u, items, schedule)

    def _ask(self) -> None:
        if self.wall() - self._asked >= ASK_EVERY:
            self._asked = self.wall()
            self.ask()

    def _sidecar_came(self, u: int) -> None:
        """A mission waiting for its sidecar: decoded once the agent's answer came (MissionOps.take_sidecar),
        asked again meanwhile, an error once SIDECAR_WAIT passed."""
        items, since, why = self.waiting[u]
        try:
            schedule = self.missions.decode(u, items)
        except ValueError:
            if self.wall() - since > SIDECAR_WAIT:
                raise FleetError(f"UAV {u}: its mission ({len(items)} items) is not one this run uploaded: {why}; "
                                 f"its agent sent no sidecar of it within {SIDECAR_WAIT:g} s") from None
            self._ask()
            return
        del self.waiting[u]
        self.log.say(f"UAV {u}: its mission was changed by its agent while no ground station ran: decoded with "
                     "the sidecar the agent sent")
        self._take(u, items, schedule)

    def _take(self, u: int, items: list, schedule) -> None:
        """A mission decoded: it must be the run's, then the vehicle is placed along it."""
        v = self.vehicles[u]
        bad = self.mismatch(schedule)
        if bad:
            raise FleetError(f"UAV {u}: its mission is not one this run uploaded: {bad}")
        v.items = items
        for vis in schedule.visits:
            self.targets.epochs[vis.target] = max(self.targets.epochs.get(vis.target, 0), vis.meta.version)
        self.placing[u] = schedule          # tracked once a MISSION_CURRENT says where the vehicle is
        self._place(u)

    def _place(self, u: int) -> None:
        """The vehicle tracked along its mission, once its MISSION_CURRENT is known (the tracker keeps the
        seq while it has no schedule): what lies behind it is reported first, in bounded time."""
        v = self.vehicles[u]
        if v.tracker.seq < 0:
            return
        v.tracker.set_schedule(self.placing.pop(u))
        self._done_unseen(v)
        self._move(u, Stage.READY)

    def _done_unseen(self, v) -> None:
        """Targets the vehicle has left behind (its MISSION_CURRENT is past them) that the dead run did
        not see done: done while no ground station ran, at a time between its last look and now. Late
        only if the deadline was before that last look; between the two nobody knows (counted on time,
        as a restarted agent counts work it finds done, and said in a warning)."""
        now = v.mission_time()
        if now is None:
            return
        unknown = []
        for f in done_unseen(v.tracker, v.tracker.seq, self.since, now, self.targets.deadlines):
            if self.targets.record_done(f):
                v.tracker.done.add(f["target"])
                self.log.event("target_done", **f)
                if self.since < f["deadline"] < now:
                    unknown.append(f["target"])
        if unknown:
            self.log.say(f"UAV {v.uav}: targets {unknown} were done while no ground station ran, between "
                         f"{self.since:.1f} s and {now:.1f} s: whether before their deadlines is unknown "
                         "(counted on time)", "warning")

    def mismatch(self, schedule) -> str:
        """Why `schedule` is not a mission of this run ("" when it is)."""
        tg = self.targets
        for vis in schedule.visits:
            t = vis.target
            if t not in tg.deadlines:
                return f"target {t} is not one of the run's"
            if math.dist(vis.position, tg.positions[t]) > POSITION_TOLERANCE:
                return (f"target {t} at {[round(x, 1) for x in vis.position]}, the run's is at "
                        f"{[round(float(x), 1) for x in tg.positions[t]]}")
            if abs(vis.meta.deadline - tg.deadlines[t]) > DEADLINE_TOLERANCE:
                return f"target {t} has deadline {vis.meta.deadline:g} s, the run's is {tg.deadlines[t]:g} s"
        return ""


def done_unseen(tracker, seq: int, since: float, now: float, deadlines: dict[int, float]) -> list[dict]:
    """target_done fields of the visits behind MISSION_CURRENT `seq` its tracker has not seen done:
    time `now` (the upper bound), late only when the deadline was before `since` (the lower bound)."""
    out = []
    for vis in (tracker.schedule.visits if tracker.schedule is not None else ()):
        if vis.target in tracker.done or seq <= vis.waypoint_seq:
            continue
        dl = deadlines.get(vis.target, vis.meta.deadline)
        out.append({"time": now, "uav": tracker.uav, "target": vis.target, "deadline": dl, "late": bool(dl < since),
                    "owner": tracker.owner.get(vis.target)})
    return out


class Rejoin:
    """Launch's place on a resumed run: nothing to take off or start; mission time goes on from the
    vehicles' own clocks (their time 0 as the dead ground station recorded it)."""

    def __init__(self, prior: Prior, run: RunStatus, clock: MissionClock, timeline: Timeline,
                 plan_pub: PlanPublisher):
        self.prior, self.run, self.clock, self.timeline, self.plan_pub = prior, run, clock, timeline, plan_pub

    def take_off(self) -> None:
        """Already in the air."""

    def start(self) -> None:
        self.clock.start_sim = self.prior.start_sim
        self.run.move(RunState.FLYING)
        self.timeline.mark(Phase.STARTED)
        self.plan_pub.publish()             # an agent restarted meanwhile gets its mission's context again
        self.clock.now()
