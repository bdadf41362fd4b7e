"""Mission operations while flying, per vehicle: the pending upload of a changed schedule, and the
re-download of a mission that changed on the vehicle (an agent took over or gave away work).

Why one owner for them: a vehicle's MissionClient runs one transfer at a time, an upload must never
start in the middle of a hold (it would restart the hold), and a failed transfer is retried after a
pause; whoever wants a vehicle's mission changed or read again asks here and need not know that.
Each vehicle's missions are encoded for its autopilot (its link's family: carrier, home item, the
holds it keeps) and a sidecar-carrier vehicle's Sidecar is replaced with the mission it belongs to.
An agent that changes its PX4 mission (a handover) publishes the new mission's Sidecar (`take_sidecar`):
kept, and used for the read-back whose identity it carries, so the vehicle is tracked along its new
mission whichever of the two (read-back or sidecar) arrives first. An upload that failed once its last
item was out is read back at once: the whole new mission there means only the final ACK was lost
(readback_verdict), so it counts as uploaded and is not sent again.

    ops = MissionOps(vehicles, scenario, origin, log, clock, wall)
    ops.replace(uav, schedule)     # upload it once the vehicle is not holding at a target
    ops.reread(uav)                # its mission changed on board: stop trusting seqs, download it
    ops.take_sidecar(uav, json)    # an agent's Sidecar of the mission it uploaded
    ops.poll()                     # every loop turn: start / finish transfers
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import TYPE_CHECKING, Any, Callable

from swarmlink.mavlink.autopilots import SIDECAR
from swarmlink.mavlink.autopilots.holding import readback_verdict
from swarmlink.mavlink.carriers import MissionFormatError, Sidecar, mission_identity
from swarmlink.mavlink.slackmeta import MissionSchedule, decode, encode_with_sidecar, flavor_for, renumber, round_hold

if TYPE_CHECKING:
    from groundstation.fleet.state import MissionClock, RunLog, Vehicles
    from groundstation.scenario import Scenario

RETRY_AFTER = 0.5          # wall s before a failed transfer is tried again
HEARD_KEEP = 4             # agents' sidecars remembered per vehicle (a read-back may lag them)


class OpKind(StrEnum):
    UPLOAD = "upload"
    DOWNLOAD = "download"
    CHECK = "check"          # the read-back after an upload that failed once its last item was out


@dataclass
class _Transfers:
    """One vehicle's transfer bookkeeping."""
    pending: MissionSchedule | None = None    # waiting to be uploaded (after its current hold)
    op: Any = None                            # the running MissionClient operation
    kind: OpKind | None = None
    items: list = field(default_factory=list)  # what the running upload sends
    next_try: float = 0.0
    want_download: bool = False
    sidecar: Sidecar | None = None            # the metadata of the running upload
    sent: MissionSchedule | None = None       # the schedule the running upload (or its check) carries
    failed: Any = None                        # CHECK: the upload's failed Result


