"""ArduPilot's (Copter 4.6) mission store as a table: which commands it converts into a 15-byte
mission command, which fields survive, and what a download hands back.

From `libraries/AP_Mission/AP_Mission.cpp`: `sanity_check_params` (NaN/inf), `mavlink_int_to_mission_cmd`
(the accept list: its `default:` answers MAV_MISSION_UNSUPPORTED; commands 0 and 1 are reserved:
MAV_MISSION_INVALID; location checks and frames), `mission_cmd_to_mavlink_int` (the read-back), the
`Mission_Command` content structs of `AP_Mission.h` (field types), `read_cmd_from_storage` (index 0 is
always the vehicle's home), and `MissionItemProtocol_Waypoints::append_item` (DO_JUMP target check).
docs/mission-encoding-rules.md lists the same facts with their sources.

Each accepted command maps to `(location, slots, extra)`: `location` - the item carries a stored
Location (lat/lng int32, altitude int32 centimetres, relative/terrain flags); `slots` - how params 1-4
are stored (a type, or None: dropped, read back as 0) or a function of the item giving params 1-4 back;
`extra` - a function giving (x, y, z) back for the few non-location commands that store them.
"""
from __future__ import annotations

import math
from dataclasses import replace

from ..items import MissionItem, mavlink as M
from ..mission_table import UploadRules
from .storage import MissionStorage, f16, f32, i8, i16, u8, u16

LOCATION_ALT_MAX_M = 83000            # AP_Common/Location.h: the packed 24-bit centimetre altitude
FLT_EPSILON = 1.1920929e-07
# frames a location command may use (mavlink_int_to_mission_cmd); anything else: UNSUPPORTED_FRAME
ABSOLUTE = {M.MAV_FRAME_MISSION, M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT}
RELATIVE = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
TERRAIN = {M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}   # AP_TERRAIN_AVAILABLE builds
# what a download says instead (mission_cmd_to_mavlink_int): never the _INT variants
FRAME_BACK = {**{f: M.MAV_FRAME_GLOBAL for f in ABSOLUTE}, **{f: M.MAV_FRAME_GLOBAL_RELATIVE_ALT for f in RELATIVE},
              **{f: M.MAV_FRAME_GLOBAL_TERRAIN_ALT for f in TERRAIN}}
# sanity_check_params: params that may be NaN (1-based), per command; all others refuse NaN, all refuse inf
NAN_OK = {M.MAV_CMD_NAV_WAYPOINT: {4}, M.MAV_CMD_NAV_LAND: {4}, M.MAV_CMD_NAV_TAKEOFF: {4},
          M.MAV_CMD_NAV_VTOL_TAKEOFF: {4}, M.MAV_CMD_NAV_VTOL_LAND: {3, 4}}
# Copter boards with 16 KB of storage: StorageManager.cpp's Copter layout gives 2422 + 2132 + 5204 bytes to
# missions; AP_Mission::num_commands_max() = (bytes - 4) / 15 (AP_MISSION_EEPROM_COMMAND_SIZE). SITL's
# 32 KB layout adds 9842 bytes: 1306 items.
CAPACITY_16K = (2422 + 2132 + 5204 - 4) // 15
CAPACITY_32K = (2422 + 2132 + 5204 + 9842 - 4) // 15

F, U8, I8, U16, I16 = f32, u8, i8, u16, i16
N = None


def _neg(v: float) -> bool:
    return v <= -FLT_EPSILON                            # AP_Math is_negative


def _loiter_unlim(it):
    r = u16(abs(it.param3))                             # radius in p1, direction in loiter_ccw
    return (0.0, 0.0, float(-r if it.param3 < 0 else r), 0.0)


def _loiter_turns(it):
    turns, bits = it.param1, 0
    if 0 < turns < 1:
        turns, bits = turns * 256.0, bits | 2           # fractional turns stored x256
    low = u16(min(255.0, turns)) & 0xFF
    a = abs(it.param3)
    if a <= 255:
        radius = u8(a)
    else:
        radius, bits = u8(min(255.0, a * 0.1)), bits | 1   # radii above 255 m stored /10
    p1 = low / 256.0 if bits & 2 else float(low)
    p3 = float(-radius if it.param3 < 0 else radius) * (10.0 if bits & 1 else 1.0)
    return (f32(p1), 0.0, p3, 1.0 if it.param4 > 0 else 0.0)


