"""MissionClient: the ground-station side of MAVLink mission transfer, sans-IO, MAVSDK-style.

Why this shape (MAVSDK's mavlink_mission_transfer_client): one work item per operation (upload,
download, clear, set current), queued and run one at a time, with an injected clock (`now` arguments)
and no IO, so tests drive it message by message with fake time.

    c = MissionClient(target=(1, 1), sysid=255, compid=190, timeout=1.5, item_timeout=0.25, retries=5,
                      budget=10.0, patience=60.0)
    op = c.upload(items, mission_type=0, progress=lambda f: ...)   # or download(t) / clear(t) / set_current(seq)
    out = c.poll(now)           # starts queued work, resends on timeout -> messages to send
    out = c.handle(msg, now)    # feed every received message -> messages to send
    c.cancel(now)               # cancel the running operation (sends MISSION_ACK OPERATION_CANCELLED)
    op.done, op.result          # Result(status, message, mission_result, item); op.items after download

Each work item is a small state machine (its Phase) with its own table (swarmlink.mavlink.mission_kinds):
(phase, event) -> Row(phases it may lead to, action), every move checked against the row. A message
that is no event of the running operation in its phase (another mission type, a stale answer) is
not part of its conversation and is ignored.

Timing (one engine for `swarm mission`, `swarm run` and the agents): the last message (the COUNT, the
last item, the last request) is re-sent after the retransmission timeout `rto`, computed from the
measured round trip (swarmlink.mavlink.rtt: `timeout` until the first sample, never below
`item_timeout`). The give-up budget is time, not a count: an operation fails with "timeout" only when
it made no progress for `budget` seconds (default 10: longer than ArduPilot's 8 s and PX4's 5 s upload
timeouts), re-sent at least `retries` times, and the vehicle is silent; a vehicle still heard is
asked again (an upload from MISSION_COUNT, its side having cancelled) until `patience` seconds pass
without getting further (mission_work's docstring has the rule).
Upload sends whichever item the vehicle requests (re-requests answered), so duplicates and reordering
are harmless; ArduPilot's INVALID_SEQUENCE for a stale item copy is ignored (it keeps receiving) and
its OPERATION_CANCELLED starts the upload again; an ACCEPTED before the last item was requested is a
protocol error; any other error ACK ends the operation with status "nack" and the MAV_MISSION_RESULT
name. An upload that fails once its last item is out (an error ACK, or no final ACK) has
`result.after_last`: ArduPilot answers a re-sent last item with ERROR when only the final ACK was lost,
so the caller's read-back decides (`swarm mission upload`, the fleet's preparation). `heard_at` is
when the target last sent anything; `rtt` the round-trip estimator.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Sequence

from .items import MissionItem, mavlink
from .rtt import BUDGET, PATIENCE, RoundTrip
from .mission_kinds import make_work
from .mission_work import (CANCELLED, NACK, PROTOCOL_ERROR, SUCCESS, TIMEOUT, Event, OpKind, Operation, Phase, Result,
                           Status, Work, result_name)

__all__ = ["MissionClient", "BUDGET", "PATIENCE", "Operation", "Result", "Status", "OpKind", "Phase", "result_name",
           "SUCCESS", "TIMEOUT", "NACK", "CANCELLED", "PROTOCOL_ERROR"]


class MissionClient:
    def __init__(self, target: tuple[int, int] = (1, 1), sysid: int = 255, compid: int = 190, *,
                 timeout: float = 1.5, item_timeout: float = 0.25, retries: int = 5, budget: float = BUDGET,
                 patience: float = PATIENCE):
        self.target, self.sysid, self.compid = target, sysid, compid
        self.retries, self.budget, self.patience = retries, budget, max(patience, budget)
        self.rtt = RoundTrip(initial=timeout, floor=item_timeout)
        self.heard_at: float | None = None
        self.resent = 0                  # questions re-sent over the client's life (the link's cost, outbound)
        # answer a vehicle's MISSION_REQUEST (float; ArduPilot asks with it) with MISSION_ITEM_INT, as a
        # ground station should for a vehicle with MAV_PROTOCOL_CAPABILITY_MISSION_INT (exact positions)
        self.int_items = False
        self._queue: list[Work] = []

    @property
    def timeout(self) -> float:
        """The wait for the first answer, before any round trip was measured."""
        return self.rtt.initial

    @property
    def item_timeout(self) -> float:
        """The shortest wait before a re-send, however fast the link."""
        return self.rtt.floor

    @property
    def rto(self) -> float:
        return self.rtt.rto

    # ---- operations -------------------------------------------------------------------------------
    def upload(self, items: Sequence[MissionItem], mission_type: int = 0, progress=None) -> Operation:
        items = tuple(i if i.mission_type == mission_type else replace(i, mission_type=mission_type) for i in items)
        items = tuple(i if i.seq == k else i.with_seq(k) for k, i in enumerate(items))
        return self._add(OpKind.UPLOAD, mission_type, progress, items=items)

    def download(self, mission_type: int = 0, progress=None) -> Operation:
        return self._add(OpKind.DOWNLOAD, mission_type, progress)

    def clear(self, mission_type: int = 0) -> Operation:
        return self._add(OpKind.CLEAR, mission_type)

    def set_current(self, seq: int) -> Operation:
        return self._add(OpKind.SET_CURRENT, 0, seq=seq)

    @property
    def busy(self) -> bool:
        return bool(self._queue)

    # ---- sans-IO entry points ---------------------------------------------------------------------
    def poll(self, now: float) -> list:
        if not self._queue:
            return []
        w = self._queue[0]
        if w.phase is Phase.QUEUED:
            out = w.dispatch(Event.START, None, now)
        else:
            out = w.dispatch(Event.TIMEOUT, None, now) if now >= w.deadline else []
        return out + self._reap(now)

    def handle(self, msg, now: float) -> list:
        if msg.get_srcSystem() == self.target[0] and (not self.target[1] or msg.get_srcComponent() == self.target[1]):
            self.heard_at = now
        if not self._queue or not self._from_target(msg) or self._queue[0].phase is Phase.QUEUED:
            return []
        w = self._queue[0]
        event = w.event_of(msg)
        if event is None:
            return []
        w.answered = True
        return w.dispatch(event, msg, now) + self._reap(now)

    def cancel(self, now: float) -> list:
        if not self._queue:
            return []
        w = self._queue[0]
        if w.phase is Phase.QUEUED:
            self._queue.pop(0).dispatch(Event.CANCEL, None, now)
            return []
        w.dispatch(Event.CANCEL, None, now)
        out = [self.ack(mavlink.MAV_MISSION_OPERATION_CANCELLED, w.op.mission_type)] \
            if w.op.kind in (OpKind.UPLOAD, OpKind.DOWNLOAD) else []
        return out + self._reap(now)

    def ack(self, code: int, mission_type: int):
        """A MISSION_ACK to the vehicle (for the work items)."""
        return mavlink.MAVLink_mission_ack_message(*self.target, code, mission_type)

    # ---- plumbing ---------------------------------------------------------------------------------
    def _add(self, kind: OpKind, mission_type: int, progress=None, **kw) -> Operation:
        w = make_work(self, Operation(kind, mission_type, on_progress=progress), **kw)
        self._queue.append(w)
        return w.op

    def _reap(self, now: float) -> list:
        out = []
        while self._queue and self._queue[0].op.done:
            self._queue.pop(0)
            if self._queue:
                out += self._queue[0].dispatch(Event.START, None, now)
        return out

    def _from_target(self, msg) -> bool:
        if msg.get_srcSystem() != self.target[0]:
            return False
        if self.target[1] and msg.get_srcComponent() != self.target[1]:
            return False
        return getattr(msg, "target_system", 0) in (0, self.sysid)
