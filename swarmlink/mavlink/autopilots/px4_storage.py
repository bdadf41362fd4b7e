"""PX4's (1.15, multicopter) mission store as a table: which commands `mission_item_s` takes, what
survives, what a download hands back.

From `src/modules/mavlink/mavlink_mission.cpp`: `MavlinkMissionManager::parse_mavlink_mission_item`
(frames GLOBAL / GLOBAL_RELATIVE_ALT, their _INT variants only in MISSION_ITEM_INT mode, MISSION for
commands without a position; everything else MAV_MISSION_UNSUPPORTED_FRAME; the per-frame command
lists, `default:` MAV_MISSION_UNSUPPORTED), `format_mavlink_mission_item` (the read-back: positional
items come back with params rebuilt from the stored fields and the frame from `altitude_is_relative`;
MISSION-frame items with their seven params as float32), and `mission_item_s` (navigator/navigation.h).
No NaN or range checks happen on upload (the navigator's feasibility checker judges a mission later).
Home is kept outside the mission: item 0 is the first mission item. docs/mission-encoding-rules.md
lists the same facts with their sources.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..items import MissionItem, mavlink as M
from ..mission_table import UploadRules
from .storage import MissionStorage, f32, i16, u16

INT_GLOBAL = {M.MAV_FRAME_GLOBAL_INT: False, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: True}
GLOBAL = {M.MAV_FRAME_GLOBAL: False, M.MAV_FRAME_GLOBAL_RELATIVE_ALT: True}     # frame -> altitude_is_relative
ROI_LOCATION, ROI_NONE, ROI_WPNEXT, ROI_WPINDEX = 3, 0, 1, 2
# dataman's DM_KEY_WAYPOINTS_OFFBOARD_0_MAX = CONFIG_NUM_MISSION_ITMES_SUPPORTED; 500 unless a board sets it
CAPACITY = 500

# Positional commands (a global frame): how format_mavlink_mission_item rebuilds params 1-4 from the
# stored fields; commands listed with None keep no params (read back as 0).
_P32 = np.float32(math.pi)


def _yaw(deg: float) -> float:
    """wrap_2pi(radians(p4)) stored, degrees(yaw) sent back, in float32 as PX4's mathlib does it
    (matrix::wrap: x unchanged in [0, 2pi), else x - range * floor(x / range); NaN stays NaN)."""
    with np.errstate(all="ignore"):
        r = np.float32(deg) * (_P32 / np.float32(180.0))
        two_pi = np.float32(2.0) * _P32
        if not (np.float32(0.0) <= r < two_pi):
            r = np.float32(r - two_pi * np.floor(r * (np.float32(1.0) / two_pi)))
        return float(np.float32(r * (np.float32(180.0) / _P32)))


def _flag(v: float) -> float:
    return 1.0 if v > 0 else 0.0


POSITIONAL = {
    M.MAV_CMD_NAV_WAYPOINT: lambda it: (f32(it.param1), f32(it.param2), 0.0, _yaw(it.param4)),  # hold, radius, -, yaw
    M.MAV_CMD_NAV_LOITER_UNLIM: lambda it: (0.0, 0.0, f32(it.param3), _yaw(it.param4)),
    M.MAV_CMD_NAV_LOITER_TIME: lambda it: (f32(it.param1), _flag(it.param2), f32(it.param3), _flag(it.param4)),
    M.MAV_CMD_NAV_LAND: lambda it: (0.0, float(u16(it.param2)), 0.0, _yaw(it.param4)),
    M.MAV_CMD_NAV_TAKEOFF: lambda it: (0.0, 0.0, 0.0, _yaw(it.param4)),
    M.MAV_CMD_NAV_LOITER_TO_ALT: lambda it: (_flag(it.param1), f32(it.param2), 0.0, _flag(it.param4)),
    M.MAV_CMD_NAV_ROI: None, M.MAV_CMD_DO_SET_ROI: None,          # param1 must be LOCATION or NONE
    M.MAV_CMD_DO_SET_ROI_LOCATION: None,
    M.MAV_CMD_NAV_VTOL_TAKEOFF: lambda it: (0.0, 0.0, 0.0, _yaw(it.param4)),
    M.MAV_CMD_NAV_VTOL_LAND: lambda it: (0.0, 0.0, 0.0, _yaw(it.param4)),
    M.MAV_CMD_CONDITION_GATE: None, M.MAV_CMD_NAV_FENCE_RETURN_POINT: None,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: lambda it: (float(u16(f32(it.param1) + f32(0.5))), 0.0, 0.0, 0.0),
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: lambda it: (float(u16(f32(it.param1) + f32(0.5))), 0.0, 0.0, 0.0),
    M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: lambda it: (f32(it.param1), 0.0, 0.0, 0.0),
    M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: lambda it: (f32(it.param1), 0.0, 0.0, 0.0),
    M.MAV_CMD_NAV_RALLY_POINT: None,
}
# Commands without a position (frame MAV_FRAME_MISSION): all seven params kept as float32.
MISSION_FRAME = frozenset({
    M.MAV_CMD_DO_JUMP, M.MAV_CMD_NAV_ROI, M.MAV_CMD_DO_SET_ROI, M.MAV_CMD_DO_WINCH, M.MAV_CMD_DO_GRIPPER,
    M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_DO_SET_HOME, M.MAV_CMD_DO_LAND_START, M.MAV_CMD_DO_TRIGGER_CONTROL,
    M.MAV_CMD_DO_DIGICAM_CONTROL, M.MAV_CMD_DO_MOUNT_CONFIGURE, M.MAV_CMD_DO_MOUNT_CONTROL,
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, M.MAV_CMD_SET_CAMERA_FOCUS, M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
    M.MAV_CMD_IMAGE_START_CAPTURE, M.MAV_CMD_IMAGE_STOP_CAPTURE, M.MAV_CMD_VIDEO_START_CAPTURE,
    M.MAV_CMD_VIDEO_STOP_CAPTURE, M.MAV_CMD_DO_CONTROL_VIDEO, M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    M.MAV_CMD_OBLIQUE_SURVEY, M.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL, M.MAV_CMD_SET_CAMERA_MODE,
    M.MAV_CMD_SET_CAMERA_SOURCE, M.MAV_CMD_DO_VTOL_TRANSITION, M.MAV_CMD_NAV_DELAY,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET, M.MAV_CMD_DO_SET_ROI_NONE,
    M.MAV_CMD_CONDITION_DELAY, M.MAV_CMD_CONDITION_DISTANCE, M.MAV_CMD_DO_SET_ACTUATOR,
})
# the mission upload refuses these even though the parser knows them (fence and rally items)
NOT_IN_MISSION = frozenset({M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                            M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                            M.MAV_CMD_NAV_RALLY_POINT})
ACCEPTED = frozenset(set(POSITIONAL) | MISSION_FRAME) - NOT_IN_MISSION


class PX4Storage(MissionStorage):
    """`int_mode`: the transfer used MISSION_ITEM_INT / MISSION_REQUEST_INT (PX4 switches per message)."""

    name = "px4"
    rewrites = True
    home_item = False
    # MavlinkMissionManager: MISSION_COUNT picks the inactive dataman slot (_transfer_dataman_id), the
    # active one switches only when the last item is in (update_active_mission), so a failed upload
    # keeps the old mission; handle_mission_item_both drops an item that is not _transfer_seq ("the
    # request will be performed in eventloop after timeout")
    upload_rules = UploadRules(stray="ignore")

    def __init__(self, capacity: int = CAPACITY, int_mode: bool = True):
        self.capacity, self.int_mode = capacity, int_mode

    def _relative(self, frame: int) -> bool | None:
        if frame in GLOBAL:
            return GLOBAL[frame]
        if self.int_mode and frame in INT_GLOBAL:
            return INT_GLOBAL[frame]
        return None

    def check(self, item: MissionItem, *, index: int = 0, count: int = 0) -> int | None:
        c, f = item.command, item.frame
        if self._relative(f) is not None:
            if c not in POSITIONAL:
                return M.MAV_MISSION_UNSUPPORTED
            if c in (M.MAV_CMD_NAV_ROI, M.MAV_CMD_DO_SET_ROI) and int(item.param1) not in (ROI_LOCATION, ROI_NONE):
                return M.MAV_MISSION_INVALID_PARAM1
        elif f == M.MAV_FRAME_MISSION:
            if c not in MISSION_FRAME:
                return M.MAV_MISSION_UNSUPPORTED
            if c in (M.MAV_CMD_NAV_ROI, M.MAV_CMD_DO_SET_ROI) and \
                    int(item.param1) not in (ROI_NONE, ROI_WPNEXT, ROI_WPINDEX):
                return M.MAV_MISSION_INVALID_PARAM1
        else:
            return M.MAV_MISSION_UNSUPPORTED_FRAME
        if c in NOT_IN_MISSION:                          # handle_mission_item_both: wrong item type
            return M.MAV_MISSION_ERROR
        return None

    def stored(self, item: MissionItem) -> MissionItem:
        c = item.command
        stored_cmd = M.MAV_CMD_DO_SET_ROI if c == M.MAV_CMD_NAV_ROI else c   # both become NAV_CMD_DO_SET_ROI
        rel = self._relative(item.frame)
        if rel is None:                                  # MISSION frame: params[0..6] as float32
            p = [f32(item.param1), f32(item.param2), f32(item.param3), f32(item.param4)]
            if c == M.MAV_CMD_DO_JUMP:                   # do_jump_mission_index int16, repeat count uint16
                p[0], p[1] = float(i16(item.param1)), float(u16(item.param2))
            return replace(item, command=stored_cmd, current=0, param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                           x=int(round(f32(int(item.x)))), y=int(round(f32(int(item.y)))), z=f32(item.z))
        fn = POSITIONAL[c]
        p = fn(item) if fn else (0.0, 0.0, 0.0, 0.0)
        if self.int_mode:
            frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if rel else M.MAV_FRAME_GLOBAL_INT
        else:
            frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT if rel else M.MAV_FRAME_GLOBAL
        return replace(item, command=stored_cmd, frame=frame, current=0, param1=p[0], param2=p[1], param3=p[2],
                       param4=p[3], x=int(item.x), y=int(item.y), z=f32(item.z))
