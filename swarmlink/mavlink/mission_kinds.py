"""The four work items of swarmlink.mavlink.mission_client (upload, download, clear, set current), each
its own table over swarmlink.mavlink.mission_work's phases and events (the rules every kind shares:
Work, common_rows).
"""
from __future__ import annotations

from dataclasses import replace

from .items import MissionItem, mavlink
from swarmlink.transitions import Row

from .mission_work import (CL, DN, NACK, OP, PROTOCOL_ERROR, RV, SE, SUCCESS, TIMEOUT, Event, OpKind, Operation,
                           Result, Work, common_rows)

__all__ = ["Upload", "Download", "Clear", "SetCurrent", "make_work"]


class Upload(Work):
    TABLE = {**common_rows(OP, SE, CL),
             **{(p, Event.TIMEOUT): Row((p, OP, DN), "on_timeout") for p in (OP, SE, CL)},   # OP: started again
             **{(p, Event.ACK_STALE): Row((p,), "ignore") for p in (OP, SE, CL)},
             **{(p, Event.ACK_CANCELLED): Row((OP, DN), "cancelled") for p in (OP, SE, CL)},
             (OP, Event.REQUEST): Row((SE, CL), "request"), (SE, Event.REQUEST): Row((SE, CL), "request"),
             (CL, Event.REQUEST): Row((CL,), "request"),               # a re-request of an item sent
             **{(p, Event.REQUEST_BEYOND): Row((DN,), "beyond") for p in (OP, SE, CL)},
             (OP, Event.ACK_ACCEPTED): Row((OP, DN), "accepted"),       # stale (delayed), or the empty mission
             (SE, Event.ACK_ACCEPTED): Row((DN,), "accepted"),         # premature: a protocol error
             (CL, Event.ACK_ACCEPTED): Row((DN,), "accepted")}         # the final ACK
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

    def nack_what(self):
        return f" for item {self.highest}" if self.highest >= 0 else f" to MISSION_COUNT ({len(self.items)} items)"

    def event_of(self, msg):
        if msg.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and self.mine(msg):
            return Event.REQUEST_BEYOND if msg.seq >= len(self.items) else Event.REQUEST
        e = self.ack_event(msg)
        if e is Event.ACK_ERROR and self.items:
            # ArduPilot answers an item that is not the one it waits for (a duplicated or re-sent copy)
            # with INVALID_SEQUENCE and keeps receiving (MissionItemProtocol::handle_mission_item); it
            # cancels its side with OPERATION_CANCELLED after 8 s without an item (::update)
            if msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                return Event.ACK_STALE
            if msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED:
                return Event.ACK_CANCELLED
        return e

    def ignore(self, msg, now):
        return []

    def finish(self, result):
        """A failure once the last item is out is only "after_last": the read-back decides (Result)."""
        if self.phase is CL and result.status in (NACK, TIMEOUT):
            result = replace(result, after_last=True, message=f"{result.message} after the last item was sent "
                             "(a lost final ACK looks the same: read the mission back)")
        super().finish(result)

    def restart(self, now):
        """From MISSION_COUNT again: the vehicle has dropped its side of the transfer."""
        self.restarts += 1
        self.highest = -1
        self.progress_at = now
        self.goto(OP)
        self.resends += 1
        self.c.resent += 1
        out = self.send(self.first(), now, self.expect)
        self._asked = None
        return out

    def cancelled(self, msg, now):
        if now - self.best_at >= self.c.patience:
            self.finish(Result(TIMEOUT, f"upload: timeout waiting for {self.waiting_for} (the vehicle cancelled its "
                                        f"side again, MAV_MISSION_OPERATION_CANCELLED, and the transfer made no "
                                        f"progress for {now - self.best_at:.1f} s)",
                               msg.type, self.at_item()))
            return []
        return self.restart(now)

    def beyond(self, msg, now):
        self.finish(Result(PROTOCOL_ERROR, f"upload: vehicle requested item {msg.seq} of {len(self.items)}",
                           item=msg.seq))
        return [self.c.ack(mavlink.MAV_MISSION_INVALID_SEQUENCE, self.op.mission_type)]

    def request(self, msg, now):
        fresh = msg.seq > self.highest
        if fresh:
            self.highest = msg.seq
            self.progressed(now, msg.seq)
            self.set_progress(msg.seq / len(self.items))
        self.goto(CL if self.highest == len(self.items) - 1 else SE)
        it = self.items[msg.seq]
        m = it.to_int_msg(*self.c.target) if msg.get_type() == "MISSION_REQUEST_INT" or self.c.int_items else \
            it.to_float_msg(*self.c.target)
        last = msg.seq == len(self.items) - 1
        # a re-request is answered but does not extend the wait: a vehicle stuck re-requesting still times out
        return self.send([m], now, "final ACK" if last else f"MISSION_REQUEST for item {msg.seq + 1}",
                         keep_deadline=not fresh)

    def accepted(self, msg, now):
        if self.highest == -1 and self.items:
            return []  # a stale ACK of an earlier transfer (delayed or duplicated by the link)
        if self.highest == len(self.items) - 1:
            self.progressed(now, len(self.items))
            self.set_progress(1.0)
            self.finish(Result(SUCCESS, f"uploaded {len(self.items)} items"))
        else:
            self.finish(Result(PROTOCOL_ERROR, f"upload: vehicle accepted after item {self.highest} of "
                                               f"{len(self.items)} (premature ACK)", item=self.highest))
        return []


