"""Autopilot personalities: the numbers and quirks of one autopilot family, behind one interface.

The emulated vehicle logic is family-neutral; what a ground station sees (vehicle type, autopilot
id, custom mode numbers, base-mode flags, parameter names and units, capabilities) comes from here.
ArduCopter is the one family emulated today; a PX4 personality would be another subclass.
"""
from __future__ import annotations

from .config import VehicleSpec
from swarmlink.mavlink.items import mavlink as M


class Personality:
    mav_type = M.MAV_TYPE_GENERIC
    autopilot = M.MAV_AUTOPILOT_GENERIC
    modes: dict[str, int] = {}
    capabilities = 0
    home_is_item0 = False
    # mission upload pacing of the vehicle side: re-request an item after this long without it, so
    # many times, then cancel the transfer
    mission_item_timeout = 0.25
    mission_retries = 5
    stream_slowdown = 1.0            # periodic streams (not HEARTBEAT) this many times slower while uploading

    def base_mode(self, mode: int, armed: bool) -> int:
        raise NotImplementedError

    def mode_name(self, mode: int) -> str:
        for k, v in self.modes.items():
            if v == mode:
                return k
        return f"MODE({mode})"

    def params(self, spec: VehicleSpec) -> list[tuple[str, float, int]]:
        raise NotImplementedError


class ArduCopter(Personality):
    """Mirrors ArduCopter 4.x as seen over MAVLink (GCS_MAVLINK_Copter::base_mode and friends)."""

    mav_type = M.MAV_TYPE_QUADROTOR
    autopilot = M.MAV_AUTOPILOT_ARDUPILOTMEGA
    modes = {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
             "CIRCLE": 7, "LAND": 9, "BRAKE": 17}
    STABILIZE, AUTO, GUIDED, LOITER, RTL, LAND, BRAKE = 0, 3, 4, 5, 6, 9, 17
    # modes in which the emulator holds/flies position (the others behave as LOITER when airborne)
    supported = {0, 2, 3, 4, 5, 6, 9, 17}
    _guided_like = {3, 4, 5, 6, 7, 17}
    # ArduCopter arms in these; AUTO only with AUTO_OPTIONS bit 0 (which we set by default)
    armable = {0, 1, 2, 4, 5, 17}
    capabilities = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
    flight_sw_version = (4 << 24) | (5 << 16) | (7 << 8) | 255      # 4.5.7 official
    home_is_item0 = True
    # MissionItemProtocol::update: re-request after 1 s (wp_recv_timeout_ms = 1000 + stream
    # slowdown), cancel after 8 s without an item (upload_timeout_ms); a 0.25 s re-request made a
    # ground station that was merely slow (250 uploads on two cores) get every item three times
    mission_item_timeout = 1.0
    mission_retries = 7
    # GCS_MAVLINK::stream_trigger: "send at a much lower rate while handling waypoints" (rate x0.25
    # while waypoint_receiving); HEARTBEAT is not a stream
    stream_slowdown = 4.0

    def base_mode(self, mode: int, armed: bool) -> int:
        b = M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if mode in self._guided_like:
            b |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        if armed:
            b |= M.MAV_MODE_FLAG_SAFETY_ARMED
        return b

    def params(self, spec: VehicleSpec) -> list[tuple[str, float, int]]:
        R, I8, I16, I32 = (M.MAV_PARAM_TYPE_REAL32, M.MAV_PARAM_TYPE_INT8, M.MAV_PARAM_TYPE_INT16,
                           M.MAV_PARAM_TYPE_INT32)
        return [
            ("FORMAT_VERSION", 120, I16),
            ("SYSID_THISMAV", spec.sysid, I16),
            ("SYSID_MYGCS", 255, I16),
            ("FRAME_CLASS", 1, I8),
            ("WPNAV_SPEED", round(spec.cruise_speed * 100.0, 3), R),     # cm/s, as ArduCopter
            ("WPNAV_ACCEL", round(spec.max_accel * 100.0, 3), R),        # cm/s/s
            ("WPNAV_SPEED_UP", 250.0, R),
            ("WPNAV_SPEED_DN", 150.0, R),
            ("WPNAV_RADIUS", 200.0, R),
            ("LAND_SPEED", 50, I16),
            ("LAND_SPEED_HIGH", 0, I16),
            ("RTL_ALT", 1500, I32),
            ("RTL_SPEED", 0, I16),
            ("PILOT_TKOFF_ALT", round(spec.takeoff_alt * 100.0, 3), R),
            ("AUTO_OPTIONS", 3, I32),          # allow arming in AUTO, take off without throttle
            ("DISARM_DELAY", 0, I8),           # no auto-disarm on the ground (emulator default)
            ("BATT_CAPACITY", spec.battery_mah, I32),
            ("BATT_LOW_MAH", 0, I32),
            ("BATT_FS_LOW_ACT", 0, I8),
            ("ARMING_CHECK", 1, I32),
            ("SWRM_DETECT_S", spec.detect, R),  # the UAV type's work times (detect / handle / assess)
            ("SWRM_HANDLE_S", spec.handle, R),
            ("SWRM_ASSESS_S", spec.assess, R),
            ("SWRM_MAX_ACC", spec.max_accel, R),   # m/s/s, same as WPNAV_ACCEL / 100
            ("SWRM_CRUISE", spec.cruise_speed, R),  # m/s, same as WPNAV_SPEED / 100
        ]


FAMILIES = {"arducopter": ArduCopter}


def personality(family: str) -> Personality:
    try:
        return FAMILIES[family]()
    except KeyError:
        raise ValueError(f"unknown autopilot family {family!r} (known: {', '.join(FAMILIES)})") from None
