"""The AUTO mission executor of one emulated vehicle: runs the stored mission item by item.

Family-neutral; where autopilots differ the personality answers: which item is first (ArduPilot's
item 0 is home), whether an item becomes MISSION_CURRENT (ArduPilot: navigation commands only),
when MISSION_ITEM_REACHED goes out (ArduPilot and PX4: when the item completes, after its hold; the
compatibility personality: on arrival), whether a DO item is reported at all, whether a landed
vehicle must climb first (PX4 inserts a take-off), and what happens at the end.
"""
from __future__ import annotations

import math

from swarmlink.mavlink.autopilots import MISSION
from swarmlink.mavlink.items import MissionItem, mavlink as M
from swarmlink.mavlink.mission_server import CurrentChanged, MissionCleared, MissionReplaced

# Mission commands flown or executed; everything in USER_RANGE is ground-station metadata (no-op).
NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF, NAV_DELAY = 16, 17, 19, 20, 21, 22, 93
DO_JUMP, DO_CHANGE_SPEED = 177, 178
USER_RANGE = range(31000, 31015)       # WAYPOINT_USER_1..5, SPATIAL_USER_1..5, USER_1..5
KNOWN_NOOPS = {112, 113, 114, 115, 159, 176, 179, 181, 183, 189, 195, 197, 201, 203, 205, 206, 211, 214, 216, 217}


