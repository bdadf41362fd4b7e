"""One emulated autopilot's brain: modes, arming, flight behaviours and the AUTO mission executor.

Family-neutral: numbers and names come from the Personality. The body is one row of the Fleet
arrays; this object only sets goals and caps there and reacts to arrivals, timers and messages.
Mission transfer is swarmlink's sans-IO MissionServer; commands arrive through its CommandServer
(handlers in emulator/commands.py). Everything here runs on sim time `t`; replies go to `outbox`.
"""
from __future__ import annotations

import math

from swarmlink.geo import geodetic_to_enu
from swarmlink.mavlink.items import GLOBAL_FRAMES, LOCAL_FRAMES, MissionItem, mavlink as M
from swarmlink.mavlink.mission_server import CurrentChanged, MissionCleared, MissionReplaced, MissionServer

# Mission commands flown or executed; everything in USER_RANGE is ground-station metadata (no-op).
NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF, NAV_DELAY = 16, 17, 19, 20, 21, 22, 93
DO_JUMP, DO_CHANGE_SPEED = 177, 178
USER_RANGE = range(31000, 31015)       # WAYPOINT_USER_1..5, SPATIAL_USER_1..5, USER_1..5
KNOWN_NOOPS = {112, 113, 114, 115, 159, 176, 179, 181, 183, 189, 195, 197, 201, 203, 205, 206, 211, 214, 216}
LAND_ALT_LOW = 10.0                    # m: below this, descend at LAND_SPEED (ArduCopter)
MAX_RANGE = 100_000.0                  # m from the origin: farther goals are refused (keeps telemetry in range)
MAX_ALT = 10_000.0                     # m above the origin


