"""CommandClient: the ground-station side of the MAVLink command protocol, sans-IO.

    c = CommandClient(target=(1, 1), timeout=0.5, retries=3, in_progress_timeout=5.0)
    op = c.send_long(MAV_CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0), progress=cb)
    op = c.send_int(MAV_CMD_DO_REPOSITION, frame, (p1, p2, p3, p4), x, y, z)
    out = c.poll(now); out = c.handle(msg, now); out = c.cancel(op, now)
    op.done, op.result -> CommandResult(status, result, message, progress)

Why these rules (MAVLink command protocol, MAVSDK's MavlinkCommandSender): without an ACK within
`timeout` the command is re-sent, COMMAND_LONG with `confirmation` incremented (COMMAND_INT has no such
field and is re-sent unchanged), at most `retries` times.  An ACK with MAV_RESULT_IN_PROGRESS stops the
re-sends, reports `progress` (0-100) and waits up to `in_progress_timeout` for the next ACK.  Any other
result ends the command.  Several different commands may be in flight at once; a second identical
command (same id, same target) waits for the first.  `cancel` ends the wait locally and, if the codec
knows COMMAND_CANCEL (newer dialects; not pymavlink 2.4.50), tells the vehicle.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

from .items import mavlink

ACCEPTED, REJECTED, TIMEOUT, CANCELLED = "accepted", "rejected", "timeout", "cancelled"


def mav_result_name(code: int) -> str:
    e = mavlink.enums["MAV_RESULT"].get(code)
    return e.name if e else ("MAV_RESULT_CANCELLED" if code == 6 else f"MAV_RESULT({code})")


@dataclass(frozen=True)
class CommandResult:
    status: str
    result: int | None = None
    message: str = ""
    progress: int = 0

    @property
    def ok(self) -> bool:
        return self.status == ACCEPTED


@dataclass
class CommandOp:
    command: int
    msg: object = field(repr=False)
    on_progress: Callable[[int], None] | None = field(default=None, repr=False)
    result: CommandResult | None = None
    progress: int = 0
    attempts: int = 0
    deadline: float | None = None   # None: not sent yet
    in_progress: bool = False

    @property
    def done(self) -> bool:
        return self.result is not None


class CommandClient:
    def __init__(self, target: tuple[int, int] = (1, 1), sysid: int = 255, compid: int = 190, *,
                 timeout: float = 0.5, retries: int = 3, in_progress_timeout: float = 5.0):
        self.target, self.sysid, self.compid = target, sysid, compid
        self.timeout, self.retries, self.in_progress_timeout = timeout, retries, in_progress_timeout
        self._ops: list[CommandOp] = []

    def send_long(self, command: int, params: Sequence[float] = (), progress=None) -> CommandOp:
        p = (list(params) + [0.0] * 7)[:7]
        msg = mavlink.MAVLink_command_long_message(*self.target, command, 0, *p)
        return self._add(CommandOp(command, msg, progress))

    def send_int(self, command: int, frame: int, params: Sequence[float] = (), x: int = 0, y: int = 0,
                 z: float = 0.0, progress=None) -> CommandOp:
        p = (list(params) + [0.0] * 4)[:4]
        msg = mavlink.MAVLink_command_int_message(*self.target, frame, command, 0, 0, *p, x, y, z)
        return self._add(CommandOp(command, msg, progress))

    @property
    def busy(self) -> bool:
        return bool(self._ops)

    def _add(self, op: CommandOp) -> CommandOp:
        self._ops.append(op)
        return op

    def _active(self) -> list[CommandOp]:
        """The first op of each command id (later identical commands wait their turn)."""
        seen, out = set(), []
        for op in self._ops:
            if op.command not in seen:
                seen.add(op.command)
                out.append(op)
        return out

    def poll(self, now: float) -> list:
        out = []
        for op in self._active():
            if op.deadline is None or (now >= op.deadline and not op.in_progress and op.attempts <= self.retries):
                if op.attempts > 0 and op.msg.get_type() == "COMMAND_LONG":
                    op.msg.confirmation = min(op.attempts, 255)
                op.attempts += 1
                op.deadline = now + self.timeout
                out.append(op.msg)
            elif now >= op.deadline:
                what = "final ACK after IN_PROGRESS" if op.in_progress else f"COMMAND_ACK after {self.retries} retries"
                op.result = CommandResult(TIMEOUT, None, f"command {op.command}: timeout waiting for {what}",
                                          op.progress)
        self._reap()
        return out

    def handle(self, msg, now: float) -> list:
        if msg.get_type() != "COMMAND_ACK" or msg.get_srcSystem() != self.target[0]:
            return []
        if self.target[1] and msg.get_srcComponent() != self.target[1]:
            return []
        if msg.target_system not in (0, self.sysid):
            return []
        for op in self._active():
            if op.command == msg.command and op.deadline is not None:
                if msg.result == mavlink.MAV_RESULT_IN_PROGRESS:
                    op.in_progress = True
                    op.deadline = now + self.in_progress_timeout
                    if msg.progress <= 100 and msg.progress != op.progress:
                        op.progress = msg.progress
                        if op.on_progress:
                            op.on_progress(msg.progress)
                else:
                    status = ACCEPTED if msg.result == mavlink.MAV_RESULT_ACCEPTED else REJECTED
                    op.result = CommandResult(status, msg.result, f"command {op.command}: "
                                              f"{mav_result_name(msg.result)}", msg.progress)
                break
        self._reap()
        return []

    def cancel(self, op: CommandOp, now: float) -> list:
        if op.done:
            return []
        op.result = CommandResult(CANCELLED, None, f"command {op.command}: cancelled", op.progress)
        out = []
        cls = getattr(mavlink, "MAVLink_command_cancel_message", None)
        if cls is not None and op.deadline is not None:
            out.append(cls(*self.target, op.command))
        self._reap()
        return out

    def _reap(self) -> None:
        self._ops = [op for op in self._ops if not op.done]
