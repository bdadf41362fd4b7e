"""MissionClient: the ground-station side of MAVLink mission transfer, sans-IO, MAVSDK-style.

Why this shape (MAVSDK's mavlink_mission_transfer_client): one work item per operation (upload,
download, clear, set current), queued and run one at a time, with an injected clock (`now` arguments)
and no IO, so tests drive it message by message with fake time.

    c = MissionClient(target=(1, 1), sysid=255, compid=190, timeout=1.5, item_timeout=0.25, retries=5)
    op = c.upload(items, mission_type=0, progress=lambda f: ...)   # or download(t) / clear(t) / set_current(seq)
    out = c.poll(now)           # starts queued work, resends on timeout -> messages to send
    out = c.handle(msg, now)    # feed every received message -> messages to send
    c.cancel(now)               # cancel the running operation (sends MISSION_ACK OPERATION_CANCELLED)
    op.done, op.result          # Result(status, message, mission_result, item); op.items after download

Timeouts: `timeout` waits for the answer to MISSION_COUNT / REQUEST_LIST / CLEAR_ALL / SET_CURRENT and for
the final ACK; `item_timeout` between items.  On a timeout the last message is re-sent (the COUNT, the
last item, the last request), at most `retries` times in a row; any progress resets the budget.
Upload sends whichever item the vehicle requests (re-requests answered), so duplicates and reordering
are harmless; an ACCEPTED before the last item was requested is a protocol error; an error ACK ends
the operation with status "nack" and the MAV_MISSION_RESULT name.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

from .items import MissionItem, mavlink

SUCCESS, TIMEOUT, NACK, CANCELLED, PROTOCOL_ERROR = "success", "timeout", "nack", "cancelled", "protocol_error"


def result_name(code: int) -> str:
    e = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    return e.name if e else f"MAV_MISSION_RESULT({code})"


@dataclass(frozen=True)
class Result:
    status: str
    message: str = ""
    mission_result: int | None = None   # the vehicle's MAV_MISSION_RESULT when status == "nack"
    item: int | None = None             # the item the failure happened at, when it applies

    @property
    def ok(self) -> bool:
        return self.status == SUCCESS


@dataclass
class Operation:
    kind: str
    mission_type: int
    result: Result | None = None
    items: tuple[MissionItem, ...] = ()
    progress: float = 0.0
    on_progress: Callable[[float], None] | None = field(default=None, repr=False)

    @property
    def done(self) -> bool:
        return self.result is not None


class MissionClient:
    def __init__(self, target: tuple[int, int] = (1, 1), sysid: int = 255, compid: int = 190, *,
                 timeout: float = 1.5, item_timeout: float = 0.25, retries: int = 5):
        self.target, self.sysid, self.compid = target, sysid, compid
        self.timeout, self.item_timeout, self.retries = timeout, item_timeout, retries
        self._queue: list[_Work] = []

    # ---- operations -------------------------------------------------------------------------------
    def upload(self, items: Sequence[MissionItem], mission_type: int = 0, progress=None) -> Operation:
        items = tuple(i if i.mission_type == mission_type else _retype(i, mission_type) for i in items)
        items = tuple(i if i.seq == k else i.with_seq(k) for k, i in enumerate(items))
        return self._add(_Upload(self, Operation("upload", mission_type, on_progress=progress), items))

    def download(self, mission_type: int = 0, progress=None) -> Operation:
        return self._add(_Download(self, Operation("download", mission_type, on_progress=progress)))

    def clear(self, mission_type: int = 0) -> Operation:
        return self._add(_Clear(self, Operation("clear", mission_type)))

    def set_current(self, seq: int) -> Operation:
        return self._add(_SetCurrent(self, Operation("set_current", 0), seq))

    @property
    def busy(self) -> bool:
        return bool(self._queue)

    # ---- sans-IO entry points ---------------------------------------------------------------------
    def poll(self, now: float) -> list:
        if not self._queue:
            return []
        w = self._queue[0]
        out = w.start(now) if not w.started else (w.on_timeout(now) if now >= w.deadline else [])
        return out + self._reap(now)

    def handle(self, msg, now: float) -> list:
        if not self._queue or not self._from_target(msg) or not self._queue[0].started:
            return []
        return self._queue[0].on_message(msg, now) + self._reap(now)

    def cancel(self, now: float) -> list:
        if not self._queue or not self._queue[0].started:
            if self._queue:
                self._queue.pop(0).finish(Result(CANCELLED, "cancelled before it started"))
            return []
        w = self._queue[0]
        w.finish(Result(CANCELLED, f"{w.op.kind} cancelled by the user"))
        out = [self._ack(mavlink.MAV_MISSION_OPERATION_CANCELLED, w.op.mission_type)] \
            if w.op.kind in ("upload", "download") else []
        return out + self._reap(now)

    # ---- plumbing ---------------------------------------------------------------------------------
    def _add(self, w: "_Work") -> Operation:
        self._queue.append(w)
        return w.op

    def _reap(self, now: float) -> list:
        out = []
        while self._queue and self._queue[0].op.done:
            self._queue.pop(0)
            if self._queue:
                out += self._queue[0].start(now)
        return out

    def _from_target(self, msg) -> bool:
        if msg.get_srcSystem() != self.target[0]:
            return False
        if self.target[1] and msg.get_srcComponent() != self.target[1]:
            return False
        return getattr(msg, "target_system", 0) in (0, self.sysid)

    def _ack(self, code: int, mission_type: int):
        return mavlink.MAVLink_mission_ack_message(*self.target, code, mission_type)


def _retype(item: MissionItem, t: int) -> MissionItem:
    from dataclasses import replace
    return replace(item, mission_type=t)


class _Work:
    """One operation: start() sends the opening message; on_message/on_timeout drive it to a Result."""

    def __init__(self, client: MissionClient, op: Operation):
        self.c, self.op = client, op
        self.started, self.deadline, self.retries_left = False, 0.0, client.retries
        self.last: list = []
        self.waiting_for = ""

    expect = "an answer"

    def start(self, now: float) -> list:
        self.started = True
        return self.send(self.first(), now, self.c.timeout, self.expect)

    def send(self, msgs: list, now: float, wait: float, waiting_for: str, keep_deadline: bool = False) -> list:
        self.last, self.wait, self.waiting_for = msgs, wait, waiting_for
        if not keep_deadline:
            self.deadline = now + wait
        return list(msgs)

    def progressed(self) -> None:
        self.retries_left = self.c.retries

    def on_timeout(self, now: float) -> list:
        if self.retries_left <= 0:
            self.finish(Result(TIMEOUT, f"{self.op.kind}: timeout waiting for {self.waiting_for} "
                                        f"(after {self.c.retries} retries)", item=self.at_item()))
            return []
        self.retries_left -= 1
        return self.send(self.last, now, self.wait, self.waiting_for)

    def at_item(self) -> int | None:
        return None

    def mine(self, msg) -> bool:
        return getattr(msg, "mission_type", 0) == self.op.mission_type

    def nack(self, msg, what: str) -> None:
        self.finish(Result(NACK, f"{self.op.kind}: vehicle answered {result_name(msg.type)}{what}",
                           msg.type, self.at_item()))

    def finish(self, result: Result) -> None:
        if self.op.result is None:
            self.op.result = result

    def set_progress(self, f: float) -> None:
        if f > self.op.progress:
            self.op.progress = f
            if self.op.on_progress:
                self.op.on_progress(f)


class _Upload(_Work):
    expect = "MISSION_REQUEST for item 0"

    def __init__(self, client, op, items):
        super().__init__(client, op)
        self.items = items
        self.highest = -1  # highest seq requested so far
        if not items:
            self.expect = "MISSION_ACK"

    def first(self):
        return [mavlink.MAVLink_mission_count_message(*self.c.target, len(self.items), self.op.mission_type)]

    def at_item(self):
        """The item a failure is about: the last one sent (a vehicle's NACK replaces the next request)."""
        return max(self.highest, 0) if self.items else None

    def on_message(self, msg, now):
        kind = msg.get_type()
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and self.mine(msg):
            if msg.seq >= len(self.items):
                self.finish(Result(PROTOCOL_ERROR, f"upload: vehicle requested item {msg.seq} of "
                                                   f"{len(self.items)}", item=msg.seq))
                return [self.c._ack(mavlink.MAV_MISSION_INVALID_SEQUENCE, self.op.mission_type)]
            fresh = msg.seq > self.highest
            if fresh:
                self.highest = msg.seq
                self.progressed()
                self.set_progress(msg.seq / len(self.items))
            it = self.items[msg.seq]
            m = it.to_int_msg(*self.c.target) if kind == "MISSION_REQUEST_INT" else it.to_float_msg(*self.c.target)
            last = msg.seq == len(self.items) - 1
            # a re-request is answered but does not extend the wait: a vehicle stuck re-requesting still times out
            return self.send([m], now, self.c.timeout if last else self.c.item_timeout,
                             "final ACK" if last else f"MISSION_REQUEST for item {msg.seq + 1}", keep_deadline=not fresh)
        if kind == "MISSION_ACK" and self.mine(msg):
            if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                self.nack(msg, f" for item {self.highest}" if self.highest >= 0 else
                          f" to MISSION_COUNT ({len(self.items)} items)")
            elif self.highest == -1 and self.items:
                return []  # a stale ACK of an earlier transfer (delayed or duplicated by the link)
            elif self.highest == len(self.items) - 1:
                self.set_progress(1.0)
                self.finish(Result(SUCCESS, f"uploaded {len(self.items)} items"))
            else:
                self.finish(Result(PROTOCOL_ERROR, f"upload: vehicle accepted after item {self.highest} of "
                                                   f"{len(self.items)} (premature ACK)", item=self.highest))
        return []


class _Download(_Work):
    expect = "MISSION_COUNT"

    def __init__(self, client, op):
        super().__init__(client, op)
        self.count: int | None = None
        self.got: list[MissionItem] = []
        self.use_float = False

    def first(self):
        return [mavlink.MAVLink_mission_request_list_message(*self.c.target, self.op.mission_type)]

    def at_item(self):
        return len(self.got) if self.count is not None else None

    def request(self, now):
        cls = mavlink.MAVLink_mission_request_message if self.use_float else \
            mavlink.MAVLink_mission_request_int_message
        return self.send([cls(*self.c.target, len(self.got), self.op.mission_type)], now, self.c.item_timeout,
                         f"item {len(self.got)}")

    def on_message(self, msg, now):
        kind = msg.get_type()
        if kind == "MISSION_COUNT" and self.mine(msg):
            if self.count is None:
                self.count = msg.count
                self.progressed()
                if msg.count == 0:
                    return self.complete()
                return self.request(now)
            return []  # a duplicate answer to a re-sent REQUEST_LIST
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and self.mine(msg) and self.count is not None:
            if msg.seq != len(self.got):
                return []  # duplicate or stale: the pending request stands (re-sent on timeout)
            self.got.append(MissionItem.from_msg(msg))
            self.progressed()
            self.set_progress(len(self.got) / self.count)
            if len(self.got) == self.count:
                return self.complete()
            return self.request(now)
        if kind == "MISSION_ACK" and self.mine(msg) and msg.type != mavlink.MAV_MISSION_ACCEPTED:
            self.nack(msg, f" at item {self.at_item()}" if self.count else "")
        return []

    def complete(self):
        self.op.items = tuple(self.got)
        self.set_progress(1.0)
        self.finish(Result(SUCCESS, f"downloaded {len(self.got)} items"))
        return [self.c._ack(mavlink.MAV_MISSION_ACCEPTED, self.op.mission_type)]


class _Clear(_Work):
    expect = "MISSION_ACK"

    def first(self):
        return [mavlink.MAVLink_mission_clear_all_message(*self.c.target, self.op.mission_type)]

    def on_message(self, msg, now):
        if msg.get_type() == "MISSION_ACK" and self.mine(msg):
            if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                self.finish(Result(SUCCESS, "cleared"))
            else:
                self.nack(msg, "")
        return []


class _SetCurrent(_Work):
    def __init__(self, client, op, seq):
        super().__init__(client, op)
        self.seq = seq
        self.expect = f"MISSION_CURRENT with seq {seq}"

    def first(self):
        return [mavlink.MAVLink_mission_set_current_message(*self.c.target, self.seq)]

    def on_message(self, msg, now):
        if msg.get_type() == "MISSION_CURRENT" and msg.seq == self.seq:
            self.finish(Result(SUCCESS, f"current item is {self.seq}"))
        elif msg.get_type() == "MISSION_ACK" and msg.type != mavlink.MAV_MISSION_ACCEPTED:
            self.nack(msg, "")
        return []