def _loiter_time(it):
    return (float(u16(it.param1)), 0.0, -1.0 if it.param3 < 0 else 1.0, 1.0 if it.param4 > 0 else 0.0)


def _land(it):
    ccw = (not math.isnan(it.param4)) and _neg(it.param4)
    return (float(u16(it.param1)), 0.0, 0.0, -1.0 if ccw else 1.0)


def _loiter_to_alt(it):
    r = u16(abs(it.param2))
    return (0.0, float(-r if it.param2 < 0 else r), 0.0, 1.0 if it.param4 > 0 else 0.0)


def _engine(it):
    cm = u16(f32(f32(it.param3) * f32(100.0)))
    return (1.0 if it.param1 > 0 else 0.0, 1.0 if it.param2 > 0 else 0.0, f32(f32(cm) * f32(0.01)),
            1.0 if int(it.param4) & 1 else 0.0)


def _payload_place(it):
    return (f32(f32(u16(f32(it.param1) * f32(100.0))) / f32(100.0)), 0.0, 0.0, 0.0)


def _attitude_time(it):
    p2, p3, p4 = it.param2, it.param3, it.param4
    return (float(u16(max(0.0, min(65535.0, it.param1)))), float(i16(p2) if abs(p2) <= 180 else 0),
            float(i8(p3) if abs(p3) <= 90 else 0), float(i16(p4) if -180 <= p4 <= 360 else 0))