class Download(Work):
    TABLE = {**common_rows(OP, RV),
             (OP, Event.COUNT): Row((RV, DN), "counted"),                # an empty mission is complete at once
             (RV, Event.COUNT): Row((RV,), "ignore"),                # a duplicate answer to a re-sent REQUEST_LIST
             (RV, Event.ITEM): Row((RV, DN), "item")}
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

    def nack_what(self):
        return f" at item {self.at_item()}" if self.count else ""

    def event_of(self, msg):
        kind = msg.get_type()
        if not self.mine(msg):
            return None
        if kind == "MISSION_COUNT":
            return Event.COUNT
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return Event.ITEM
        e = self.ack_event(msg)
        return e if e is Event.ACK_ERROR else None

    def request(self, now):
        cls = mavlink.MAVLink_mission_request_message if self.use_float else \
            mavlink.MAVLink_mission_request_int_message
        return self.send([cls(*self.c.target, len(self.got), self.op.mission_type)], now, f"item {len(self.got)}")

    def counted(self, msg, now):
        self.count = msg.count
        self.progressed(now, 0)
        if msg.count == 0:
            return self.complete()
        self.goto(RV)
        return self.request(now)

    def ignore(self, msg, now):
        return []

    def item(self, msg, now):
        if msg.seq != len(self.got):
            return []  # duplicate or stale: the pending request stands (re-sent on timeout)
        self.got.append(MissionItem.from_msg(msg))
        self.progressed(now, len(self.got))
        self.set_progress(len(self.got) / self.count)
        if len(self.got) == self.count:
            return self.complete()
        return self.request(now)

    def complete(self):
        self.op.items = tuple(self.got)
        self.set_progress(1.0)
        self.finish(Result(SUCCESS, f"downloaded {len(self.got)} items"))
        return [self.c.ack(mavlink.MAV_MISSION_ACCEPTED, self.op.mission_type)]


class Clear(Work):
    TABLE = {**common_rows(OP), (OP, Event.ACK_ACCEPTED): Row((DN,), "cleared")}
    expect = "MISSION_ACK"

    def first(self):
        return [mavlink.MAVLink_mission_clear_all_message(*self.c.target, self.op.mission_type)]

    def event_of(self, msg):
        return self.ack_event(msg)

    def cleared(self, msg, now):
        self.finish(Result(SUCCESS, "cleared"))
        return []


class SetCurrent(Work):
    TABLE = {**common_rows(OP), (OP, Event.CURRENT): Row((DN,), "current")}

    def __init__(self, client, op, seq):
        super().__init__(client, op)
        self.seq = seq
        self.expect = f"MISSION_CURRENT with seq {seq}"

    def first(self):
        return [mavlink.MAVLink_mission_set_current_message(*self.c.target, self.seq)]

    def event_of(self, msg):
        if msg.get_type() == "MISSION_CURRENT" and msg.seq == self.seq:
            return Event.CURRENT
        if msg.get_type() == "MISSION_ACK" and msg.type != mavlink.MAV_MISSION_ACCEPTED:
            return Event.ACK_ERROR
        return None

    def current(self, msg, now):
        self.finish(Result(SUCCESS, f"current item is {self.seq}"))
        return []


def make_work(client, op: Operation, **kw) -> Work:
    cls = {OpKind.UPLOAD: Upload, OpKind.DOWNLOAD: Download, OpKind.CLEAR: Clear, OpKind.SET_CURRENT: SetCurrent}
    return cls[op.kind](client, op, **kw)
