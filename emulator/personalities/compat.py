"""ArduCopter as this emulator used to be: the lenient personality the fleet runtime still flies.

It is *not* a real autopilot: it stores every item the shared MissionServer accepts exactly as sent
(USER_1 metadata items included, no home rewrite, no centimetre altitudes), arms in AUTO
(AUTO_OPTIONS = 3 where a stock Copter has 0), reports an item reached on arrival, announces each new
current item at once, answers refusals with DENIED and keeps home where the vehicle started. The fleet
runtime uploads USER_1 metadata and verifies the read-back strictly, so until it takes the autopilot
seam (swarmlink.mavlink.autopilots) it needs this. Its name says so: `ardupilot-compat`, the
VehicleSpec default; the faithful ArduCopter is `ardupilot` (personalities.ardupilot).
"""
from __future__ import annotations

import math

from swarmlink.mavlink.autopilots import ArduCopter as ArduCopterSeam
from swarmlink.mavlink.autopilots.ardupilot_storage import ArduPilotStorage
from swarmlink.mavlink.autopilots.storage import MissionStorage
from swarmlink.mavlink.items import mavlink as M
from swarmlink.mavlink.mission_server import DEFAULT_FRAMES

from ..config import VehicleSpec
from .ardupilot import CAPABILITIES, ardupilot_params
from .base import Personality

ACCEPTED, DENIED, FAILED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_FAILED
FORCE_MAGIC = 21196


class LenientStorage(MissionStorage):
    """Keeps every item verbatim, but takes an upload the way ArduPilot does (in place, strays answered
    INVALID_SEQUENCE, reads refused while receiving): the protocol its HEARTBEAT promises."""
    name = "lenient"
    capacity = 1000
    upload_rules = ArduPilotStorage.upload_rules