# command -> (stored in a Location, params 1-4 slots or function, (x, y, z) function or None)
TABLE: dict[int, tuple] = {
    M.MAV_CMD_NAV_WAYPOINT: (True, (U16, N, N, N), None),           # Copter: p1 = hold, whole seconds
    M.MAV_CMD_NAV_LOITER_UNLIM: (True, _loiter_unlim, None),
    M.MAV_CMD_NAV_LOITER_TURNS: (True, _loiter_turns, None),
    M.MAV_CMD_NAV_LOITER_TIME: (True, _loiter_time, None),
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: (False, (N, N, N, N), None),
    M.MAV_CMD_NAV_LAND: (True, _land, None),
    M.MAV_CMD_NAV_TAKEOFF: (True, (U16, N, N, N), None),
    M.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT: (True, (U16, N, N, N), None),
    M.MAV_CMD_NAV_LOITER_TO_ALT: (True, _loiter_to_alt, None),
    M.MAV_CMD_NAV_SPLINE_WAYPOINT: (True, (U16, N, N, N), None),
    M.MAV_CMD_NAV_GUIDED_ENABLE: (True, (U16, N, N, N), None),
    M.MAV_CMD_NAV_DELAY: (False, (F, I8, I8, I8), None),
    M.MAV_CMD_CONDITION_DELAY: (False, (F, N, N, N), None),
    M.MAV_CMD_CONDITION_DISTANCE: (False, (F, N, N, N), None),
    M.MAV_CMD_CONDITION_YAW: (False, (F, F, I8, U8), None),
    M.MAV_CMD_DO_JUMP: (False, (U16, I16, N, N), None),
    M.MAV_CMD_DO_JUMP_TAG: (False, (U16, I16, N, N), None),
    M.MAV_CMD_JUMP_TAG: (False, (U16, N, N, N), None),
    M.MAV_CMD_DO_CHANGE_SPEED: (False, (U8, F, F, N), None),
    M.MAV_CMD_DO_SET_HOME: (True, (U16, N, N, N), None),
    M.MAV_CMD_DO_SET_RELAY: (False, (U8, U8, N, N), None),
    M.MAV_CMD_DO_REPEAT_RELAY: (False, (U8, I16, F, N), None),
    M.MAV_CMD_DO_SET_SERVO: (False, (U8, U16, N, N), None),
    M.MAV_CMD_DO_REPEAT_SERVO: (False, (U8, U16, I16, F), None),
    M.MAV_CMD_DO_LAND_START: (True, (N, N, N, N), None),
    M.MAV_CMD_DO_GO_AROUND: (True, (N, N, N, N), None),
    M.MAV_CMD_DO_SET_ROI: (True, (U16, N, N, N), None),
    M.MAV_CMD_DO_DIGICAM_CONFIGURE: (False, (U8, U16, U8, U16), lambda it: (u8(it.x), u8(it.y), f32(it.z))),
    M.MAV_CMD_DO_DIGICAM_CONTROL: (False, (U8, U8, I8, U8), lambda it: (u8(it.x), u8(it.y), 0.0)),
    M.MAV_CMD_DO_MOUNT_CONTROL: (False, (F, F, F, N), None),
    M.MAV_CMD_DO_SET_CAM_TRIGG_DIST: (False, (F, N, U8, N), None),
    M.MAV_CMD_DO_FENCE_ENABLE: (False, (U16, N, N, N), None),
    M.MAV_CMD_DO_AUX_FUNCTION: (False, (U16, U8, N, N), None),
    M.MAV_CMD_DO_PARACHUTE: (False, (U16, N, N, N), None),
    M.MAV_CMD_DO_INVERTED_FLIGHT: (False, (U16, N, N, N), None),
    M.MAV_CMD_DO_GRIPPER: (False, (U8, U8, N, N), None),
    M.MAV_CMD_DO_GUIDED_LIMITS: (False, (U16, F, F, F), None),
    M.MAV_CMD_DO_AUTOTUNE_ENABLE: (False, (U16, N, N, N), None),
    M.MAV_CMD_NAV_ALTITUDE_WAIT: (False, (F, F, U8, N), None),
    M.MAV_CMD_NAV_VTOL_TAKEOFF: (True, (N, N, N, N), None),
    M.MAV_CMD_NAV_VTOL_LAND: (True, (U16, N, N, N), None),
    M.MAV_CMD_DO_VTOL_TRANSITION: (False, (U8, N, N, N), None),
    M.MAV_CMD_DO_SET_REVERSE: (False, (U16, N, N, N), None),
    M.MAV_CMD_DO_ENGINE_CONTROL: (False, _engine, None),
    M.MAV_CMD_NAV_PAYLOAD_PLACE: (True, _payload_place, None),
    M.MAV_CMD_NAV_SET_YAW_SPEED: (False, (F, F, U8, N), None),
    M.MAV_CMD_DO_WINCH: (False, (U8, U8, F, F), None),
    M.MAV_CMD_DO_SET_RESUME_REPEAT_DIST: (False, (U16, N, N, N), None),
    M.MAV_CMD_DO_SPRAYER: (False, (U16, N, N, N), None),
    M.MAV_CMD_DO_SEND_SCRIPT_MESSAGE: (False, (U16, F, F, F), None),   # p1 uint16, scripting.p1..p3 float
    M.MAV_CMD_NAV_SCRIPT_TIME: (False, (U8, U8, f16, f16), lambda it: (i16(it.x), i16(it.y), 0.0)),
    M.MAV_CMD_NAV_ATTITUDE_TIME: (False, _attitude_time, lambda it: (i16(it.x), 0, 0.0)),
    M.MAV_CMD_DO_PAUSE_CONTINUE: (False, (U16, N, N, N), None),
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: (False, (I8, I16, I8, I8), lambda it: (u8(it.x), 0, float(u8(it.z)))),
    M.MAV_CMD_IMAGE_START_CAPTURE: (False, (U8, F, U16, U16), None),
    M.MAV_CMD_IMAGE_STOP_CAPTURE: (False, (U16, N, N, N), None),
    M.MAV_CMD_SET_CAMERA_ZOOM: (False, (U8, F, N, N), None),
    M.MAV_CMD_SET_CAMERA_FOCUS: (False, (U8, F, N, N), None),
    M.MAV_CMD_SET_CAMERA_SOURCE: (False, (U8, U8, U8, N), None),
    M.MAV_CMD_VIDEO_START_CAPTURE: (False, (U8, N, N, N), None),
    M.MAV_CMD_VIDEO_STOP_CAPTURE: (False, (U8, N, N, N), None),
}
ACCEPTED = frozenset(TABLE)
LOCATION_COMMANDS = frozenset(c for c, (loc, _, _) in TABLE.items() if loc)


