"""MissionServer: the vehicle side of the MAVLink mission microservice, sans-IO.

Why sans-IO: the emulator, the conformance vehicle shell and the unit tests all drive the same object;
it never touches a socket or a clock, so every transfer can be replayed message by message with fake time.

API (what a vehicle calls)::

    srv = MissionServer(sysid, compid=1, capacity=500)     # capacity: int, or {mission_type: int}
    out = srv.handle(msg, now)      # msg: a parsed pymavlink message -> list of messages to send
    out = srv.poll(now)             # call often (>= 10 Hz): re-requests and give-ups on timeouts
    srv.items(MAV_MISSION_TYPE_MISSION) -> tuple[MissionItem, ...]   # the committed mission
    srv.current                     # current mission seq (MISSION type only)
    srv.pop_events() -> list[MissionReplaced | MissionCleared | CurrentChanged]   # what the GCS did
    srv.set_current(seq)            # the vehicle advanced itself (no event)
    srv.load(mission_type, items)   # preload a mission (no event)
    srv.mission_current_msg(mission_state=None), srv.item_reached_msg(seq)      # builders
    srv.set_current_command(request, now)   # CommandServer handler of MAV_CMD_DO_SET_MISSION_CURRENT

Replies go to msg.get_srcSystem()/get_srcComponent(); messages for another system or component (a non-zero
target not ours), or not of the mission protocol, return [].

Behaviour (MAVLink mission protocol guide; every transition: swarmlink.mavlink.mission_table): one upload at a
time. MISSION_COUNT starts an upload; the server requests items with MISSION_REQUEST_INT (or MISSION_REQUEST,
mirrored once the peer answers with float MISSION_ITEMs); an item out of sequence or a duplicate is dropped and
the expected one re-requested - except a stale duplicate when the expected item was requested less than
`item_timeout` ago (re-requesting on every duplicate after one spurious client timeout would have the client send
each later item twice for the rest of the transfer: TFTP's sorcerer's apprentice); after `item_timeout` without
the expected item the request is repeated, `retries` times, then the transfer is abandoned with MISSION_ACK
OPERATION_CANCELLED. By default the new mission replaces the old one only when the last item has arrived and
validated (any error ACK leaves the old mission untouched); `rules` (mission_table.UploadRules, from the
autopilot's storage) can make the store take items in place (ArduPilot: a failed upload leaves a partial
mission, announced by MissionReplaced(complete=False)), answer strays otherwise, and refuse reads and clears
during an upload, and answer every item that arrives when no upload runs with an error (ArduPilot: so a
re-sent last item whose final ACK was lost gets MAV_MISSION_ERROR); otherwise the last item arriving again
after the ACK ACCEPTED is ACKed again (PX4). A second GCS sending COUNT, items or CLEAR_ALL during someone
else's upload gets DENIED and does not disturb it. Downloads read the store (unless policy or rules deny them).

`policy(operation, mission_type) -> MAV_MISSION_RESULT | None` lets the vehicle refuse an operation
(an OpKind: "upload", "clear", "set_current", "download"), e.g. MAV_MISSION_DENIED while armed.
`request_float`: items are always asked for with MISSION_REQUEST (what ArduPilot sends; a ground station
answers with MISSION_ITEM_INT or MISSION_ITEM, both accepted).
`validate(item) -> MAV_MISSION_RESULT | None` adds vehicle-specific item checks to the built-in ones (frame,
coordinates finite and in range). It stores what was uploaded: seq-0 home is the vehicle personality's business.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable

from swarmlink.transitions import Row, TransitionError, check_move

from .items import MissionItem, mavlink
from .mission_checks import DEFAULT_FRAMES, check_item
from .mission_table import ATOMIC, EVENTS, TRANSITIONS, Event, State, UploadRules
from .mission_work import OpKind

__all__ = ["MissionServer", "MissionReplaced", "MissionCleared", "CurrentChanged", "TYPES"]

TYPES = (mavlink.MAV_MISSION_TYPE_MISSION, mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_RALLY)


@dataclass(frozen=True)
class MissionReplaced:
    """complete=False: an in-place upload ended early and left this partial mission in the store."""
    mission_type: int
    items: tuple[MissionItem, ...]
    source: tuple[int, int]
    complete: bool = True


@dataclass(frozen=True)
class MissionCleared:
    mission_type: int
    source: tuple[int, int]


@dataclass(frozen=True)
class CurrentChanged:
    seq: int
    source: tuple[int, int]


@dataclass
class _Upload:
    partner: tuple[int, int]
    mission_type: int
    count: int
    items: list
    deadline: float
    retries_left: int
    use_float: bool = False
    asked: tuple[int, float] = (-1, float("-inf"))    # (seq, time) of the last request sent
    wrote: bool = False                                # in place: the store was changed by this upload


class MissionServer:
    def __init__(self, sysid: int, compid: int = 1, capacity: int | dict[int, int] = 500, *,
                 mission_types: Iterable[int] = TYPES, item_timeout: float = 0.25, retries: int = 5,
                 frames: Iterable[int] = DEFAULT_FRAMES,
                 policy: Callable[[str, int], int | None] | None = None,
                 validate: Callable[[MissionItem], int | None] | None = None, request_float: bool = False,
                 rules: UploadRules = ATOMIC):
        self.sysid, self.compid = sysid, compid
        self.types = tuple(mission_types)
        self.capacity = {t: (capacity.get(t, 0) if isinstance(capacity, dict) else capacity) for t in self.types}
        self.item_timeout, self.retries = item_timeout, retries
        self.duplicates_ignored = 0        # stale items dropped without a second request (see _receive_item)
        self.frames = frozenset(frames)
        self.policy, self.validate = policy, validate
        self.request_float = request_float  # ask with MISSION_REQUEST always (ArduPilot's queued_request_send)
        self.rules = rules                  # how the store takes an upload (in place or atomic, strays, busy)
        self._stored: dict[int, tuple[MissionItem, ...]] = {t: () for t in self.types}
        self._state = State.IDLE
        self._row: Row | None = None       # the row being handled: what a move is checked against
        self._up: _Upload | None = None
        self._last_accepted: tuple[tuple[int, int], int, int] | None = None  # (partner, type, count)
        self._events: list = []
        self.current = 0
        self.violations = 0
        self.rejected: dict[int, int] = {}      # MAV_MISSION_RESULT -> error ACKs sent (hostile-input counts)
        self._mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)

    # ---- read access ------------------------------------------------------------------------------
    @property
    def state(self) -> State:
        return self._state

    def items(self, mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION) -> tuple[MissionItem, ...]:
        return self._stored.get(mission_type, ())

    def pop_events(self) -> list:
        ev, self._events = self._events, []
        return ev

    # ---- vehicle-side control ---------------------------------------------------------------------
    def load(self, mission_type: int, items: Iterable[MissionItem]) -> None:
        self._stored[mission_type] = tuple(i.with_seq(k) for k, i in enumerate(items))
        if mission_type == mavlink.MAV_MISSION_TYPE_MISSION:
            self.current = 0

    def set_current(self, seq: int) -> None:
        self.current = seq

    def mission_current_msg(self, mission_state: int | None = None):
        total = len(self._stored.get(mavlink.MAV_MISSION_TYPE_MISSION, ()))
        if mission_state is None:
            mission_state = mavlink.MISSION_STATE_NOT_STARTED if total else mavlink.MISSION_STATE_NO_MISSION
        return mavlink.MAVLink_mission_current_message(self.current, total, mission_state, 0)

    @staticmethod
    def item_reached_msg(seq: int):
        return mavlink.MAVLink_mission_item_reached_message(seq)

    def set_current_command(self, request, now: float):
        """CommandServer handler for MAV_CMD_DO_SET_MISSION_CURRENT (param1 = seq)."""
        from .command_server import CommandReply
        seq = request.params[0]
        if not math.isfinite(seq) or seq < 0:
            return CommandReply(mavlink.MAV_RESULT_DENIED)
        if self._deny(OpKind.SET_CURRENT, mavlink.MAV_MISSION_TYPE_MISSION) is not None:
            return CommandReply(mavlink.MAV_RESULT_DENIED)
        if int(seq) >= len(self._stored.get(mavlink.MAV_MISSION_TYPE_MISSION, ())):
            return CommandReply(mavlink.MAV_RESULT_DENIED)
        self._change_current(int(seq), request.source)
        return CommandReply(mavlink.MAV_RESULT_ACCEPTED, messages=(self.mission_current_msg(),))

    # ---- the sans-IO entry points -----------------------------------------------------------------
    def handle(self, msg, now: float) -> list:
        event = EVENTS.get(msg.get_type())
        if event is None or not self._for_us(msg):
            return []
        return self._dispatch(event, msg, now)

    def poll(self, now: float) -> list:
        if self._state is State.RECEIVING and now >= self._up.deadline:
            return self._dispatch(Event.TIMEOUT, None, now)
        return []

    TABLE: dict[tuple[State, Event], Row] = TRANSITIONS

    def _dispatch(self, event: Event, msg, now: float) -> list:
        row = self.TABLE.get((self._state, event))
        if row is None:
            self.violations += 1
            return []
        self._row = row
        try:
            out = getattr(self, row.action)(msg, now)
        finally:
            self._row = None
        if self._state not in row.to:
            raise TransitionError(f"mission server {self.sysid}: {row.action} left it {self._state.value} on "
                                  f"{event.value} (the table allows: {', '.join(sorted(s.value for s in row.to))})")
        return out

    def _goto(self, state: State) -> None:
        check_move(f"mission server {self.sysid}", self._row, self._state, state, getattr(self._row, "action", ""))
        self._state = state

    # ---- helpers ----------------------------------------------------------------------------------
    def _for_us(self, msg) -> bool:
        ts, tc = getattr(msg, "target_system", 0), getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    @staticmethod
    def _src(msg) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    @staticmethod
    def _mtype(msg) -> int:
        return getattr(msg, "mission_type", mavlink.MAV_MISSION_TYPE_MISSION)

    def _ack(self, to: tuple[int, int], result: int, mission_type: int):
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self.rejected[result] = self.rejected.get(result, 0) + 1
        return mavlink.MAVLink_mission_ack_message(to[0], to[1], result, mission_type)

    def _deny(self, op: OpKind, mission_type: int) -> int | None:
        return self.policy(op, mission_type) if self.policy else None

    def _request(self, now: float, keep_deadline: bool = False) -> list:
        up = self._up
        if not keep_deadline:
            up.deadline = now + self.item_timeout
        float_ = up.use_float or self.request_float
        cls = mavlink.MAVLink_mission_request_message if float_ else mavlink.MAVLink_mission_request_int_message
        up.asked = (len(up.items), now)
        return [cls(up.partner[0], up.partner[1], len(up.items), up.mission_type)]

    def _abort(self) -> None:
        """The upload ends before its last item: an in-place store keeps what was written so far."""
        up, self._up = self._up, None
        self._goto(State.IDLE)
        if up is not None and up.wrote:
            kept = self._stored[up.mission_type]
            self._events.append(MissionReplaced(up.mission_type, kept, up.partner, complete=False) if kept
                                else MissionCleared(up.mission_type, up.partner))

    def _write(self, t: int, item: MissionItem) -> None:
        """In place: replace the item at its seq, or append it (AP_Mission::replace_cmd / add_cmd)."""
        st = list(self._stored[t])
        st[item.seq:item.seq + 1] = [item]
        self._stored[t] = tuple(st)

    def _change_current(self, seq: int, source) -> None:
        if seq != self.current:
            self.current = seq
        self._events.append(CurrentChanged(seq, source))

    # ---- transition handlers ----------------------------------------------------------------------
    def _ignore(self, msg, now):
        return []

    def _start_upload(self, msg, now):
        src, t, n = self._src(msg), self._mtype(msg), msg.count
        if t not in self.types:
            return [self._ack(src, mavlink.MAV_MISSION_UNSUPPORTED, t)]
        code = self._deny(OpKind.UPLOAD, t)
        if code is not None:
            return [self._ack(src, code, t)]
        if n > self.capacity[t]:
            return [self._ack(src, mavlink.MAV_MISSION_NO_SPACE, t)]
        self._last_accepted = None
        if n == 0:
            return self._commit(src, t, [])
        self._up = _Upload(src, t, n, [], now, self.retries)
        if self.rules.in_place and len(self._stored[t]) > n:     # AP_Mission::truncate only shortens
            self._stored[t] = self._stored[t][:n]
            self._up.wrote = True
        self._goto(State.RECEIVING)
        return self._request(now)

    def _restart_upload(self, msg, now):
        if self._src(msg) != self._up.partner:
            return [self._ack(self._src(msg), mavlink.MAV_MISSION_DENIED, self._mtype(msg))]
        self._abort()
        return self._start_upload(msg, now)

    def _receive_item(self, msg, now):
        up, src = self._up, self._src(msg)
        stray = self.rules.stray
        if stray == "nack" and msg.seq != len(up.items):      # ArduPilot checks the seq before the sender
            return [self._ack(src, mavlink.MAV_MISSION_INVALID_SEQUENCE, self._mtype(msg))]
        if src != up.partner:
            return [self._ack(src, mavlink.MAV_MISSION_DENIED, self._mtype(msg))]
        if self._mtype(msg) != up.mission_type:
            self.violations += 1
            return self._request(now, keep_deadline=True)
        if msg.seq >= up.count:
            self._abort()
            return [self._ack(src, mavlink.MAV_MISSION_INVALID_SEQUENCE, up.mission_type)]
        if msg.seq != len(up.items) and stray == "ignore":
            return []                  # PX4: dropped, its item timer asks again
        if msg.seq != len(up.items):  # duplicate or out of sequence: drop, ask again for the expected one
            if msg.seq < len(up.items) and up.asked[0] == len(up.items) and now - up.asked[1] < self.item_timeout:
                self.duplicates_ignored += 1   # just asked: a late duplicate must not double the requests
                return []                      # for the rest of the transfer (the timeout still re-asks)
            return self._request(now, keep_deadline=True)  # (the timeout still runs: no livelock)
        code = check_item(msg, self.frames, self.validate)
        if code is not None:
            self._abort()
            return [self._ack(src, code, up.mission_type)]
        up.use_float = msg.get_type() == "MISSION_ITEM"
        item = MissionItem.from_msg(msg)
        up.items.append(item)
        if self.rules.in_place:
            self._write(up.mission_type, item)
            up.wrote = True
        up.retries_left = self.retries
        if len(up.items) < up.count:
            return self._request(now)
        up.wrote = False                                     # complete: announced as such by _commit
        self._abort()
        return self._commit(src, up.mission_type, up.items)

    def _commit(self, src, t, items):
        self._stored[t] = tuple(items)
        self._last_accepted = (src, t, len(items))
        if t == mavlink.MAV_MISSION_TYPE_MISSION:
            flagged = [i.seq for i in items if i.current]
            self.current = flagged[0] if flagged else 0
        self._events.append(MissionReplaced(t, tuple(items), src) if items else MissionCleared(t, src))
        return [self._ack(src, mavlink.MAV_MISSION_ACCEPTED, t)]

    def _item_when_idle(self, msg, now):
        la, src, t, idle = self._last_accepted, self._src(msg), self._mtype(msg), self.rules.idle_item
        if idle is not None:                           # ArduPilot: not receiving, whatever the item
            return [self._ack(src, idle if t in self.types else mavlink.MAV_MISSION_UNSUPPORTED, t)]
        if la and la[0] == src and la[1] == self._mtype(msg) and msg.seq == la[2] - 1:
            return [self._ack(src, mavlink.MAV_MISSION_ACCEPTED, la[1])]
        self.violations += 1
        return []

    def _partner_ack(self, msg, now):
        if self._src(msg) == self._up.partner and msg.type != mavlink.MAV_MISSION_ACCEPTED and self.rules.ack_cancels:
            self._abort()  # the GCS cancelled or failed: keep the old mission
        return []

    def _timeout(self, msg, now):
        up = self._up
        if up.retries_left > 0:
            up.retries_left -= 1
            return self._request(now)
        self._abort()
        return [self._ack(up.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)]

    def _send_count(self, msg, now):
        src, t = self._src(msg), self._mtype(msg)
        if t not in self.types:
            return [self._ack(src, mavlink.MAV_MISSION_UNSUPPORTED, t)]
        code = self._deny(OpKind.DOWNLOAD, t)
        if code is None and self._up and self.rules.busy_read is not None:
            code = self.rules.busy_read
        if code is not None:
            return [self._ack(src, code, t)]
        return [mavlink.MAVLink_mission_count_message(src[0], src[1], len(self._stored[t]), t)]

    def _send_item(self, msg, now):
        src, t = self._src(msg), self._mtype(msg)
        if t not in self.types:
            return [self._ack(src, mavlink.MAV_MISSION_UNSUPPORTED, t)]
        if self._up and self.rules.busy_read is not None and msg.get_type() == "MISSION_REQUEST_INT":
            return [self._ack(src, self.rules.busy_read, t)]     # (ArduPilot answers the float one anyway)
        stored = self._stored[t]
        if msg.seq >= len(stored):
            return [self._ack(src, mavlink.MAV_MISSION_INVALID_SEQUENCE, t)]
        item = stored[msg.seq]
        if msg.get_type() == "MISSION_REQUEST":
            return [item.to_float_msg(*src)]
        return [item.to_int_msg(*src)]

    def _clear(self, msg, now):
        src, t = self._src(msg), self._mtype(msg)
        if self._up and self.rules.busy_clear is not None:
            return [self._ack(src, self.rules.busy_clear, t)]
        if self._up is not None and src != self._up.partner:
            return [self._ack(src, mavlink.MAV_MISSION_DENIED, t)]
        targets = self.types if t == mavlink.MAV_MISSION_TYPE_ALL else (t,)
        if any(x not in self.types for x in targets):
            return [self._ack(src, mavlink.MAV_MISSION_UNSUPPORTED, t)]
        code = self._deny(OpKind.CLEAR, t)
        if code is not None:
            return [self._ack(src, code, t)]
        self._abort()
        self._last_accepted = None
        for x in targets:
            self._stored[x] = ()
            self._events.append(MissionCleared(x, src))
        if mavlink.MAV_MISSION_TYPE_MISSION in targets:
            self.current = 0
        return [self._ack(src, mavlink.MAV_MISSION_ACCEPTED, t)]

    def _set_current_msg(self, msg, now):
        """MISSION_SET_CURRENT: answered with MISSION_CURRENT (unchanged seq if refused or out of range)."""
        if (self._deny(OpKind.SET_CURRENT, mavlink.MAV_MISSION_TYPE_MISSION) is None
                and msg.seq < len(self._stored.get(mavlink.MAV_MISSION_TYPE_MISSION, ()))):
            self._change_current(msg.seq, self._src(msg))
        return [self.mission_current_msg()]

