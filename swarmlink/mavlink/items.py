"""MissionItem: one MAVLink mission item as an immutable value, the currency of every mission service.

It mirrors MISSION_ITEM_INT (x/y as degrees * 1e7 integers for global frames, local metres * 1e4
for local frames, as the message defines them) and converts to and from both MISSION_ITEM_INT and
the deprecated float MISSION_ITEM that old peers still send.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, replace

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402  (the codec; superset of common)

# Frames whose x/y are latitude/longitude (MISSION_ITEM_INT scales them by 1e7).
GLOBAL_FRAMES = frozenset({
    mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
})
# Frames whose x/y are local metres (MISSION_ITEM_INT scales them by 1e4).
LOCAL_FRAMES = frozenset({
    mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_ENU, mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
    mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED, mavlink.MAV_FRAME_BODY_FRD,
})


def _scale(frame: int) -> float:
    if frame in GLOBAL_FRAMES:
        return 1e7
    if frame in LOCAL_FRAMES:
        return 1e4
    return 1.0  # MAV_FRAME_MISSION and friends: x/y carry raw parameters 5 and 6


@dataclass(frozen=True)
class MissionItem:
    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0          # as MISSION_ITEM_INT: lat * 1e7 (global), metres * 1e4 (local), raw param5 (mission)
    y: int = 0
    z: float = 0.0
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION

    @property
    def lat(self) -> float:
        return self.x / 1e7

    @property
    def lon(self) -> float:
        return self.y / 1e7

    def with_seq(self, seq: int) -> "MissionItem":
        return replace(self, seq=seq)

    def to_int_msg(self, target_system: int, target_component: int) -> mavlink.MAVLink_mission_item_int_message:
        return mavlink.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z,
            self.mission_type)

    def to_float_msg(self, target_system: int, target_component: int) -> mavlink.MAVLink_mission_item_message:
        s = _scale(self.frame)
        return mavlink.MAVLink_mission_item_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, self.x / s, self.y / s,
            self.z, self.mission_type)

    @classmethod
    def from_msg(cls, m) -> "MissionItem":
        """From MISSION_ITEM_INT or the deprecated float MISSION_ITEM."""
        if m.get_type() == "MISSION_ITEM":
            s = _scale(m.frame)
            x, y = int(round(m.x * s)), int(round(m.y * s))
        else:
            x, y = int(m.x), int(m.y)
        return cls(seq=m.seq, frame=m.frame, command=m.command, current=m.current,
                   autocontinue=m.autocontinue, param1=m.param1, param2=m.param2, param3=m.param3,
                   param4=m.param4, x=x, y=y, z=m.z, mission_type=getattr(m, "mission_type", 0))
