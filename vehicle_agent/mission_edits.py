"""How a vehicle agent changes its autopilot's mission: one MAVLink transfer at a time.

The agent (vehicle_agent.agent) holds a MissionEdits and feeds it the FSM's mission actions
(InsertWork / RemoveWork). An edit re-encodes the coming visits with their slack metadata
(swarmlink.mavlink.slackmeta), uploads the whole mission, then points the autopilot at the item it
should fly now; how the upload of an awarded work ended goes back to the FSM (`on_inserted`). An
upload that failed once its last item was out is decided by a read-back (readback_verdict): a lost
final ACK is an edit made, not one to report failed.
Reads of the mission (at start, after a change it did not make) go through here too, so two
transfers never overlap. What the autopilot's mission is and where the vehicle is in it is the
MissionView both share: the agent's telemetry moves it along, an upload replaces it.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from typing import Any, Callable

from swarmlink.collab.values import InsertReason, InsertWork
from swarmlink.mavlink.mission_client import MissionClient, OpKind
from swarmlink.mavlink.autopilots import SIDECAR
from swarmlink.mavlink.autopilots.holding import readback_verdict
from swarmlink.mavlink.slackmeta import MissionSchedule, TargetMeta, decode, encode_with_sidecar, round_hold
from vehicle_agent import predict

__all__ = ["MissionView", "MissionEdits"]

log = logging.getLogger("vehicle_agent")


@dataclass
class MissionView:
    """The autopilot's mission as the agent knows it: its items and their decoded schedule (None:
    not read yet, or not slack-annotated), the autopilot flavor it was written for, the current
    item (MISSION_CURRENT seq, -1: not heard), its item count, and since when (mission s) the
    vehicle holds at the current target (None: not holding)."""
    items: list = field(default_factory=list)
    schedule: MissionSchedule | None = None
    flavor: Any = None
    storage: Any = None                   # its autopilot's MissionStorage (what a sidecar's identity is taken through)
    seq: int = -1
    total: int = -1
    hold_since: float | None = None


LATE_WAIT = 2.0   # s past a visit's planned start at which a wait still running is cut short


def overdue_wait(view: MissionView, now: float) -> int | None:
    """The target waypoint to move on to when the vehicle still waits for a ready time that has passed.

    A wait travels as a NAV_DELAY of the planned seconds (start - arrival), relative to when the vehicle
    gets there; a vehicle that arrived late would wait longer than the ready time asks. Past the planned
    start by LATE_WAIT (more than any undisturbed delay ends after it), the wait is ended: None otherwise."""
    s = view.schedule
    cur = s.at_seq(view.seq) if s is not None else None
    if cur is None or cur.wait_seq < 0 or view.seq != cur.wait_seq or now < cur.meta.start + LATE_WAIT:
        return None
    return cur.waypoint_seq


class MissionEdits:
    """client: the agent's MissionClient (the agent feeds it MAVLink); profile(): the UAV's profile;
    progress(now): where the vehicle is (predict.Progress); now(): mission time (None: unknown);
    on_download(items): a mission was read; on_inserted(req_id, ok): an awarded work's upload ended.
    wait_for_plan: no read before `plan_heard` (the ground station uploads first). sidecars: the
    agent's SidecarStore (vehicle_agent.sidecars), given the Sidecar of each upload of a sidecar flavor;
    on_sidecar(sidecar): told of it too (the agent publishes it: the ground station decodes the mission with it)."""

    def __init__(self, client: MissionClient, view: MissionView, wall: Callable[[], float], *, uav: int,
                 profile: Callable[[], "predict.UavProfile | None"], progress: Callable[[float], predict.Progress],
                 now: Callable[[], float | None], on_download: Callable[[list], None],
                 on_inserted: Callable[[str, bool], None], wait_for_plan: bool = False, sidecars=None,
                 on_sidecar: Callable[[Any], None] | None = None):
        self.client, self.view, self.wall, self.uav = client, view, wall, uav
        self._profile, self._progress, self._now = profile, progress, now
        self._on_download, self._on_inserted = on_download, on_inserted
        self.pending: list = []                # FSM actions waiting for the mission client
        self.op = None                         # running MissionClient operation
        self._op_edit: dict | None = None
        self._want_download, self._next_download = True, 0.0
        self.plan_heard = not wait_for_plan
        self.sidecars, self._on_sidecar = sidecars, on_sidecar

    @property
    def moving_current(self) -> bool:
        """A set-current is running: MISSION_CURRENT / ITEM_REACHED still count by the old numbering."""
        return self.op is not None and self.op.kind == OpKind.SET_CURRENT

    @property
    def idle(self) -> bool:
        return self.op is None

    def read_again(self, at: float | None = 0.0) -> None:
        """Download the mission again, at wall time `at` (0: at once; None: when a retry already
        waiting was due, else at once)."""
        self._want_download = True
        if at is not None:
            self._next_download = at

    def move_to(self, seq: int) -> bool:
        """Make item `seq` the current one now (DO_SET_MISSION_CURRENT); False while a transfer runs."""
        if self.op is not None:
            return False
        self.op = self.client.set_current(seq)
        self.view.seq, self.view.hold_since = seq, None
        return True

    def queue(self, actions: list) -> None:
        """The FSM's InsertWork / RemoveWork, applied in order."""
        self.pending.extend(actions)

    def step(self) -> None:
        """Start the next transfer if none runs; finish the one that ended."""
        if self.op is not None:
            if not self.op.done:
                return
            op, edit, self.op, self._op_edit = self.op, self._op_edit, None, None
            self._done(op, edit)
            return
        if self._want_download and self.wall() >= self._next_download and self.plan_heard:
            self._want_download = False
            self.op = self.client.download()
            return
        if self.pending and self.view.schedule is not None:
            self._apply()

    def _done(self, op, edit) -> None:
        if op.kind == OpKind.DOWNLOAD and edit is not None:       # the read-back after a failed upload
            got = list(op.items) if op.result.ok else None
            h, stored = readback_verdict(edit["failed"], edit["items"], got, self.view.storage) \
                if got is not None else (None, False)
            if stored:
                log.info("agent %s: %s; it holds %s: the edit is made", self.uav, edit["failed"].message,
                         h.describe())
                self._uploaded(edit)
            else:
                self._upload_failed(edit, f'{edit["failed"].message}; it holds '
                                    f'{h.describe() if h else "an unknown mission (the read-back failed)"}')
            return
        if op.kind == OpKind.DOWNLOAD:
            if not op.result.ok:
                self.read_again(self.wall() + 1.0)
                return
            self._on_download(list(op.items))
        elif op.kind == OpKind.UPLOAD:
            if op.result.ok:
                self._uploaded(edit)
            elif op.result.after_last and self.view.storage is not None:
                # the vehicle may hold the whole edit (only its final ACK lost): the read-back decides
                self.op, self._op_edit = self.client.download(), {**edit, "failed": op.result}
            else:
                self._upload_failed(edit, op.result.message)

    def _uploaded(self, edit: dict) -> None:
        v = self.view
        v.items, v.schedule, now_seq = edit["items"], edit["schedule"], edit["seq"]
        if edit.get("sidecar") is not None:
            if self.sidecars is not None:
                self.sidecars.keep(edit["sidecar"])
            if self._on_sidecar is not None:
                self._on_sidecar(edit["sidecar"])
        # a new item to fly now is always commanded (even at the same seq: a different item
        # may sit there now); the same item moved elsewhere only when its seq changed
        if now_seq is not None and (edit["explicit"] or now_seq != v.seq):
            self.op = self.client.set_current(now_seq)
            if now_seq != v.seq:
                v.hold_since = None
            v.seq = now_seq          # our view follows the new numbering at once
        if edit.get("req_id"):
            self._on_inserted(edit["req_id"], True)

    def _upload_failed(self, edit: dict, why: str) -> None:
        log.warning("agent %s: mission upload failed: %s", self.uav, why)
        if edit.get("req_id"):
            self._on_inserted(edit["req_id"], False)
        else:
            self.pending.insert(0, edit["action"])     # reclaims and removals are retried

    def _apply(self) -> None:
        a, v, p = self.pending[0], self.view, self._profile()
        now = self._now() or 0.0
        pr = self._progress(now)
        cur = v.schedule.at_seq(pr.seq)
        self.pending.pop(0)
        s, now_target = v.schedule, None
        if v.hold_since is not None and cur is not None and pr.seq == cur.waypoint_seq:
            # an autopilot re-runs its current item after an upload: write only the hold still to go
            left = round_hold(v.flavor, max(0.1, cur.hold - (now - v.hold_since)))   # as the autopilot keeps it
            s = replace(s, visits=tuple(replace(x, hold=left) if x is cur else x for x in s.visits))
        if isinstance(a, InsertWork):
            present = [x for x in predict.coming(s, pr.seq) if x.target == a.target]
            if present:
                w = present[0]
                s = replace(s, visits=tuple(replace(x, meta=replace(x.meta, version=a.epoch)) if x is w else x
                                            for x in s.visits))
            else:
                meta = TargetMeta(target=a.target, deadline=a.deadline, slack=0.0, latest_start=a.deadline,
                                  start=now, arrival=now, version=a.epoch, activities=a.activities)
                s, now_target = predict.insert_visit(p, s, pr, meta, a.position)
        else:
            coming = predict.coming(s, pr.seq)
            if not any(x.target == a.target for x in coming):
                return
            if cur is not None and cur.target == a.target:
                nxt = [x for x in coming if x.target != a.target]
                now_target = nxt[0].target if nxt else -1
            s = predict.remove_visit(p, s, pr, a.target)
        s = replace(s, visits=tuple(replace(x, hold=round_hold(v.flavor, x.hold)) for x in s.visits))
        # a sidecar is bound to the items as the autopilot stores them
        items, sidecar = encode_with_sidecar(s, p.origin, v.flavor, v.storage)
        s = decode(items, p.origin, v.flavor, sidecar)
        if now_target == -1:
            seq = len(items) - 1
        elif now_target is not None:
            seq = s.visit(now_target).first_seq
        else:                            # keep flying the same item, wherever it moved to
            seq = self._same_place(s, len(items), pr.seq)
        self.op = self.client.upload(items)
        self._op_edit = {"items": items, "schedule": s, "seq": seq, "action": a, "explicit": now_target is not None,
                         "sidecar": sidecar if v.flavor.carrier == SIDECAR else None,
                         "req_id": a.req_id if isinstance(a, InsertWork) and a.reason == InsertReason.AWARD else ""}

    def _same_place(self, new: MissionSchedule, n_items: int, seq: int) -> int | None:
        """The seq in the edited mission of the item the vehicle flies now (None: unchanged)."""
        old = self.view.schedule
        v = old.at_seq(seq)
        if v is not None:
            try:
                nv = new.visit(v.target)
            except KeyError:
                return None
            return min(nv.first_seq + (seq - v.first_seq), nv.meta_seq)
        if old.visits and seq > old.visits[-1].meta_seq:          # return path or end: same distance from the end
            return max(0, n_items - (len(self.view.items) - seq))
        return seq