class ArduCopterCompat(Personality):
    family = "ardupilot-compat"
    ap = ArduCopterSeam(LenientStorage())
    mav_type = M.MAV_TYPE_QUADROTOR
    capabilities = CAPABILITIES
    flight_sw_version = (4 << 24) | (5 << 16) | (7 << 8) | 255      # 4.5.7 official
    mission_item_timeout = 1.0
    mission_retries = 7
    stream_slowdown = 4.0
    mission_frames = DEFAULT_FRAMES
    supported = frozenset({0, 2, 3, 4, 5, 6, 9, 17})
    armable = frozenset({0, 1, 2, 4, 5, 17})
    guided_like = frozenset({3, 4, 5, 6, 7, 17})
    boot_mode = 0
    refused = DENIED
    reached_before_hold = True
    announce_current = True
    home_moves_on_arm = False
    set_mode_ack_command = 11
    param_limits = {"WPNAV_SPEED": (10.0, 5000.0), "SWRM_CRUISE": (0.1, 50.0), "WPNAV_ACCEL": (10.0, 2000.0),
                    "SWRM_MAX_ACC": (0.1, 20.0), "WPNAV_SPEED_UP": (10.0, 1000.0), "WPNAV_SPEED_DN": (10.0, 1000.0),
                    "LAND_SPEED": (10.0, 500.0), "RTL_ALT": (0.0, 100_000.0), "RTL_SPEED": (0.0, 5000.0),
                    "BATT_CAPACITY": (100.0, 1e6), "PILOT_TKOFF_ALT": (0.0, 100_000.0)}
    param_links = {"WPNAV_SPEED": ("cruise", 100.0), "SWRM_CRUISE": ("cruise", 1.0), "WPNAV_ACCEL": ("accel", 100.0),
                   "SWRM_MAX_ACC": ("accel", 1.0), "BATT_CAPACITY": ("capacity", 1.0)}

    def base_mode(self, mode: int, armed: bool) -> int:
        b = (M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
             | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        if mode in self.guided_like:
            b |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        if armed:
            b |= M.MAV_MODE_FLAG_SAFETY_ARMED
        return b

    def params(self, spec: VehicleSpec) -> list[tuple[str, float, int]]:
        return ardupilot_params(spec, auto_options=3, disarm_delay=0)

    def can_arm(self, vehicle) -> str | None:
        if vehicle.mode == self.MISSION and int(vehicle.param("AUTO_OPTIONS")) & 1:
            return None
        if vehicle.mode not in self.armable:
            return f"mode {self.mode_name(vehicle.mode)} not armable"
        return None

    def set_mode_message(self, h, msg) -> int | None:
        if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return DENIED if h.v.set_mode(int(msg.custom_mode)) else ACCEPTED
        return None

    def commands(self, h) -> dict:
        v = h.v

        def arm_disarm(r, now):
            if r.params[0] >= 0.5:
                return ACCEPTED if v.arm() is None else DENIED
            if v.airborne and int(r.params[1]) != FORCE_MAGIC:
                v.say("Disarm: vehicle in flight", M.MAV_SEVERITY_CRITICAL)
                return DENIED
            v.disarm("GCS command")
            return ACCEPTED

        def takeoff(r, now):
            if not v.armed:
                return DENIED
            if v.mode != 4:
                v.say("Takeoff: switch to GUIDED first", M.MAV_SEVERITY_WARNING)
                return DENIED
            if v.airborne:
                return FAILED
            alt = r.params[6] if math.isfinite(r.params[6]) and r.params[6] > 0 else v.param("PILOT_TKOFF_ALT") / 100.0
            return ACCEPTED if v.climb_to(v.home[2] + alt) else DENIED

        def do_set_mode(r, now):
            if not int(r.params[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return DENIED
            return h.mode_cmd(int(r.params[1]))

        def mission_start(r, now):
            if not v.auto.has_nav():
                v.say("Mission start: no mission", M.MAV_SEVERITY_WARNING)
                return DENIED
            first = int(r.params[0]) if math.isfinite(r.params[0]) else 0
            if first > 0:
                if first >= len(v.mission.items()):
                    return DENIED
                v.mission.set_current(first)
            elif v.mission_state == M.MISSION_STATE_COMPLETE:
                v.mission.set_current(0)
            if v.mode == self.MISSION and v.armed:
                v.auto.start(first if first > 0 else None)
                return ACCEPTED
            return h.mode_cmd(self.MISSION)

        def reposition(r, now):
            flags = int(r.params[1]) if math.isfinite(r.params[1]) else 0
            if v.mode != 4 and not flags & 1:
                return DENIED
            if not (v.armed and v.airborne):
                return DENIED
            if v.mode != 4 and v.set_mode(4):
                return DENIED
            goal = h.global_goal(r.params[4], r.params[5], r.params[6],
                                 r.frame if r.is_int else M.MAV_FRAME_GLOBAL_RELATIVE_ALT, r.is_int)
            return ACCEPTED if v.fly([(goal, h.speed(r.params[0]))]) else DENIED

        def change_speed(r, now):
            if not (math.isfinite(r.params[1]) and 0 < r.params[1] <= 50.0):
                return DENIED
            v.cruise = float(r.params[1])
            if v.fleet.moving[v.i] and v.fleet.vmax[v.i] > v.climb_speed():
                v.fleet.vmax[v.i] = v.cruise
            return ACCEPTED

        return {M.MAV_CMD_COMPONENT_ARM_DISARM: arm_disarm, M.MAV_CMD_NAV_TAKEOFF: takeoff,
                M.MAV_CMD_DO_SET_MODE: do_set_mode, M.MAV_CMD_MISSION_START: mission_start,
                M.MAV_CMD_DO_REPOSITION: reposition, M.MAV_CMD_DO_CHANGE_SPEED: change_speed,
                M.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda r, now: h.mode_cmd(self.RTL),
                M.MAV_CMD_NAV_LAND: lambda r, now: h.mode_cmd(self.LAND)}
