"""The fleet runtime's bus side: what it hears from agents and operators, and the status it publishes.

Heard (Operator.poll, from inboxes on the runtime's own thread, so no locks): the agents'
collaboration messages (turned into run events, groundstation.fleet.events; fed to the target adds'
offers; a handover means the missions involved are read again), their UavState (the agent column of
the status table), the Sidecar of a mission an agent uploaded (MissionSidecar, to MissionOps: the
ground station decodes that vehicle's read-back with it), a TargetDone the fleet did not see, and
operator commands (`swarm command`, `swarm target add`) on gcs/command/<uav>, each answered by a
CommandReply on gcs/reply/<id>.
Published (StatusBoard.publish): GcsStatus on gcs/status and the full table (FleetStatus) on
gcs/status/fleet; the last table is also served there to a get (`swarm status`), with its age.
"""
from __future__ import annotations

import time
from enum import StrEnum
from typing import TYPE_CHECKING, Any, Callable

from groundstation.fleet.events import CollabEvents
from groundstation.fleet.messages import CommandReply, FleetRow, FleetStatus, reply_key, status_key
from groundstation.fleet.state import LinkState
from swarmlink.bus import keys as bus_keys
from swarmlink.bus import messages as bus_messages
from swarmlink.bus.messages import GcsCommand, GcsStatus, MissionSidecar, UavState
from swarmlink.collab.messages import COLLAB_TYPES, HelpAck, TargetDone, Transition
from swarmlink.rejections import rejection_summary

if TYPE_CHECKING:
    from groundstation.fleet.adds import TargetAdds
    from groundstation.fleet.missionops import MissionOps
    from groundstation.fleet.progress import Progress
    from groundstation.fleet.state import MissionClock, RunLog, RunStatus, Targets, Vehicles


class OperatorCommand(StrEnum):
    """The operator commands (GcsCommand.command)."""
    PAUSE = "pause"
    RESUME = "resume"
    RTL = "rtl"
    LAND = "land"
    ADD_TARGET = "add_target"


# what each operator command asks of a vehicle, in its autopilot's own way (the seam's pause / resume /
# rtl / land: ArduCopter LOITER / AUTO / NAV_RETURN_TO_LAUNCH / NAV_LAND, PX4 AUTO.LOITER / AUTO.MISSION ...)
MODE_COMMANDS = {OperatorCommand.PAUSE: "pause", OperatorCommand.RESUME: "resume", OperatorCommand.RTL: "rtl",
                 OperatorCommand.LAND: "land"}


class Operator:
    def __init__(self, bus, mission: str, vehicles: Vehicles, log: RunLog, clock: MissionClock, adds: TargetAdds,
                 progress: Progress, missions: MissionOps):
        self.bus, self.mission, self.vehicles, self.log, self.clock = bus, mission, vehicles, log, clock
        self.adds, self.progress, self.missions = adds, progress, missions
        self.collab = CollabEvents()
        self._subs = []
        self.inboxes = []
        for key, types in ((bus_keys.collab_all(mission), COLLAB_TYPES),
                           (f"{bus_keys.mission_prefix(mission)}/uav/*/event", COLLAB_TYPES),
                           (bus_keys.all_claims(mission), COLLAB_TYPES),
                           (bus_keys.all_states(mission), (UavState,)),
                           (bus_keys.all_sidecars(mission), (MissionSidecar,)),
                           (bus_keys.gcs(mission, "command", "*"), (GcsCommand,))):
            q, s = bus.inbox(key, types)
            self.inboxes.append(q)
            self._subs.append(s)
        self.replies: list[CommandReply] = []
        self._answered: dict[str, CommandReply] = {}     # request id -> reply (operators resend until answered)

    def close(self) -> None:
        for s in self._subs:
            s.close()

    # -- inputs --------------------------------------------------------------------------------
    def poll(self) -> None:
        for q in self.inboxes:
            while not q.empty():
                _, m = q.get_nowait()
                self._message(m)

    def _message(self, m: Any) -> None:
        if isinstance(m, UavState):
            v = self.vehicles.get(m.uav)
            if v is not None:
                v.agent_state, v.slack = m.mode, m.slack
            return
        if isinstance(m, GcsCommand):
            self._command(m)
            return
        if isinstance(m, MissionSidecar):
            self.missions.take_sidecar(m.uav, m.sidecar)
            return
        self.adds.feed(m)                              # targets the ground station offered
        for kind, fields in self.collab.feed(m):
            self.log.event(kind, **fields)
        if isinstance(m, HelpAck) and m.accepted:
            for u in (m.helper, m.requester):          # their missions change: read them again
                self.missions.reread(u)
        elif isinstance(m, Transition) and m.event == "handed_over":
            self.missions.reread(m.uav)
        elif isinstance(m, TargetDone):
            self.progress.done_elsewhere(m.uav, m.target, m.time)

    def _reply(self, req_id: str, ok: bool, text: str) -> None:
        r = CommandReply(id=req_id, ok=ok, text=text, time=self.clock.now())
        self.replies.append(r)
        if req_id:
            self._answered[req_id] = r
        self.log.say(f"operator command {req_id}: {'ok' if ok else 'refused'}: {text}", "info" if ok else "warning")
        if req_id:
            self.bus.publish(reply_key(self.mission, req_id), r)

    def _command(self, c: GcsCommand) -> None:
        rid = str(c.args.get("id", ""))
        if rid in self._answered:                      # a resend: answer again, act once
            self.bus.publish(reply_key(self.mission, rid), self._answered[rid])
            return
        if c.command in MODE_COMMANDS:
            which = [v for v in self.vehicles.alive() if c.uav in (0, v.uav)]
            if not which:
                return self._reply(rid, False, f"no live UAV {c.uav}")
            way = MODE_COMMANDS[OperatorCommand(c.command)]
            whats = []
            for v in which:
                cmd = getattr(v.link.autopilot, way)()
                v.link.commands.send_long(cmd.command, cmd.params)
                whats.append(cmd.what)
            text = ", ".join(sorted(set(whats)))
            return self._reply(rid, True, f"{c.command}: UAV {', '.join(str(v.uav) for v in which)} -> {text}")
        if c.command == OperatorCommand.ADD_TARGET:
            # re-planned or offered to the swarm, whichever keeps every deadline (groundstation.fleet.adds)
            return self.adds.add_target(rid, c.args, lambda ok, text: self._reply(rid, ok, text))
        return self._reply(rid, False, f"unknown command {c.command!r}")


