"""Mission progress of one UAV, sans-IO: MISSION_ITEM_REACHED / MISSION_CURRENT / position against its schedule.

    tr = Tracker(uav=2, schedule=decode_mission(...), times=(detect, handle, assess), deadlines={7: 120.0})
    events = tr.current(seq, t)          # MISSION_CURRENT: flying to item seq (everything before it is over)
    events = tr.arrived(position, t)     # a position report: at the current target's waypoint yet?
    events = tr.reached(seq, t)          # MISSION_ITEM_REACHED at mission time t
    tr.set_schedule(new_schedule)        # after the mission changed on the vehicle (re-download)

Everything comes from the target waypoints themselves (`waypoint_seq`), never from a metadata item:
ArduPilot never reports a DO_SEND_SCRIPT_MESSAGE item reached and its MISSION_CURRENT names only
navigation items, PX4 missions have no metadata items at all. Both autopilots send
MISSION_ITEM_REACHED for a waypoint when it *completes* (after its hold: ArduCopter's
verify_command callback, PX4's seq_reached), so the hold's start is the arrival at the waypoint
(within ARRIVAL_RADIUS of it while it is the current item), its end the waypoint reached or the
autopilot moving past it.

Each returned event is (kind, fields) in the recorder's vocabulary (swarmlink.record.events):
target_start when the UAV arrives at a target's waypoint, one `activity` per activity (fly, detect,
handle, assess) and `target_done` when its hold there ends. A visit that does not carry the assess
activity (work handed over after detection) ends its activities without a target_done. Seq numbers
are trusted only while the schedule is fresh: `stale()` stops attributing them until `set_schedule`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from swarmlink.mavlink.slackmeta import ASSESS, DETECT, HANDLE, MissionSchedule, MissionVisit

Event = tuple[str, dict]
# m: a waypoint counts as reached this close (ArduCopter's WPNAV_RADIUS default 200 cm, PX4's NAV_ACC_RAD 2 m)
ARRIVAL_RADIUS = 2.0


@dataclass
class Tracker:
    uav: int
    schedule: MissionSchedule | None
    times: tuple[float, float, float]                 # detect, handle, assess of this UAV's type
    deadlines: dict[int, float]
    owner: dict[int, int] = field(default_factory=dict)   # target -> planned UAV (target_done.owner)
    done: set[int] = field(default_factory=set)       # targets this tracker reported done (or ended)
    started: dict[int, float] = field(default_factory=dict)
    current_target: int | None = None
    seq: int = -1                                     # MISSION_CURRENT seq
    _fresh: bool = True
    _last_end: float = 0.0

    def set_schedule(self, schedule: MissionSchedule | None) -> None:
        self.schedule, self._fresh = schedule, True

    def stale(self) -> None:
        self._fresh = False

    @property
    def fresh(self) -> bool:
        return self._fresh and self.schedule is not None

    def remaining(self) -> list[MissionVisit]:
        """Visits not finished yet, in order (the current one included)."""
        if self.schedule is None:
            return []
        return [v for v in self.schedule.visits if v.target not in self.done]

    def visit_at(self, seq: int) -> MissionVisit | None:
        return self.schedule.at_seq(seq) if self.fresh else None

    # -- MAVLink events ------------------------------------------------------------------------
    def reached(self, seq: int, t: float) -> list[Event]:
        """MISSION_ITEM_REACHED: a target waypoint at or before `seq` has completed (its hold is over)."""
        if not self.fresh:
            return []
        out: list[Event] = []
        for v in self.schedule.visits:
            if v.target not in self.done and seq >= v.waypoint_seq:
                out += self._start(v, t) + self._finish(v, t)
        return out

    def current(self, seq: int, t: float) -> list[Event]:
        """MISSION_CURRENT: every visit whose target waypoint lies behind `seq` is over."""
        self.seq = seq
        if not self.fresh:
            return []
        out: list[Event] = []
        for v in self.schedule.visits:
            if v.target in self.done:
                continue
            if seq > v.waypoint_seq:
                out += self._start(v, t) + self._finish(v, t)
            elif v.first_seq <= seq <= v.waypoint_seq:
                self.current_target = v.target
        return out

    def arrived(self, position, t: float) -> list[Event]:
        """A position report: the hold starts when the vehicle is at its current target's waypoint."""
        if not self.fresh or position is None or self.current_target is None or self.current_target in self.started:
            return []
        v = self.schedule.at_seq(self.seq)
        if v is None or v.target != self.current_target or self.seq != v.waypoint_seq:
            return []
        if math.dist(position, v.position) > ARRIVAL_RADIUS:
            return []
        return self._start(v, t)

    # -- events --------------------------------------------------------------------------------
    def _start(self, v: MissionVisit, t: float) -> list[Event]:
        if v.target in self.started:
            return []
        self.started[v.target] = t
        self.current_target = v.target
        ev = [("target_start", {"time": t, "uav": self.uav, "target": v.target}),
              ("activity", {"time": t, "uav": self.uav, "target": v.target, "activity": "fly",
                            "start": min(self._last_end, t), "end": t})]
        return ev

    def _finish(self, v: MissionVisit, t: float) -> list[Event]:
        self.done.add(v.target)
        self._last_end = t
        arrival = self.started.get(v.target, t)
        out: list[Event] = []
        acts = [(name, dur) for name, bit, dur in zip(("detect", "handle", "assess"), (DETECT, HANDLE, ASSESS),
                                                       self.times) if v.meta.activities & bit]
        s = arrival
        for k, (name, dur) in enumerate(acts):
            e = t if k == len(acts) - 1 else min(s + dur, t)    # the last one absorbs any extra hold
            out.append(("activity", {"time": e, "uav": self.uav, "target": v.target, "activity": name,
                                     "start": s, "end": e}))
            s = e
        if v.meta.activities & ASSESS:
            deadline = self.deadlines.get(v.target, v.meta.deadline)
            out.append(("target_done", {"time": t, "uav": self.uav, "target": v.target, "deadline": deadline,
                                        "late": bool(t > deadline), "owner": self.owner.get(v.target),
                                        "planned_end": v.end}))
        if self.current_target == v.target:
            self.current_target = None
        return out