def _params(it: MissionItem, slots) -> tuple[float, float, float, float]:
    if callable(slots):
        return slots(it)
    vals = (it.param1, it.param2, it.param3, it.param4)
    return tuple(0.0 if conv is None else float(conv(v)) for conv, v in zip(slots, vals))


def altitude_cm(z: float) -> int:
    """The stored altitude: `packet.z * 100.0f` into an int32 - float32 maths, truncated toward zero."""
    return int(f32(f32(z) * f32(100.0)))


def altitude_back(cm: int) -> float:
    """`cmd.content.location.alt * 0.01f`: what a download says."""
    return f32(f32(cm) * f32(0.01))


class ArduPilotStorage(MissionStorage):
    name = "ardupilot"
    rewrites = True
    home_item = True
    # MissionItemProtocol::handle_mission_count truncates (AP_Mission::truncate) after the NO_SPACE check,
    # handle_mission_item writes each item as it arrives (replace_cmd / add_cmd) and answers an item that
    # is not request_i with INVALID_SEQUENCE, going on; REQUEST_LIST / REQUEST_INT during an upload get
    # DENIED, CLEAR_ALL gets ERROR (handle_mission_clear_all: success only when not receiving); it has no
    # MISSION_ACK handler, so only its own upload_timeout_ms (8 s without an item) ends an upload
    upload_rules = UploadRules(in_place=True, stray="nack", busy_read=M.MAV_MISSION_DENIED,
                               busy_clear=M.MAV_MISSION_ERROR, ack_cancels=False, idle_item=M.MAV_MISSION_ERROR)

    def __init__(self, capacity: int = CAPACITY_16K):
        self.capacity = capacity

    def check(self, item: MissionItem, *, index: int = 0, count: int = 0) -> int | None:
        c = item.command
        ok_nan = NAN_OK.get(c, ())
        for k, v in enumerate((item.param1, item.param2, item.param3, item.param4)):
            if math.isinf(v) or (math.isnan(v) and k + 1 not in ok_nan):
                return M.MAV_MISSION_INVALID_PARAM1 + k
        if c in (0, 1):                                  # reserved for the 16-bit command id tag
            return M.MAV_MISSION_INVALID
        entry = TABLE.get(c)
        if entry is None:
            return M.MAV_MISSION_UNSUPPORTED
        if entry[0]:
            if abs(int(item.x)) > 90 * 10_000_000:
                return M.MAV_MISSION_INVALID_PARAM5_X
            if abs(int(item.y)) > 180 * 10_000_000:
                return M.MAV_MISSION_INVALID_PARAM6_Y
            if math.isnan(item.z) or abs(item.z) >= LOCATION_ALT_MAX_M:
                return M.MAV_MISSION_INVALID_PARAM7
            if item.frame not in FRAME_BACK:
                return M.MAV_MISSION_UNSUPPORTED_FRAME
        if c == M.MAV_CMD_DO_JUMP:                       # append_item / replace_item
            target = u16(item.param1)
            if target == 0 or target >= count:
                return M.MAV_MISSION_ERROR
        return None

    def stored(self, item: MissionItem) -> MissionItem:
        loc, slots, extra = TABLE[item.command]
        p = _params(item, slots)
        if loc:
            frame = FRAME_BACK[item.frame]
            x, y, z = int(item.x), int(item.y), altitude_back(altitude_cm(item.z))
        else:
            frame = M.MAV_FRAME_GLOBAL                   # mission_cmd_to_mavlink_int's default frame
            x, y, z = extra(item) if extra else (0, 0, 0.0)
        return replace(item, frame=frame, current=0, autocontinue=1, param1=p[0], param2=p[1], param3=p[2],
                       param4=p[3], x=int(x), y=int(y), z=float(z))


def home_item(lat: float, lon: float, alt_amsl: float) -> MissionItem:
    """Item 0 as ArduPilot hands it back: its home (AP::ahrs().get_home()) as a plain waypoint."""
    return MissionItem(seq=0, frame=M.MAV_FRAME_GLOBAL, command=M.MAV_CMD_NAV_WAYPOINT,
                       x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=altitude_back(round(alt_amsl * 100.0)))