class StatusBoard:
    """The run's status table (FleetStatus fields): what the live view renders and the bus carries.

    Each publication is also kept, encoded, and served to `swarm status`'s get on the same key from
    Zenoh's own thread (Bus.serve), with its age in wall s as the reply's attachment: a user's question
    is then answered at once, even in the middle of a long loop turn, instead of waiting for the loop's
    next publication (seconds apart on a loaded machine)."""

    def __init__(self, mission: str, run: RunStatus, clock: MissionClock, targets: Targets, vehicles: Vehicles,
                 tally, recorder=None, bus=None, wall: Callable[[], float] = time.monotonic):
        self.mission, self.run, self.clock, self.targets, self.vehicles = mission, run, clock, targets, vehicles
        self.tally, self.recorder, self.bus, self.wall = tally, recorder, bus, wall
        self._last: tuple[bytes, float] | None = None     # (encoded FleetStatus, wall s): one tuple, swapped whole
        self._served = bus.serve(status_key(mission), self._answer) if bus is not None else None

    def _answer(self) -> tuple[bytes, bytes] | None:
        """The last publication and its age (on Zenoh's thread: reads one attribute, takes no lock)."""
        last = self._last
        if last is None:
            return None
        return last[0], f"{max(0.0, self.wall() - last[1]):.3f}".encode()

    def close(self) -> None:
        if self._served is not None:
            self._served.close()

    def snapshot(self) -> dict:
        """The FleetStatus fields of the run now, as a dict."""
        s = self.tally.summary("", 0)
        tg = self.targets
        return {"mission": self.mission, "time": round(self.clock.now(), 2), "state": self.run.state.value,
                "targets": len(tg.deadlines), "targets_completed": len(tg.done), "late_targets": tg.late(),
                "rows": tuple(self.rows()), "collaboration_requests": s["collaboration_requests"],
                "collaborations_granted": s["collaborations_granted"],
                "mcap": self.recorder.path if self.recorder is not None else "",
                "rejected": rejection_summary({u: v.link for u, v in self.vehicles.items()}, self.bus)}

    def rows(self) -> list[dict]:
        """One FleetRow (as a dict) per UAV: what the live view and `swarm status` print."""
        rows = []
        tg = self.targets
        for v in self.vehicles.values():
            tr = v.tracker
            tgt = tr.current_target
            pos = v.link.position or (0.0, 0.0, 0.0)
            row = FleetRow(uav=v.uav, mode=v.link.mode_name, position=tuple(round(x, 1) for x in pos), target=tgt,
                           deadline=tg.deadlines.get(tgt) if tgt is not None else None,
                           slack=None if v.slack is None else round(v.slack, 1), agent=v.agent_state,
                           link=(LinkState.LOST if v.lost else LinkState.UP).value,
                           done=sum(1 for e in tg.done.values() if e["uav"] == v.uav),
                           remaining=len([x for x in tr.remaining() if x.target not in tg.done]),
                           loss=round(v.link.link.loss(*v.link.target), 4), resends=v.link.mission.resent)
            rows.append({k: getattr(row, k) for k in row.__dataclass_fields__})
        return rows

    def publish(self) -> None:
        """GcsStatus and FleetStatus on the bus (nothing without one)."""
        if self.bus is None:
            return
        snap = self.snapshot()
        try:
            self.bus.publish(bus_keys.gcs(self.mission, "status"),
                             GcsStatus(time=snap["time"], vehicles=len(snap["rows"]),
                                       targets_completed=snap["targets_completed"],
                                       late_targets=snap["late_targets"], state=snap["state"]))
            payload = bus_messages.encode(FleetStatus(**snap))
            self._last = (payload, self.wall())
            self.bus.publish_raw(status_key(self.mission), payload)
        except Exception:                          # a closed bus at shutdown
            pass


def status_snapshot(fleet) -> dict:
    """The FleetStatus fields of a running Fleet (groundstation.fleet.runtime), as `swarm run`'s live view wants."""
    return fleet.snapshot()