class MissionOps:
    def __init__(self, vehicles: Vehicles, scenario: Scenario, origin: tuple[float, float, float], log: RunLog,
                 clock: MissionClock, wall: Callable[[], float], sidecars: dict[int, Sidecar | None] | None = None):
        self.vehicles, self.scenario, self.origin, self.log, self.clock, self.wall = \
            vehicles, scenario, origin, log, clock, wall
        self.sidecars = sidecars if sidecars is not None else {}
        self._of = {u: _Transfers() for u in vehicles}
        self._heard: dict[int, list[Sidecar]] = {}    # the agents' sidecars, newest first

    def _flavor(self, uav: int):
        return flavor_for(self.vehicles[uav].link.autopilot)

    def replace(self, uav: int, schedule: MissionSchedule) -> None:
        """Fly `schedule` from now on (holds as its autopilot keeps them, renumbered for this vehicle;
        uploaded by poll())."""
        flavor = self._flavor(uav)
        schedule = replace(schedule, visits=tuple(replace(v, hold=round_hold(flavor, v.hold)) for v in schedule.visits))
        self._of[uav].pending = renumber(schedule, self.origin, flavor)

    def decode(self, uav: int, items: list) -> MissionSchedule:
        """A mission of this vehicle back to its schedule (MissionFormatError, a ValueError, if it cannot)."""
        flavor = self._flavor(uav)
        return decode(items, self.origin, flavor, self._sidecar_for(uav, items, flavor) if flavor.carrier == SIDECAR
                      else self.sidecars.get(uav))

    def _sidecar_for(self, uav: int, items: list, flavor) -> Sidecar | None:
        """The Sidecar of exactly this mission: ours, else one an agent published (then it becomes ours)."""
        ident = mission_identity(items, home_item=flavor.home_item)
        ours = self.sidecars.get(uav)
        if ours is not None and ours.identity.matches(ident):
            return ours
        for sc in self._heard.get(uav, ()):
            if sc.identity.matches(ident):
                self.sidecars[uav] = sc
                return sc
        return ours

    def take_sidecar(self, uav: int, text: str) -> bool:
        """An agent's Sidecar of the mission it uploaded (MissionSidecar); False when refused. When it
        belongs to the mission last read back, the vehicle is tracked along that mission at once."""
        v = self.vehicles.get(uav)
        if v is None or uav not in self._of or v.link.autopilot.carrier != SIDECAR:
            return False
        try:
            sc = Sidecar.from_json(text)
        except MissionFormatError as e:
            self.log.say(f"UAV {uav}: its agent's mission sidecar refused: {e}", "warning")
            return False
        self._heard[uav] = [sc] + [s for s in self._heard.get(uav, []) if s.identity != sc.identity][:HEARD_KEEP - 1]
        t = self._of[uav]
        if t.op is None and not t.want_download and v.items and v.tracker.schedule is None:
            try:
                v.tracker.set_schedule(self.decode(uav, v.items))
            except ValueError:
                pass                                   # another mission's: kept for the read-back it belongs to
        return True

    def heard_sidecars(self, uav: int) -> list[Sidecar]:
        """The sidecars agents published of this vehicle's missions, newest first (a run-state keeps them)."""
        return list(self._heard.get(uav, ()))

    def pending(self, uav: int) -> MissionSchedule | None:
        """The schedule waiting to be uploaded, if any (what the vehicle will fly)."""
        return self._of[uav].pending

    def busy(self, uav: int) -> bool:
        """A transfer is running (the vehicle's mission count may be in flux)."""
        return self._of[uav].op is not None

    def reread(self, uav: int) -> None:
        """Its mission changed on the vehicle: seqs mean nothing until it is downloaded again."""
        if uav in self._of:
            self.vehicles[uav].tracker.stale()
            self._of[uav].want_download = True

    def wants_download(self, uav: int) -> bool:
        return self._of[uav].want_download

    def poll(self) -> None:
        """Finish what ended, then start what is due: pending uploads (never during a hold) and downloads."""
        now = self.wall()
        for v in self.vehicles.alive():
            t = self._of[v.uav]
            if t.op is not None:
                if t.op.done:
                    self._finished(v, t, now)
                continue
            if now < t.next_try:
                continue
            tr = v.tracker
            holding = tr.current_target is not None and tr.current_target in tr.started
            if t.pending is not None and not holding:
                ap = v.link.autopilot
                t.items, t.sidecar = encode_with_sidecar(t.pending, self.origin, flavor_for(ap), ap.storage)
                t.op, t.kind, t.sent = v.link.mission.upload(t.items), OpKind.UPLOAD, t.pending
                tr.stale()
            elif t.want_download:
                t.want_download = False
                t.op, t.kind = v.link.mission.download(), OpKind.DOWNLOAD

    def _finished(self, v, t: _Transfers, now: float) -> None:
        op, kind, t.op = t.op, t.kind, None
        if kind is OpKind.DOWNLOAD and op.result.ok:
            self._track_read_back(v, op.items)
        elif kind is OpKind.UPLOAD and op.result.ok:
            self._uploaded(v, t)
        elif kind is OpKind.UPLOAD and op.result.after_last:
            # the vehicle may hold the whole mission (only the final ACK lost): its read-back decides,
            # at once (nothing else may run on this vehicle's client meanwhile), not a second upload
            t.failed, t.op, t.kind = op.result, v.link.mission.download(), OpKind.CHECK
        elif kind is OpKind.CHECK:
            failed, t.failed = t.failed, None
            if op.result.ok:
                ap = v.link.autopilot
                h, stored = readback_verdict(failed, t.items, op.items, ap.storage)
                if stored:
                    self.log.say(f"UAV {v.uav}: {failed.message}; it holds {h.describe()}: verified by the read-back")
                    self._uploaded(v, t, confirmed=True)
                    return
                self.log.say(f"UAV {v.uav}: re-plan upload failed ({failed.message}); it holds {h.describe()}: "
                             "uploading again", "warning")
                self._track_read_back(v, op.items)
            else:
                t.want_download = True
            t.next_try = now + RETRY_AFTER
        else:
            t.next_try = now + RETRY_AFTER
            # a failed upload may have left a partial mission (ArduPilot writes items as they arrive):
            # read it back when no upload can run (during a hold), so the vehicle is tracked along
            # what it really flies until the pending schedule replaces it
            t.want_download = True

    def _track_read_back(self, v, items: list) -> None:
        v.items = list(items)
        try:
            v.tracker.set_schedule(self.decode(v.uav, v.items))
        except ValueError:
            v.tracker.set_schedule(None)

    def _uploaded(self, v, t: _Transfers, confirmed: bool = False) -> None:
        """The upload of `t.sent` is on the vehicle (acknowledged, or `confirmed` by its read-back)."""
        ap = v.link.autopilot
        v.items = ap.storage.expected_download(t.items)
        if t.pending is t.sent:                # a schedule replaced meanwhile is still to be uploaded
            t.pending = None
        t.sent = None
        if ap.carrier == SIDECAR:
            self.sidecars[v.uav] = t.sidecar
        v.tracker.set_schedule(self.decode(v.uav, v.items))
        self.log.event("mission_uploaded", time=self.clock.now(), uav=v.uav, items=len(v.items),
                       **({"confirmed_by": "readback"} if confirmed else {}))
