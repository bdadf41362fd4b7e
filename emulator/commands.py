"""What an emulated autopilot does with each incoming message: commands, parameters, rates, setpoints.

Commands go through swarmlink's sans-IO CommandServer (retries with `confirmation`, ACK caching);
the handlers here decide the honest MAV_RESULT. Mission-protocol messages go to the MissionServer.
Other messages (PARAM_*, SET_MODE, REQUEST_DATA_STREAM, guided setpoints) are handled directly.
"""
from __future__ import annotations

import math

from swarmlink.geo import geodetic_to_enu
from swarmlink.mavlink.command_server import CommandReply, CommandServer
from swarmlink.mavlink.items import MissionItem, mavlink as M

from .telemetry import K, KIND_OF_ID

ACCEPTED, DENIED, FAILED, UNSUPPORTED, TEMP_REJECTED = (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED,
                                                          M.MAV_RESULT_FAILED, M.MAV_RESULT_UNSUPPORTED,
                                                          M.MAV_RESULT_TEMPORARILY_REJECTED)
FORCE_MAGIC = 21196
MAX_SPEED = 50.0          # m/s: speeds above are refused or clamped (GLOBAL_POSITION_INT carries int16 cm/s)
MAX_ACCEL = 20.0          # m/s/s
# parameters the flight obeys, and the range it accepts (in the parameter's own units)
LIMITS = {"WPNAV_SPEED": (10.0, MAX_SPEED * 100), "SWRM_CRUISE": (0.1, MAX_SPEED),
          "WPNAV_ACCEL": (10.0, MAX_ACCEL * 100), "SWRM_MAX_ACC": (0.1, MAX_ACCEL),
          "WPNAV_SPEED_UP": (10.0, 1000.0), "WPNAV_SPEED_DN": (10.0, 1000.0), "LAND_SPEED": (10.0, 500.0),
          "RTL_ALT": (0.0, 100_000.0), "RTL_SPEED": (0.0, MAX_SPEED * 100), "BATT_CAPACITY": (100.0, 1e6),
          "PILOT_TKOFF_ALT": (0.0, 100_000.0)}
# REQUEST_DATA_STREAM groups (ArduPilot's SRx_ streams) -> telemetry kinds
STREAMS = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "GPS_RAW_INT", "MISSION_CURRENT"),
    M.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    M.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    M.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    M.MAV_DATA_STREAM_EXTRA3: ("BATTERY_STATUS", "EXTENDED_SYS_STATE"),
}
STREAMS[M.MAV_DATA_STREAM_ALL] = tuple(k for v in STREAMS.values() for k in v)