class Vehicle:
    def __init__(self, index: int, spec, personality, fleet, packer, world):
        self.i, self.spec, self.p, self.fleet, self.packer, self.world = index, spec, personality, fleet, packer, world
        self.sysid = spec.sysid
        self.mission = MissionServer(spec.sysid, 1, capacity=world.capacity,
                                     item_timeout=personality.mission_item_timeout,
                                     retries=personality.mission_retries)
        self.params = {n: (float(v), t) for n, v, t in personality.params(spec)}
        self.param_names = [n for n, _, _ in personality.params(spec)]
        self.mode = personality.STABILIZE
        self.system_status = M.MAV_STATE_STANDBY
        self.failed = False
        self.link_down_until = -math.inf
        self.outbox: list = []                    # messages to send now (replies, events)
        self.home = tuple(float(c) for c in fleet.pos[index])
        self.cruise = spec.cruise_speed
        self.seq = 0                              # executing mission item
        self.mission_state = M.MISSION_STATE_NO_MISSION
        self.mission_t0: float | None = None      # sim time the mission first started (disturbance epoch)
        self.started = False
        self.landing = False
        self._legs: list = []
        self._done = None
        self._gen = 0
        self._jumps: dict[int, int] = {}
        self._hold_end = None                     # pending AUTO wait: (end time, generation)
        self._held_until = -math.inf
        self.events: list[str] = []               # notable events, for tests and logs

    # ---- state read by telemetry -------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return bool(self.fleet.armed[self.i])

    @property
    def airborne(self) -> bool:
        return bool(self.fleet.pos[self.i, 2] > 0.05)

    def heartbeat_msg(self):
        return M.MAVLink_heartbeat_message(self.p.mav_type, self.p.autopilot, self.p.base_mode(self.mode, self.armed),
                                           self.mode, self.system_status, 3)

    def mission_current_key(self):
        return (self.mission.current, len(self.mission.items()), self.mission_state, self.mode == self.p.AUTO)

    def mission_current_msg(self):
        return M.MAVLink_mission_current_message(self.mission.current, len(self.mission.items()),
                                                 self.mission_state, int(self.mode == self.p.AUTO))

    def landed_state(self) -> int:
        if not self.airborne:
            return M.MAV_LANDED_STATE_ON_GROUND
        return M.MAV_LANDED_STATE_LANDING if self.landing else M.MAV_LANDED_STATE_IN_AIR

    def say(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        self.events.append(text)
        self.outbox.append(M.MAVLink_statustext_message(severity, text.encode()[:50]))

    def param(self, name: str) -> float:
        return self.params[name][0]

    # ---- positions ---------------------------------------------------------------------------------
    def item_position(self, item: MissionItem, keep_alt: bool = False):
        """ENU goal of a mission item (or None for 'here'); lat/lon 0 means the current position."""
        here = self.fleet.pos[self.i]
        f = item.frame
        if f in GLOBAL_FRAMES:
            if item.x == 0 and item.y == 0:
                e, n = float(here[0]), float(here[1])
            else:
                e, n, _ = geodetic_to_enu(item.x / 1e7, item.y / 1e7, 0.0, *self.world.origin)
            if f in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT):
                u = item.z - self.world.origin[2]
            else:
                u = self.home[2] + item.z
        elif f in LOCAL_FRAMES:
            n, e, u = self.home[1] + item.x / 1e4, self.home[0] + item.y / 1e4, self.home[2] - item.z
        else:
            return None
        if keep_alt or (u <= self.home[2] and item.command == NAV_WAYPOINT and item.z == 0):
            u = float(here[2])
        return (e, n, max(u, 0.0))

    # ---- flying: a list of legs, each rest to rest -------------------------------------------------
    @staticmethod
    def valid_goal(goal) -> bool:
        return (goal is not None and all(math.isfinite(c) for c in goal) and abs(goal[0]) <= MAX_RANGE
                and abs(goal[1]) <= MAX_RANGE and 0.0 <= goal[2] <= MAX_ALT)

    def fly(self, legs, done=None) -> bool:
        """Fly `legs` [(goal, vmax)] in turn, then call done(t). False (and nothing changes) if a goal is unusable."""
        legs = [(g, v) for g, v in legs]
        if not all(self.valid_goal(g) and math.isfinite(v) and v > 0 for g, v in legs):
            self.say("Target out of range: ignored", M.MAV_SEVERITY_WARNING)
            return False
        self._gen += 1
        self._legs, self._done = legs, done
        self._next_leg()
        return True

    def _next_leg(self) -> None:
        if self._legs:
            goal, vmax = self._legs.pop(0)
            self.fleet.go(self.i, goal, vmax)
        else:
            done, self._done = self._done, None
            if done:
                done(self.world.now())

    def on_arrive(self, t: float) -> None:
        self._next_leg()

    def on_blocked(self, t: float) -> None:
        self.say("Obstacle ahead: stopped", M.MAV_SEVERITY_WARNING)

    def brake(self) -> None:
        self._gen += 1
        self._legs, self._done = [], None
        self.fleet.stop(self.i)
        self.landing = False

    def climb_speed(self) -> float:
        return self.param("WPNAV_SPEED_UP") / 100.0

    def descent_legs(self, e: float, n: float, z: float):
        legs = []
        if z > LAND_ALT_LOW:
            legs.append(((e, n, LAND_ALT_LOW), self.param("WPNAV_SPEED_DN") / 100.0))
        legs.append(((e, n, 0.0), max(self.param("LAND_SPEED") / 100.0, 0.1)))
        return legs

    def land_here(self, done=None) -> None:
        here = self.fleet.pos[self.i]
        self.fly(self.descent_legs(float(here[0]), float(here[1]), float(here[2])), lambda t: self._touchdown(t, done))
        self.landing = True

    def _touchdown(self, t: float, done) -> None:
        self.landing = False
        self.disarm("landed")
        if done:
            done(t)

    def rtl(self, done=None) -> None:
        here = self.fleet.pos[self.i]
        alt = max(float(here[2]), self.home[2] + self.param("RTL_ALT") / 100.0)
        speed = self.param("RTL_SPEED") / 100.0 or self.cruise
        legs = []
        if alt > here[2] + 0.01:
            legs.append(((float(here[0]), float(here[1]), alt), self.climb_speed()))
        legs.append(((self.home[0], self.home[1], alt), speed))
        legs += self.descent_legs(self.home[0], self.home[1], alt)

        def landed(t):
            self.landing = False
            self._touchdown(t, done)
        self.fly(legs, landed)

    # ---- arming and modes --------------------------------------------------------------------------
    def can_arm(self) -> str | None:
        if self.failed:
            return "vehicle failed"
        if self.fleet.battery_fraction()[self.i] < 0.05:
            return "battery low"
        if self.mode == self.p.AUTO and int(self.param("AUTO_OPTIONS")) & 1:
            return None
        if self.mode not in self.p.armable:
            return f"mode {self.p.mode_name(self.mode)} not armable"
        return None

    def arm(self) -> str | None:
        if self.armed:
            return None
        why = self.can_arm()
        if why:
            self.say(f"Arm: {why}", M.MAV_SEVERITY_CRITICAL)
            return why
        self.fleet.armed[self.i] = True
        self.system_status = M.MAV_STATE_ACTIVE
        self.events.append("armed")
        if self.mode == self.p.AUTO:
            self.start_mission()
        return None

    def disarm(self, why: str = "") -> None:
        if not self.armed:
            return
        self.fleet.armed[self.i] = False
        self.system_status = M.MAV_STATE_STANDBY
        self._gen += 1
        self._legs, self._done = [], None
        self.fleet.moving[self.i] = False
        self.fleet.vel[self.i] = 0.0
        self.fleet.pos[self.i, 2] = 0.0
        self.say(f"Disarming motors{': ' + why if why else ''}")

    def set_mode(self, mode: int) -> str | None:
        """Switch flight mode; returns why not, or None."""
        if mode not in self.p.supported:
            return f"mode {mode} not supported"
        if mode == self.p.AUTO and not self._has_nav():
            return "no mission"
        self.mode = mode
        self._hold_end = None
        if mode == self.p.AUTO:
            if self.armed:
                self.start_mission()
        elif mode == self.p.RTL:
            if self.armed and self.airborne:
                self.rtl()
        elif mode == self.p.LAND:
            if self.armed and self.airborne:
                self.land_here()
        elif self.airborne:
            self.brake()
        if mode != self.p.AUTO and self.started and self.mission_state == M.MISSION_STATE_ACTIVE:
            self.mission_state = M.MISSION_STATE_PAUSED
        return None

    # ---- the AUTO mission --------------------------------------------------------------------------
    def _first_seq(self) -> int:
        return 1 if self.p.home_is_item0 and len(self.mission.items()) > 1 else 0

    def _has_nav(self) -> bool:
        return len(self.mission.items()) > self._first_seq()

    def start_mission(self, seq: int | None = None) -> None:
        t = self.world.now()
        if self.mission_t0 is None:
            self.mission_t0 = t
            self.world.mission_started(self, t)
        self.started = True
        if seq is None:
            seq = self.mission.current
            if self.mission_state == M.MISSION_STATE_COMPLETE:
                seq = 0
        self.execute(max(seq, self._first_seq()))

    def execute(self, seq: int) -> None:
        """Run mission items from `seq` until one takes time (a flight or a wait) or the mission ends."""
        items = self.mission.items()
        for _ in range(len(items) + 16):          # bounds a chain of DO items (and DO_JUMP loops)
            if seq >= len(items):
                self._mission_done()
                return
            self.seq = seq
            changed = seq != self.mission.current or self.mission_state != M.MISSION_STATE_ACTIVE
            self.mission.set_current(seq)
            self.mission_state = M.MISSION_STATE_ACTIVE
            if changed:                           # ArduPilot announces a new current item at once
                self.outbox.append(self.mission_current_msg())
            item = items[seq]
            nxt = self._start_item(item)
            if nxt is None:
                return                            # the item is in progress
            seq = nxt
        self.say("Mission: DO_JUMP loop without a NAV item", M.MAV_SEVERITY_WARNING)
        self.brake()

    def _reached(self, seq: int) -> None:
        self.outbox.append(M.MAVLink_mission_item_reached_message(seq))

    def _mission_done(self) -> None:
        self.mission_state = M.MISSION_STATE_COMPLETE
        self.say("Mission complete")
        if self.airborne and not self._legs and self._done is None:
            self.brake()

    def _after(self, item: MissionItem, hold: float):
        """When the flight to `item` ends: report it, wait `hold` s, continue (unless superseded)."""
        def arrived(t):
            self._reached(item.seq)
            if hold > 0:
                self._wait(t + hold, item.seq + 1)
            else:
                self.execute(item.seq + 1)
        return arrived

    def _wait(self, until: float, then: int) -> None:
        self._gen += 1
        gen = self._gen
        self._hold_end = (until, gen, then)

        def wake(t):
            if self._gen == gen and self.mode == self.p.AUTO:
                self._hold_end = None
                self.execute(then)
        self.world.schedule(until, wake)

    def extend_wait(self, by: float) -> None:
        """A 'hold' disturbance also stops the clock of a waypoint's work."""
        if self._hold_end is not None:
            until, gen, then = self._hold_end
            if gen == self._gen:
                self._wait(until + by, then)

    def _start_item(self, item: MissionItem) -> int | None:
        c = item.command
        if c in (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM):
            goal = self.item_position(item)
            hold = max(item.param1, 0.0) if c != NAV_LOITER_UNLIM else math.inf
            arrived = self._after(item, hold if math.isfinite(hold) else 0.0)
            if c == NAV_LOITER_UNLIM:
                arrived = lambda t: self._reached(item.seq)  # noqa: E731 - stays until told otherwise
            if not self.fly([(goal or tuple(float(c) for c in self.fleet.pos[self.i]), self.cruise)], arrived):
                return item.seq + 1
            return None
        if c == NAV_TAKEOFF:
            here = self.fleet.pos[self.i]
            alt = self.home[2] + item.z if item.frame not in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) \
                else item.z - self.world.origin[2]
            if here[2] >= alt - 0.1:
                self._reached(item.seq)
                return item.seq + 1
            arrived = self._after(item, 0.0)
            if not self.fly([((float(here[0]), float(here[1]), alt), self.climb_speed())], arrived):
                return item.seq + 1
            return None
        if c == NAV_LAND:
            goal = self.item_position(item, keep_alt=True)
            here = self.fleet.pos[self.i]
            legs = [] if goal is None or (abs(goal[0] - here[0]) < 0.1 and abs(goal[1] - here[1]) < 0.1) \
                else [(goal, self.cruise)]
            e, n = (goal[0], goal[1]) if goal else (float(here[0]), float(here[1]))
            legs += self.descent_legs(e, n, float(here[2]))
            if not self.fly(legs, lambda t: self._touchdown(t, lambda t2: (self._reached(item.seq), self._mission_done()))):
                return item.seq + 1
            self.landing = True
            return None
        if c == NAV_RTL:
            self.rtl(lambda t: (self._reached(item.seq), self._mission_done()))
            return None
        if c == NAV_DELAY:
            self._reached(item.seq)
            self._wait(self.world.now() + max(item.param1, 0.0), item.seq + 1)
            return None
        if c == DO_CHANGE_SPEED:
            if item.param2 > 0:
                self.cruise = float(item.param2)
            self._reached(item.seq)
            return item.seq + 1
        if c == DO_JUMP:
            self._reached(item.seq)
            target, repeat = int(item.param1), int(item.param2)
            done = self._jumps.get(item.seq, 0)
            if repeat < 0 or done < repeat:
                self._jumps[item.seq] = done + 1
                return target
            return item.seq + 1
        if c in USER_RANGE or c in KNOWN_NOOPS:
            self._reached(item.seq)
            return item.seq + 1
        self.say(f"Mission: skipping unknown command {c} (item {item.seq})", M.MAV_SEVERITY_WARNING)
        return item.seq + 1

    # ---- mission events from the GCS ---------------------------------------------------------------
    def mission_events(self) -> None:
        for ev in self.mission.pop_events():
            if isinstance(ev, MissionReplaced) and ev.mission_type == M.MAV_MISSION_TYPE_MISSION:
                self._jumps.clear()
                n = len(ev.items)
                if self.mode == self.p.AUTO and self.armed and self.started:
                    self.execute(min(max(self.seq, self._first_seq()), n))
                else:
                    self.mission_state = M.MISSION_STATE_NOT_STARTED
                    self.mission.set_current(0)
            elif isinstance(ev, MissionCleared) and ev.mission_type in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_ALL):
                self.mission_state = M.MISSION_STATE_NO_MISSION
                if self.mode == self.p.AUTO and self.airborne:
                    self.brake()
            elif isinstance(ev, CurrentChanged):
                if self.mode == self.p.AUTO and self.armed and self.started:
                    self.execute(max(ev.seq, self._first_seq()))
                elif self.mission_state == M.MISSION_STATE_COMPLETE:
                    self.mission_state = M.MISSION_STATE_NOT_STARTED
