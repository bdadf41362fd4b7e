"""CommandServer: the vehicle side of the MAVLink command protocol (COMMAND_LONG / COMMAND_INT), sans-IO.

API (what a vehicle calls)::

    srv = CommandServer(sysid, compid=1)
    srv.register(MAV_CMD_COMPONENT_ARM_DISARM, handler)           # long=True, int_=True by default
    srv.register(MAV_CMD_DO_REPOSITION, handler, long=False)      # COMMAND_INT only
    out = srv.handle(msg, now)     # COMMAND_LONG / COMMAND_INT / COMMAND_CANCEL -> [COMMAND_ACK, ...]
    out = srv.progress(command, source, percent)   # a long-running command reports progress
    out = srv.finish(command, source, result)      # ... and ends (final COMMAND_ACK)
    out = srv.cancel(command, source)              # the vehicle (or COMMAND_CANCEL) cancels it

A handler is `handler(request: CommandRequest, now) -> int | CommandReply`: a MAV_RESULT, or a
CommandReply(result, progress, result_param2, messages) whose `messages` are sent after the ACK (e.g. the
MISSION_CURRENT that follows MAV_CMD_DO_SET_MISSION_CURRENT).  Returning MAV_RESULT_IN_PROGRESS keeps the
command open until `finish` or `cancel`; a handler may take `on_cancel=` at register time to be told.

Why the retry rules (MAVLink command protocol): a GCS that lost our ACK resends the same command with
`confirmation` incremented.  Such a retry (confirmation > 0, same command, same sender) is NOT executed
again: while the command is in progress it is answered with IN_PROGRESS and the last progress; after it
finished (within `retry_window` seconds) the cached final ACK is re-sent.  A command with confirmation 0
always executes.  Unregistered commands get MAV_RESULT_UNSUPPORTED; a command sent as the wrong message
kind gets COMMAND_LONG_ONLY / COMMAND_INT_ONLY; a handler that raises gets MAV_RESULT_FAILED (never a
crash of the vehicle loop).  Commands addressed to another system/component are ignored (broadcast
target 0 is accepted).  Cancelled commands end with MAV_RESULT_CANCELLED (6).  COMMAND_CANCEL is not in
pymavlink 2.4.50's dialects; it is handled when a codec that has it delivers one.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .items import mavlink

MAV_RESULT_CANCELLED = 6


@dataclass(frozen=True)
class CommandRequest:
    command: int
    params: tuple[float, ...]          # param1..7; for COMMAND_INT params[4], params[5] are the int x, y
    source: tuple[int, int]
    confirmation: int = 0
    frame: int | None = None           # COMMAND_INT only
    is_int: bool = False


@dataclass(frozen=True)
class CommandReply:
    result: int
    progress: int = 0
    result_param2: int = 0
    messages: tuple = ()


@dataclass(frozen=True)
class _Entry:
    handler: Callable
    long: bool
    int_: bool
    on_cancel: Callable | None


@dataclass
class _Open:  # an IN_PROGRESS command
    request: CommandRequest
    progress: int


class CommandServer:
    def __init__(self, sysid: int, compid: int = 1, *, retry_window: float = 3.0):
        self.sysid, self.compid = sysid, compid
        self.retry_window = retry_window
        self._handlers: dict[int, _Entry] = {}
        self._open: dict[tuple[int, tuple[int, int]], _Open] = {}
        self._done: dict[tuple[int, tuple[int, int]], tuple[float, CommandReply]] = {}
        self.executed = 0  # handler invocations (tests check retries do not re-execute)

    def register(self, command: int, handler: Callable, *, long: bool = True, int_: bool = True,
                 on_cancel: Callable | None = None) -> None:
        self._handlers[command] = _Entry(handler, long, int_, on_cancel)

    def in_progress(self) -> list[CommandRequest]:
        return [o.request for o in self._open.values()]

    # ---- sans-IO entry points ---------------------------------------------------------------------
    def poll(self, now: float) -> list:
        """Nothing is time-driven on the vehicle side (long commands report through progress/finish)."""
        return []

    def handle(self, msg, now: float) -> list:
        kind = msg.get_type()
        if kind not in ("COMMAND_LONG", "COMMAND_INT", "COMMAND_CANCEL"):
            return []
        if msg.target_system not in (0, self.sysid) or msg.target_component not in (0, self.compid):
            return []
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "COMMAND_CANCEL":
            return self.cancel(msg.command, src)
        req = _request(msg, src)
        key = (req.command, src)
        if req.confirmation > 0:
            if key in self._open:
                return [self._ack(key, CommandReply(mavlink.MAV_RESULT_IN_PROGRESS, self._open[key].progress))]
            done = self._done.get(key)
            if done and now - done[0] <= self.retry_window:
                return [self._ack(key, done[1])]
        entry = self._handlers.get(req.command)
        if entry is None:
            return [self._ack(key, CommandReply(mavlink.MAV_RESULT_UNSUPPORTED))]
        if req.is_int and not entry.int_:
            return [self._ack(key, CommandReply(mavlink.MAV_RESULT_COMMAND_LONG_ONLY))]
        if not req.is_int and not entry.long:
            return [self._ack(key, CommandReply(mavlink.MAV_RESULT_COMMAND_INT_ONLY))]
        self.executed += 1
        try:
            reply = entry.handler(req, now)
        except Exception:  # a vehicle bug must not kill the link: report FAILED
            reply = mavlink.MAV_RESULT_FAILED
        if not isinstance(reply, CommandReply):
            reply = CommandReply(int(reply))
        if reply.result == mavlink.MAV_RESULT_IN_PROGRESS:
            self._open[key] = _Open(req, reply.progress)
            self._done.pop(key, None)
        else:
            self._open.pop(key, None)
            self._done[key] = (now, reply)
        return [self._ack(key, reply), *reply.messages]

    def progress(self, command: int, source: tuple[int, int], percent: int) -> list:
        key = (command, source)
        if key not in self._open:
            return []
        self._open[key].progress = max(0, min(100, int(percent)))
        return [self._ack(key, CommandReply(mavlink.MAV_RESULT_IN_PROGRESS, self._open[key].progress))]

    def finish(self, command: int, source: tuple[int, int], result: int, now: float = 0.0,
               result_param2: int = 0) -> list:
        key = (command, source)
        if self._open.pop(key, None) is None:
            return []
        reply = CommandReply(result, 100 if result == mavlink.MAV_RESULT_ACCEPTED else 0, result_param2)
        self._done[key] = (now, reply)
        return [self._ack(key, reply)]

    def cancel(self, command: int, source: tuple[int, int], now: float = 0.0) -> list:
        key = (command, source)
        op = self._open.pop(key, None)
        if op is None:
            return []
        entry = self._handlers.get(command)
        if entry and entry.on_cancel:
            entry.on_cancel(op.request)
        reply = CommandReply(MAV_RESULT_CANCELLED)
        self._done[key] = (now, reply)
        return [self._ack(key, reply)]

    @staticmethod
    def _ack(key, reply: CommandReply):
        command, (sysid, compid) = key
        return mavlink.MAVLink_command_ack_message(command, reply.result, reply.progress, reply.result_param2,
                                                   sysid, compid)


def _request(msg, src) -> CommandRequest:
    if msg.get_type() == "COMMAND_INT":
        return CommandRequest(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z),
                              src, 0, msg.frame, True)
    return CommandRequest(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                                        msg.param7), src, msg.confirmation)