class Handlers:
    """Binds one Vehicle to a CommandServer and answers its non-mission messages."""

    def __init__(self, vehicle, world):
        self.v, self.world = vehicle, world
        s = self.server = CommandServer(vehicle.sysid, 1)
        reg = s.register
        reg(M.MAV_CMD_COMPONENT_ARM_DISARM, self.arm_disarm)
        reg(M.MAV_CMD_NAV_TAKEOFF, self.takeoff)
        reg(M.MAV_CMD_DO_SET_MODE, self.do_set_mode)
        reg(M.MAV_CMD_MISSION_START, self.mission_start)
        reg(M.MAV_CMD_DO_SET_MISSION_CURRENT, vehicle.mission.set_current_command)
        reg(M.MAV_CMD_DO_REPOSITION, self.reposition)
        reg(M.MAV_CMD_NAV_RETURN_TO_LAUNCH, lambda r, now: self._mode_cmd(vehicle.p.RTL))
        reg(M.MAV_CMD_NAV_LAND, lambda r, now: self._mode_cmd(vehicle.p.LAND))
        reg(M.MAV_CMD_GET_HOME_POSITION, self.home)
        reg(M.MAV_CMD_REQUEST_MESSAGE, self.request_message)
        reg(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, lambda r, now: CommandReply(ACCEPTED, messages=(self.version(),)))
        reg(M.MAV_CMD_SET_MESSAGE_INTERVAL, self.set_interval)
        reg(M.MAV_CMD_GET_MESSAGE_INTERVAL, self.get_interval)
        reg(M.MAV_CMD_DO_CHANGE_SPEED, self.change_speed)
        self._direct = {
            "PARAM_REQUEST_LIST": self.param_list, "PARAM_REQUEST_READ": self.param_read, "PARAM_SET": self.param_set,
            "SET_MODE": self.set_mode_msg, "REQUEST_DATA_STREAM": self.data_stream,
            "SET_POSITION_TARGET_GLOBAL_INT": self.target_global, "SET_POSITION_TARGET_LOCAL_NED": self.target_local,
        }

    # ---- entry point -------------------------------------------------------------------------------
    def handle(self, msg, wall: float) -> None:
        v = self.v
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            v.outbox.extend(self.server.handle(msg, wall))
            v.mission_events()
            return
        fn = self._direct.get(kind)
        if fn is not None:
            if getattr(msg, "target_system", v.sysid) in (0, v.sysid):
                fn(msg)
            return
        if kind in ("MISSION_ITEM", "MISSION_ITEM_INT") and msg.current == 2 and msg.target_system in (0, v.sysid):
            self.guided_item(msg)
            return
        if kind.startswith("MISSION_"):
            v.outbox.extend(v.mission.handle(msg, wall))
            v.mission_events()

    # ---- commands ----------------------------------------------------------------------------------
    def arm_disarm(self, r, now):
        v = self.v
        if r.params[0] >= 0.5:
            return ACCEPTED if v.arm() is None else DENIED
        if v.airborne and int(r.params[1]) != FORCE_MAGIC:
            v.say("Disarm: vehicle in flight", M.MAV_SEVERITY_CRITICAL)
            return DENIED
        v.disarm("GCS command")
        return ACCEPTED

    def takeoff(self, r, now):
        v = self.v
        if not v.armed:
            return DENIED
        if v.mode not in (v.p.GUIDED,):
            v.say("Takeoff: switch to GUIDED first", M.MAV_SEVERITY_WARNING)
            return DENIED
        if v.airborne:
            return FAILED
        alt = r.params[6] if math.isfinite(r.params[6]) and r.params[6] > 0 else v.param("PILOT_TKOFF_ALT") / 100.0
        here = v.fleet.pos[v.i]
        ok = v.fly([((float(here[0]), float(here[1]), v.home[2] + alt), v.climb_speed())])
        return ACCEPTED if ok else DENIED

    def _mode_cmd(self, mode: int):
        why = self.v.set_mode(mode)
        if why:
            self.v.say(f"Mode change failed: {why}", M.MAV_SEVERITY_WARNING)
            return DENIED
        return ACCEPTED

    def do_set_mode(self, r, now):
        if not int(r.params[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return DENIED
        return self._mode_cmd(int(r.params[1]))

    def mission_start(self, r, now):
        v = self.v
        if not v._has_nav():
            v.say("Mission start: no mission", M.MAV_SEVERITY_WARNING)
            return DENIED
        first = int(r.params[0]) if math.isfinite(r.params[0]) else 0
        if first > 0:
            if first >= len(v.mission.items()):
                return DENIED
            v.mission.set_current(first)
        elif v.mission_state == M.MISSION_STATE_COMPLETE:
            v.mission.set_current(0)
        if v.mode == v.p.AUTO and v.armed:
            v.start_mission(first if first > 0 else None)
            return ACCEPTED
        return self._mode_cmd(v.p.AUTO)

    def reposition(self, r, now):
        v = self.v
        flags = int(r.params[1]) if math.isfinite(r.params[1]) else 0
        if v.mode != v.p.GUIDED:
            if not flags & 1:
                return DENIED
        if not (v.armed and v.airborne):
            return DENIED
        if v.mode != v.p.GUIDED and v.set_mode(v.p.GUIDED):
            return DENIED
        goal = self._global_goal(r.params[4], r.params[5], r.params[6], r.frame if r.is_int else
                                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT, r.is_int)
        if goal is None:
            return M.MAV_RESULT_DENIED
        speed = min(r.params[0], MAX_SPEED) if math.isfinite(r.params[0]) and r.params[0] > 0 else v.cruise
        return ACCEPTED if v.fly([(goal, speed)]) else DENIED

    def home(self, r, now):
        return CommandReply(ACCEPTED, messages=(self.world.telemetry.home_position_msg(self.v.i),))

    def version(self):
        p = self.v.p
        uid = 0x5357_0000_0000 + self.v.sysid + (self.v.spec.network << 8)
        return M.MAVLink_autopilot_version_message(p.capabilities, p.flight_sw_version, 0, 0, 0,
                                                   [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5741, uid)

    def request_message(self, r, now):
        mid = int(r.params[0]) if math.isfinite(r.params[0]) else -1
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return CommandReply(ACCEPTED, messages=(self.version(),))
        if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
            return CommandReply(ACCEPTED, messages=(self.world.telemetry.home_position_msg(self.v.i),))
        if mid in KIND_OF_ID:
            return CommandReply(ACCEPTED, messages=(self.world.one_shot(self.v.i, KIND_OF_ID[mid]),))
        if mid == M.MAVLINK_MSG_ID_PARAM_VALUE:
            return CommandReply(ACCEPTED)
        return UNSUPPORTED

    def set_interval(self, r, now):
        mid = int(r.params[0]) if math.isfinite(r.params[0]) else -1
        us = r.params[1]
        if mid not in KIND_OF_ID:
            return UNSUPPORTED if mid != M.MAVLINK_MSG_ID_HOME_POSITION else ACCEPTED
        k = KIND_OF_ID[mid]
        if not math.isfinite(us) or us > 2**31 - 1:
            return DENIED
        if us < 0:
            self.world.set_interval(self.v.i, k, 0.0)
        elif us == 0:
            self.world.set_interval(self.v.i, k, None)
        else:
            self.world.set_interval(self.v.i, k, max(us / 1e6, self.world.tick_s))
        return ACCEPTED

    def get_interval(self, r, now):
        mid = int(r.params[0]) if math.isfinite(r.params[0]) else -1
        if mid not in KIND_OF_ID:
            return UNSUPPORTED
        sec = self.world.interval(self.v.i, KIND_OF_ID[mid])
        return CommandReply(ACCEPTED, messages=(M.MAVLink_message_interval_message(mid, int(sec * 1e6) if sec > 0 else -1),))

    def change_speed(self, r, now):
        if not (math.isfinite(r.params[1]) and 0 < r.params[1] <= MAX_SPEED):
            return DENIED
        v = self.v
        v.cruise = float(r.params[1])
        if v.fleet.moving[v.i] and v.fleet.vmax[v.i] > v.climb_speed():
            v.fleet.vmax[v.i] = v.cruise
        return ACCEPTED

    # ---- guided setpoints --------------------------------------------------------------------------
    def _global_goal(self, x, y, z, frame, is_int):
        v = self.v
        here = v.fleet.pos[v.i]
        if not (math.isfinite(x) and math.isfinite(y)):
            e, n = float(here[0]), float(here[1])
        else:
            lat, lon = (x / 1e7, y / 1e7) if is_int else (x, y)
            e, n, _ = geodetic_to_enu(lat, lon, 0.0, *self.world.origin)
        if not math.isfinite(z):
            u = float(here[2])
        elif frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT):
            u = z - self.world.origin[2]
        else:
            u = v.home[2] + z
        return (e, n, max(u, 0.5))

    def _guided_ok(self) -> bool:
        v = self.v
        return v.mode == v.p.GUIDED and v.armed and v.airborne

    def guided_item(self, msg):
        v = self.v
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        item = MissionItem.from_msg(msg)
        if not self._guided_ok():
            v.outbox.append(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_ERROR, msg.mission_type))
            return
        ok = v.fly([(v.item_position(item), v.cruise)])
        v.outbox.append(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_ACCEPTED if ok else M.MAV_MISSION_ERROR,
                                                      msg.mission_type))

    def target_global(self, msg):
        if self._guided_ok() and not msg.type_mask & 0b111:
            self.v.fly([(self._global_goal(msg.lat_int, msg.lon_int, msg.alt, msg.coordinate_frame, True), self.v.cruise)])

    def target_local(self, msg):
        v = self.v
        if not self._guided_ok() or msg.type_mask & 0b111:
            return
        if msg.coordinate_frame == M.MAV_FRAME_LOCAL_OFFSET_NED:
            base = v.fleet.pos[v.i]
        else:
            base = v.home
        v.fly([((float(base[0]) + msg.y, float(base[1]) + msg.x, max(float(base[2]) - msg.z, 0.5)), v.cruise)])

    # ---- modes by message --------------------------------------------------------------------------
    def set_mode_msg(self, msg):
        if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            why = self.v.set_mode(int(msg.custom_mode))
            result = DENIED if why else ACCEPTED
            self.v.outbox.append(M.MAVLink_command_ack_message(11, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def data_stream(self, msg):
        names = STREAMS.get(msg.req_stream_id, ())
        for name in names:
            sec = 1.0 / msg.req_message_rate if msg.start_stop and msg.req_message_rate > 0 else 0.0
            self.world.set_interval(self.v.i, K[name], max(sec, self.world.tick_s) if sec else 0.0)

    # ---- parameters --------------------------------------------------------------------------------
    def _value(self, name: str):
        v = self.v
        val, typ = v.params[name]
        return M.MAVLink_param_value_message(name.encode(), val, typ, len(v.param_names), v.param_names.index(name))

    def param_list(self, msg):
        self.v.outbox.extend(self._value(n) for n in self.v.param_names)

    def param_read(self, msg):
        v = self.v
        if msg.param_index >= 0:
            if msg.param_index < len(v.param_names):
                v.outbox.append(self._value(v.param_names[msg.param_index]))
        elif msg.param_id in v.params:
            v.outbox.append(self._value(msg.param_id))

    def param_set(self, msg):
        v = self.v
        name = msg.param_id
        if name not in v.params or not math.isfinite(msg.param_value):
            return
        typ = v.params[name][1]
        val = float(msg.param_value)
        if name in LIMITS:
            lo, hi = LIMITS[name]
            val = min(max(val, lo), hi)          # out of range: clamped, and the PARAM_VALUE says so
        if typ != M.MAV_PARAM_TYPE_REAL32:
            val = float(max(-2**31, min(2**31 - 1, int(val))))
        v.params[name] = (val, typ)
        self._apply(name, val)
        v.outbox.append(self._value(name))

    def _apply(self, name: str, val: float) -> None:
        v, f = self.v, self.v.fleet
        if name in ("WPNAV_SPEED", "SWRM_CRUISE") and val > 0:
            v.cruise = val / 100.0 if name == "WPNAV_SPEED" else val
            other = ("SWRM_CRUISE", v.cruise) if name == "WPNAV_SPEED" else ("WPNAV_SPEED", v.cruise * 100.0)
            v.params[other[0]] = (other[1], v.params[other[0]][1])
        elif name in ("WPNAV_ACCEL", "SWRM_MAX_ACC") and val > 0:
            f.amax[v.i] = val / 100.0 if name == "WPNAV_ACCEL" else val
            other = ("SWRM_MAX_ACC", f.amax[v.i]) if name == "WPNAV_ACCEL" else ("WPNAV_ACCEL", f.amax[v.i] * 100.0)
            v.params[other[0]] = (float(other[1]), v.params[other[0]][1])
        elif name == "BATT_CAPACITY" and val > 0:
            f.capacity[v.i] = val
