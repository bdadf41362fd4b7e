"""One emulated autopilot's brain: modes, arming and flight behaviours.

Family-neutral: numbers, names and rules come from the Personality (emulator.personalities), which is
built on the swarmlink autopilot seam. The body is one row of the Fleet arrays; this object only sets
goals and caps there and reacts to arrivals, timers and messages. The AUTO mission executor is
emulator.auto; mission transfer is swarmlink's sans-IO MissionServer, whose store follows the
personality's storage rules (emulator.store); commands arrive through its CommandServer (handlers in
emulator/commands.py and the personality). Everything runs on sim time `t`; replies go to `outbox`.
"""
from __future__ import annotations

import math

from swarmlink.geo import geodetic_to_enu
from swarmlink.mavlink.autopilots import GUIDED, HOLD, LAND, MANUAL, MISSION, RTL, TAKEOFF
from swarmlink.mavlink.items import GLOBAL_FRAMES, LOCAL_FRAMES, MissionItem, mavlink as M
from swarmlink.mavlink.mission_server import MissionServer

from .auto import AutoMission, NAV_WAYPOINT
from .store import MissionStore

LAND_ALT_LOW = 10.0                    # m: below this, descend at LAND_SPEED (ArduCopter)
MAX_RANGE = 100_000.0                  # m from the origin: farther goals are refused (keeps telemetry in range)
MAX_ALT = 10_000.0                     # m above the origin


