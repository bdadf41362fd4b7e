"""The work items of swarmlink.mavlink.mission_client: one small state machine per operation - their
vocabulary and what every kind shares (Work); the four kinds are in swarmlink.mavlink.mission_kinds.

Every operation goes QUEUED -> OPENING (its first message sent: MISSION_COUNT, REQUEST_LIST,
CLEAR_ALL, SET_CURRENT) -> ... -> DONE (its Result set); an upload passes SENDING (items requested)
and CLOSING (the last item requested: waiting for the final ACK), a download RECEIVING (the count
known, items coming). Each kind's TABLE maps (phase, event) -> Row(phases it may lead to, action);
`event_of(msg)` says which event a vehicle's message is for it (None: not part of its conversation).

When to re-send and when to give up (`on_timeout`): the last question is re-sent after the client's
retransmission timeout (swarmlink.mavlink.rtt, from the measured round trip). The operation gives up
only when it has re-sent at least `retries` times AND made no progress for `budget` seconds AND the
vehicle is silent (nothing from it for min(budget, QUIET) s: a cut link). A vehicle still heard is
not given up on: its own side has cancelled by then (ArduPilot after 8 s without an item, PX4 after
5 s), so an upload starts again from MISSION_COUNT, other operations keep asking - until `patience`
seconds pass without the operation ever getting further than before. A vehicle heard that has never
answered this operation at all (it drops our packets: another signing key) is given up after twice
the budget.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, Callable

from swarmlink.transitions import Row, TransitionError, check_move

from .items import MissionItem, mavlink

if TYPE_CHECKING:
    from .mission_client import MissionClient

__all__ = ["Status", "OpKind", "Phase", "Event", "Result", "Operation", "Work", "common_rows", "result_name",
           "QUIET", "SUCCESS", "TIMEOUT", "NACK", "CANCELLED", "PROTOCOL_ERROR"]


class Status(StrEnum):
    SUCCESS = "success"
    TIMEOUT = "timeout"
    NACK = "nack"                      # the vehicle answered an error MISSION_ACK
    CANCELLED = "cancelled"
    PROTOCOL_ERROR = "protocol_error"  # the vehicle broke the protocol (premature ACK, item out of range)


SUCCESS, TIMEOUT, NACK, CANCELLED, PROTOCOL_ERROR = Status


class OpKind(StrEnum):
    UPLOAD = "upload"
    DOWNLOAD = "download"
    CLEAR = "clear"
    SET_CURRENT = "set_current"


class Phase(StrEnum):
    QUEUED = "queued"
    OPENING = "opening"
    SENDING = "sending"
    CLOSING = "closing"
    RECEIVING = "receiving"
    DONE = "done"


class Event(StrEnum):
    START = "start"                    # its turn in the queue
    REQUEST = "request"                # MISSION_REQUEST(_INT) for an item it has
    REQUEST_BEYOND = "request_beyond"  # ... for an item past its last
    ACK_ACCEPTED = "ack_accepted"
    ACK_ERROR = "ack_error"
    COUNT = "count"                    # MISSION_COUNT
    ITEM = "item"                      # MISSION_ITEM(_INT)
    CURRENT = "current"                # MISSION_CURRENT at the seq asked for
    ACK_STALE = "ack_stale"            # MISSION_ACK INVALID_SEQUENCE: ArduPilot's answer to a stale item copy
    ACK_CANCELLED = "ack_cancelled"    # MISSION_ACK OPERATION_CANCELLED: the vehicle gave up its side
    TIMEOUT = "timeout"
    CANCEL = "cancel"


def result_name(code: int) -> str:
    e = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    return e.name if e else f"MAV_MISSION_RESULT({code})"


@dataclass(frozen=True)
class Result:
    status: Status
    message: str = ""
    mission_result: int | None = None   # the vehicle's MAV_MISSION_RESULT when status == "nack"
    item: int | None = None             # the item the failure happened at, when it applies
    # an upload that failed after its last item was sent (an error ACK or no final ACK): the vehicle may
    # hold the whole mission - ArduPilot answers a re-sent last item with MAV_MISSION_ERROR once it has
    # stored it, when the final ACK was lost - so only a read-back says whether it failed
    after_last: bool = False

    @property
    def ok(self) -> bool:
        return self.status == SUCCESS


@dataclass
class Operation:
    kind: OpKind
    mission_type: int
    result: Result | None = None
    items: tuple[MissionItem, ...] = ()
    progress: float = 0.0
    on_progress: Callable[[float], None] | None = field(default=None, repr=False)

    @property
    def done(self) -> bool:
        return self.result is not None


QU, OP, SE, CL, RV, DN = Phase.QUEUED, Phase.OPENING, Phase.SENDING, Phase.CLOSING, Phase.RECEIVING, Phase.DONE
QUIET = 5.0        # s without any message from the vehicle: the link is down (1 Hz heartbeats, 30% loss: 0.2%)


def common_rows(*phases: Phase) -> dict:
    """The rows every kind has: start, error ACK, timeout (resend or give up), cancel."""
    return {(QU, Event.START): Row((OP,), "start"), (QU, Event.CANCEL): Row((DN,), "cancel"),
            **{(p, Event.ACK_ERROR): Row((DN,), "nack") for p in phases},
            **{(p, Event.TIMEOUT): Row((p, DN), "on_timeout") for p in phases},
            **{(p, Event.CANCEL): Row((DN,), "cancel") for p in phases}}


class Work:
    """One operation: `dispatch(event, msg, now)` runs its table's row; the actions return the
    messages to send and move only through `goto` (finish() moves to DONE)."""
    TABLE: dict[tuple[Phase, Event], Row] = {}
    expect = "an answer"

    def __init__(self, client: "MissionClient", op: Operation):
        self.c, self.op = client, op
        self.phase, self.deadline, self.resends = QU, 0.0, 0
        self.last: list = []
        self.waiting_for = ""
        self.started_at = self.progress_at = self.best_at = 0.0   # start; last progress; last new best
        self.best = -1                       # how far the operation ever got (items, across restarts)
        self.restarts = 0
        self.answered = False                # the vehicle answered this operation at least once
        self._asked: float | None = None     # when the question now open went out (None: re-sent or none)
        self._row: Row | None = None

    def dispatch(self, event: Event, msg, now: float) -> list:
        row = self.TABLE.get((self.phase, event))
        if row is None:
            return []                  # not part of this operation's conversation now
        self._row = row
        try:
            out = getattr(self, row.action)(msg, now)
        finally:
            self._row = None
        if self.phase not in row.to:
            raise TransitionError(f"{self.op.kind}: {row.action} left it {self.phase.value} on {event.value} "
                                  f"(the table allows: {', '.join(sorted(p.value for p in row.to))})")
        return out

    def goto(self, phase: Phase) -> None:
        check_move(f"mission {self.op.kind}", self._row, self.phase, phase, self._row.action if self._row else "")
        self.phase = phase

    def event_of(self, msg) -> Event | None:
        return None

    def mine(self, msg) -> bool:
        return getattr(msg, "mission_type", 0) == self.op.mission_type

    def ack_event(self, msg) -> Event | None:
        if msg.get_type() == "MISSION_ACK" and self.mine(msg):
            return Event.ACK_ACCEPTED if msg.type == mavlink.MAV_MISSION_ACCEPTED else Event.ACK_ERROR
        return None

    # -- actions of every kind -----------------------------------------------------------------------
    def start(self, msg, now: float) -> list:
        self.goto(OP)
        self.started_at = self.progress_at = self.best_at = now
        return self.send(self.first(), now, self.expect)

    def on_timeout(self, msg, now: float) -> list:
        c = self.c
        stalled = now - self.progress_at
        if self.resends < c.retries or stalled < c.budget:
            return self.resend(now)
        heard = c.heard_at is not None and now - c.heard_at <= min(c.budget, QUIET)
        if heard and (now - self.best_at < c.patience if self.answered else now - self.started_at < 2 * c.budget):
            return self.restart(now)
        if not heard:
            why = "nothing heard from the vehicle for " + \
                (f"{now - c.heard_at:.1f} s" if c.heard_at is not None else f"{now - self.started_at:.1f} s")
        elif self.answered:
            why = f"the vehicle is heard but the transfer made no progress for {now - self.best_at:.1f} s"
        else:
            why = (f"the vehicle is heard but has not answered the mission protocol in {now - self.started_at:.1f} s "
                   "(another signing key? another ground station's transfer?)")
        self.finish(Result(TIMEOUT, f"{self.op.kind}: timeout waiting for {self.waiting_for} (after {self.resends} "
                                    f"re-sends, {stalled:.1f} s without progress: {why})", item=self.at_item()))
        return []

    def resend(self, now: float) -> list:
        self.resends += 1
        self.c.resent += 1
        out = self.send(self.last, now, self.waiting_for)
        self._asked = None                   # Karn: an answer now may be to either copy, no sample
        return out

    def restart(self, now: float) -> list:
        """The vehicle is heard but stuck: ask again from the beginning (an upload overrides this)."""
        self.restarts += 1
        self.progress_at = now
        return self.resend(now)

    def nack(self, msg, now: float, what: str | None = None) -> list:
        what = self.nack_what() if what is None else what
        self.finish(Result(NACK, f"{self.op.kind}: vehicle answered {result_name(msg.type)}{what}",
                           msg.type, self.at_item()))
        return []

    def cancel(self, msg, now: float) -> list:
        self.finish(Result(CANCELLED, "cancelled before it started" if self.phase is QU else
                           f"{self.op.kind} cancelled by the user"))
        return []

    # -- helpers ---------------------------------------------------------------------------------------
    def first(self) -> list:
        raise NotImplementedError

    def nack_what(self) -> str:
        return ""

    def at_item(self) -> int | None:
        return None

    def send(self, msgs: list, now: float, waiting_for: str, keep_deadline: bool = False) -> list:
        """Send a question: its re-send is due after the retransmission timeout."""
        self.last, self.waiting_for = msgs, waiting_for
        if keep_deadline:
            self._asked = None               # the same question again: its answer gives no sample
        else:
            self.deadline = now + self.c.rto
            self._asked = now
        return list(msgs)

    def progressed(self, now: float, best: int | None = None) -> None:
        """A fresh answer: a round-trip sample unless its question was re-sent; the stall timer restarts."""
        if self._asked is not None:
            self.c.rtt.sample(now - self._asked)
            self._asked = None
        self.resends, self.progress_at = 0, now
        if best is not None and best > self.best:
            self.best, self.best_at = best, now

    def finish(self, result: Result) -> None:
        if self.op.result is None:
            self.op.result = result
        self.goto(DN)

    def set_progress(self, f: float) -> None:
        if f > self.op.progress:
            self.op.progress = f
            if self.op.on_progress:
                self.op.on_progress(f)