class AutoMission:
    def __init__(self, vehicle):
        self.v = vehicle
        self.seq = 0                              # executing mission item
        self.state = M.MISSION_STATE_NO_MISSION
        self.t0: float | None = None              # sim time the mission first started (disturbance epoch)
        self.started = False
        self.paused = False                       # DO_PAUSE_CONTINUE (ArduCopter)
        self.reached_any = False                  # an item of this mission was reached (PX4's seq_reached >= 0)
        self._jumps: dict[int, int] = {}
        self._hold_end = None                     # pending wait: (end time, generation, next seq)
        self._reached_repeat: list = []           # [seq, times left] (PX4 re-sends REACHED)

    @property
    def mission(self):
        return self.v.mission

    def first_seq(self) -> int:
        return self.v.p.ap.first_item(len(self.mission.items())) if self.v.p.ap.home_item else 0

    def has_nav(self) -> bool:
        return len(self.mission.items()) > self.first_seq()

    def _in_mission(self) -> bool:
        return self.v.kind == MISSION

    # ---- start, stop -------------------------------------------------------------------------------
    def start(self, seq: int | None = None) -> None:
        v = self.v
        t = v.world.now()
        if self.t0 is None:
            self.t0 = t
            v.world.mission_started(v, t)
        self.started = True
        self.paused = False
        if seq is None:
            seq = self.mission.current
            if self.state == M.MISSION_STATE_COMPLETE:
                seq = 0
        self.execute(max(seq, self.first_seq()))

    def cancel_wait(self) -> None:
        self._hold_end = None

    def left_mission(self, was_mission: bool) -> None:
        if self.started and self.state == M.MISSION_STATE_ACTIVE:
            self.state = M.MISSION_STATE_PAUSED

    def pause(self) -> bool:
        """Stop where it is, resume later at the same item (ArduCopter's DO_PAUSE_CONTINUE 0)."""
        if not (self._in_mission() and self.v.armed and self.v.airborne and self.v.flying()) or self.paused:
            return False
        self.v.brake()
        self.paused = True
        self.state = M.MISSION_STATE_PAUSED
        return True

    def resume(self) -> bool:
        if not (self.paused and self._in_mission()):
            return False
        self.paused = False
        self.execute(self.seq)
        return True

    # ---- running items -------------------------------------------------------------------------------
    def execute(self, seq: int) -> None:
        """Run mission items from `seq` until one takes time (a flight or a wait) or the mission ends."""
        v, p = self.v, self.v.p
        items = self.mission.items()
        for _ in range(len(items) + 16):          # bounds a chain of DO items (and DO_JUMP loops)
            if seq >= len(items):
                self._done()
                return
            self.seq = seq
            item = items[seq]
            changed = False
            if p.tracks_current(item.command):
                changed = seq != self.mission.current or self.state != M.MISSION_STATE_ACTIVE
                self.mission.set_current(seq)
            self.state = M.MISSION_STATE_ACTIVE
            if changed and p.announce_current:    # ArduPilot-compat and PX4 announce a new current item at once
                v.outbox.append(v.mission_current_msg())
            nxt = self._start_item(item)
            if nxt is None:
                return                            # the item is in progress
            seq = nxt
        v.say("Mission: DO_JUMP loop without a NAV item", M.MAV_SEVERITY_WARNING)
        v.brake()

    def reached(self, item: MissionItem) -> None:
        p = self.v.p
        self.reached_any = True
        if p.reports_reached(item.command):
            self.v.outbox.append(M.MAVLink_mission_item_reached_message(item.seq))
            if p.reached_repeats:
                self._reached_repeat = [item.seq, p.reached_repeats]

    def repeat_reached(self) -> list:
        """With each MISSION_CURRENT: the last REACHED again, a few times (PX4's mission manager)."""
        r = self._reached_repeat
        if not r or r[1] <= 0:
            return []
        r[1] -= 1
        return [M.MAVLink_mission_item_reached_message(r[0])]

    def _done(self) -> None:
        self.state = M.MISSION_STATE_COMPLETE
        self.v.p.on_mission_done(self.v)

    def _after(self, item: MissionItem, hold: float):
        """When the flight to `item` ends: report it (before or after its hold), wait, continue."""
        before = self.v.p.reached_before_hold

        def arrived(t):
            if before or hold <= 0:
                self.reached(item)
            if hold > 0:
                self._wait(t + hold, item.seq + 1, None if before else item)
            else:
                self.execute(item.seq + 1)
        return arrived

    def _wait(self, until: float, then: int, report: MissionItem | None = None) -> None:
        v = self.v
        v.gen += 1
        gen = v.gen
        self._hold_end = (until, gen, then, report)

        def wake(t):
            if v.gen == gen and self._in_mission():
                self._hold_end = None
                if report is not None:
                    self.reached(report)
                self.execute(then)
        v.world.schedule(until, wake)

    def extend_wait(self, by: float) -> None:
        """A 'hold' disturbance also stops the clock of a waypoint's work."""
        if self._hold_end is not None:
            until, gen, then, report = self._hold_end
            if gen == self.v.gen:
                self._wait(until + by, then, report)

    def _start_item(self, item: MissionItem) -> int | None:
        v = self.v
        c = item.command
        if v.p.takeoff_before(v, item):           # PX4 on the ground: a vertical take-off first
            up = max(v.home[2] + v.p.takeoff_altitude(v), (v.item_position(item) or v.here())[2])
            if v.climb_to(up, lambda t: self.execute(item.seq)):
                return None
        if c in (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM):
            goal = v.item_position(item)
            hold = max(item.param1, 0.0) if c != NAV_LOITER_UNLIM else math.inf
            arrived = self._after(item, hold if math.isfinite(hold) else 0.0)
            if c == NAV_LOITER_UNLIM:
                arrived = lambda t: self.reached(item) if v.p.reached_before_hold else None  # noqa: E731 - stays
            if not v.fly([(goal or v.here(), v.cruise)], arrived):
                return item.seq + 1
            return None
        if c == NAV_TAKEOFF:
            here = v.here()
            alt = v.home[2] + item.z if item.frame not in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) \
                else item.z - v.world.origin[2]
            if here[2] >= alt - 0.1:
                self.reached(item)
                return item.seq + 1
            if not v.climb_to(alt, self._after(item, 0.0)):
                return item.seq + 1
            return None
        if c == NAV_LAND:
            goal = v.item_position(item, keep_alt=True)
            here = v.here()
            legs = [] if goal is None or (abs(goal[0] - here[0]) < 0.1 and abs(goal[1] - here[1]) < 0.1) \
                else [(goal, v.cruise)]
            e, n = (goal[0], goal[1]) if goal else (here[0], here[1])
            legs += v.descent_legs(e, n, here[2])
            if not v.fly(legs, lambda t: v.touchdown(t, lambda t2: (self.reached(item), self._done()))):
                return item.seq + 1
            v.landing = True
            return None
        if c == NAV_RTL:
            v.rtl(lambda t: (self.reached(item), self._done()))
            return None
        if c == NAV_DELAY:
            self.reached(item)
            self._wait(v.world.now() + max(item.param1, 0.0), item.seq + 1)
            return None
        if c == DO_CHANGE_SPEED:
            if item.param2 > 0:
                v.cruise = float(item.param2)
            self.reached(item)
            return item.seq + 1
        if c == DO_JUMP:
            self.reached(item)
            target, repeat = int(item.param1), int(item.param2)
            done = self._jumps.get(item.seq, 0)
            if repeat < 0 or done < repeat:
                self._jumps[item.seq] = done + 1
                return target
            return item.seq + 1
        if c in USER_RANGE or c in KNOWN_NOOPS:
            self.reached(item)
            return item.seq + 1
        v.say(f"Mission: skipping unknown command {c} (item {item.seq})", M.MAV_SEVERITY_WARNING)
        return item.seq + 1

    # ---- mission events from the GCS ---------------------------------------------------------------
    def mission_events(self) -> None:
        v = self.v
        for ev in self.mission.pop_events():
            if isinstance(ev, MissionReplaced) and ev.mission_type == M.MAV_MISSION_TYPE_MISSION:
                v.store.received(ev.complete)
                self._jumps.clear()
                self.reached_any = False
                n = len(self.mission.items())
                if self._in_mission() and v.armed and self.started:
                    self.execute(min(max(self.seq, self.first_seq()), n))
                else:
                    self.state = M.MISSION_STATE_NOT_STARTED
                    self.mission.set_current(0)
            elif isinstance(ev, MissionCleared) and ev.mission_type in (M.MAV_MISSION_TYPE_MISSION,
                                                                        M.MAV_MISSION_TYPE_ALL):
                v.store.committed()
                self.reached_any = False
                self.state = M.MISSION_STATE_NO_MISSION
                if self._in_mission() and v.airborne:
                    v.brake()
            elif isinstance(ev, CurrentChanged):
                if self._in_mission() and v.armed and self.started:
                    self.execute(max(ev.seq, self.first_seq()))
                elif self.state == M.MISSION_STATE_COMPLETE:
                    self.state = M.MISSION_STATE_NOT_STARTED