class Vehicle:
    def __init__(self, index: int, spec, personality, fleet, packer, world):
        self.i, self.spec, self.p, self.fleet, self.packer, self.world = index, spec, personality, fleet, packer, world
        self.sysid = spec.sysid
        self.store = MissionStore(self, personality.storage)
        self.mission = MissionServer(spec.sysid, 1, capacity=personality.storage.capacity,
                                     item_timeout=personality.mission_item_timeout,
                                     retries=personality.mission_retries, frames=personality.mission_frames,
                                     validate=self.store.check, request_float=personality.mission_request_float,
                                     rules=personality.storage.upload_rules)
        self.params = {n: (float(v), t) for n, v, t in personality.params(spec)}
        self.param_names = [n for n, _, _ in personality.params(spec)]
        self.mode = personality.boot_mode
        self.failed = False
        self.link_down_until = -math.inf
        self.outbox: list = []                    # messages to send now (replies, events)
        self.home = tuple(float(c) for c in fleet.pos[index])
        self.cruise = spec.cruise_speed
        self.landing = False
        self.gen = 0                              # bumped by every new flight order: stale callbacks see it
        self._legs: list = []
        self._done = None
        self.events: list[str] = []               # notable events, for tests and logs
        self.auto = AutoMission(self)

    # ---- state read by telemetry and tests ---------------------------------------------------------
    @property
    def armed(self) -> bool:
        return bool(self.fleet.armed[self.i])

    @property
    def airborne(self) -> bool:
        return bool(self.fleet.pos[self.i, 2] > 0.05)

    @property
    def kind(self) -> str | None:
        return self.p.kind(self.mode)

    @property
    def system_status(self) -> int:
        return self.p.system_status(self)

    # the mission executor's state, where telemetry, core and tests have always read it
    @property
    def mission_state(self) -> int:
        return self.auto.state

    @property
    def started(self) -> bool:
        return self.auto.started

    @property
    def mission_t0(self):
        return self.auto.t0

    @property
    def seq(self) -> int:
        return self.auto.seq

    def extend_wait(self, by: float) -> None:
        self.auto.extend_wait(by)

    def mission_events(self) -> None:
        self.auto.mission_events()

    def heartbeat_msg(self):
        return M.MAVLink_heartbeat_message(self.p.mav_type, self.p.autopilot, self.p.base_mode(self.mode, self.armed),
                                           self.mode, self.system_status, 3)

    def mission_current_key(self):
        return self.p.mission_current_key(self)

    def mission_current_msg(self):
        return self.p.mission_current_msg(self)

    def landed_state(self) -> int:
        if not self.airborne:
            return M.MAV_LANDED_STATE_ON_GROUND
        return M.MAV_LANDED_STATE_LANDING if self.landing else M.MAV_LANDED_STATE_IN_AIR

    def say(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        self.events.append(text)
        self.outbox.append(M.MAVLink_statustext_message(severity, text.encode()[:50]))

    def param(self, name: str) -> float:
        return self.params[name][0]

    def here(self) -> tuple[float, float, float]:
        return tuple(float(c) for c in self.fleet.pos[self.i])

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
        self.gen += 1
        self._legs, self._done = legs, done
        self._next_leg()
        return True

    def flying(self) -> bool:
        """True while a flight order is in progress."""
        return bool(self._legs) or self._done is not None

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
        self.gen += 1
        self._legs, self._done = [], None
        self.fleet.stop(self.i)
        self.landing = False

    def climb_speed(self) -> float:
        return self.p.climb_speed(self)

    def climb_to(self, up: float, done=None) -> bool:
        """Climb straight up to `up` m (ENU) where the vehicle is: a take-off."""
        e, n, _ = self.here()
        return self.fly([((e, n, up), self.climb_speed())], done)

    def descent_legs(self, e: float, n: float, z: float):
        legs = []
        if z > LAND_ALT_LOW:
            legs.append(((e, n, LAND_ALT_LOW), self.p.descent_speed(self)))
        legs.append(((e, n, 0.0), self.p.land_speed(self)))
        return legs

    def land_here(self, done=None) -> None:
        e, n, z = self.here()
        self.fly(self.descent_legs(e, n, z), lambda t: self.touchdown(t, done))
        self.landing = True

    def touchdown(self, t: float, done) -> None:
        self.landing = False
        if self.p.disarm_on_landing:
            self.disarm("landed")
        if done:
            done(t)

    def rtl(self, done=None) -> None:
        here = self.fleet.pos[self.i]
        alt = max(float(here[2]), self.home[2] + self.p.rtl_altitude(self))
        speed = self.p.rtl_speed(self)
        legs = []
        if alt > here[2] + 0.01:
            legs.append(((float(here[0]), float(here[1]), alt), self.climb_speed()))
        legs.append(((self.home[0], self.home[1], alt), speed))
        legs += self.descent_legs(self.home[0], self.home[1], alt)

        def landed(t):
            self.landing = False
            self.touchdown(t, done)
        self.fly(legs, landed)

    # ---- arming and modes --------------------------------------------------------------------------
    def can_arm(self) -> str | None:
        if self.failed:
            return "vehicle failed"
        if self.fleet.battery_fraction()[self.i] < 0.05:
            return "battery low"
        return self.p.can_arm(self)

    def arm(self) -> str | None:
        if self.armed:
            return None
        why = self.can_arm()
        if why:
            self.say(f"Arm: {why}", M.MAV_SEVERITY_CRITICAL)
            return why
        self.fleet.armed[self.i] = True
        self.events.append("armed")
        if self.p.home_moves_on_arm and not self.airborne:
            self.set_home(self.here())
        k = self.kind
        if k == MISSION:
            self.auto.start()
        elif k == TAKEOFF:
            self.takeoff_climb()
        return None

    def set_home(self, p) -> None:
        self.home = tuple(float(c) for c in p)
        self.world.telemetry.homes[self.i] = self.home
        self.store.home_changed()

    def disarm(self, why: str = "") -> None:
        if not self.armed:
            return
        self.fleet.armed[self.i] = False
        self.gen += 1
        self._legs, self._done = [], None
        self.fleet.moving[self.i] = False
        self.fleet.vel[self.i] = 0.0
        self.fleet.pos[self.i, 2] = 0.0
        self.say(f"Disarming motors{': ' + why if why else ''}")

    def set_mode(self, mode: int) -> str | None:
        """Switch flight mode; returns why not, or None."""
        why = self.p.can_enter(self, mode)
        if why:
            return why
        was_mission = self.kind == MISSION
        self.mode = mode
        self.auto.cancel_wait()
        k = self.kind
        if k == MISSION:
            if self.armed:
                self.auto.start()
        elif k == RTL:
            if self.armed and self.airborne:
                self.rtl()
        elif k == LAND:
            if self.armed and self.airborne:
                self.land_here()
        elif k == TAKEOFF:
            if self.armed:
                self.takeoff_climb()
        elif k in (HOLD, GUIDED, MANUAL, None) and self.airborne:
            self.brake()
        if k != MISSION:
            self.auto.left_mission(was_mission)
        return None

    # ---- a take-off mode (PX4 AUTO.TAKEOFF): climb, then hold ------------------------------------
    takeoff_target: float | None = None           # up (ENU m) the take-off mode climbs to

    def takeoff_climb(self) -> None:
        up = self.takeoff_target if self.takeoff_target is not None else self.home[2] + self.p.takeoff_altitude(self)
        mode = self.mode

        def done(t):
            if self.mode == mode:                 # still in the take-off mode: it completed, hold
                self.mode = self.p.HOLD
        if self.here()[2] >= up - 0.1:
            done(self.world.now())
        else:
            self.climb_to(up, done)
