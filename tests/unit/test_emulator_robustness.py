"""Odd and hostile field values never raise inside the vehicle logic (every handler, every state)."""
from __future__ import annotations

import math
import random

from emulator import Box, EmulatorConfig, VehicleSpec
from emulator.harness import Harness, simple_mission
from swarmlink.mavlink.items import mavlink as M

ORIGIN = (47.397742, 8.545594, 488.0)
ODD = [0.0, -1.0, 1.0, 3.0, 4.0, 9.0, 21196.0, 1e9, -1e9, 3.4e38, math.nan, math.inf, -math.inf, 0.5, 250.0]
COMMANDS = [400, 22, 176, 300, 224, 192, 20, 21, 410, 512, 520, 511, 510, 178, 31010, 0, 65535]


def _odd(r):
    return r.choice(ODD) if r.random() < 0.7 else r.uniform(-1e4, 1e4)


def _int32(r):
    return r.choice([0, 1, -1, 2**31 - 1, -2**31, 473977420, 85455940, r.randint(-2**31, 2**31 - 1)])


def _messages(r):
    yield M.MAVLink_command_long_message(1, 1, r.choice(COMMANDS), r.randint(0, 3), *[_odd(r) for _ in range(7)])
    yield M.MAVLink_command_int_message(1, 1, r.choice([0, 3, 5, 6, 2, 11]), r.choice(COMMANDS), 0, 0,
                                        *[_odd(r) for _ in range(4)], _int32(r), _int32(r), _odd(r))
    yield M.MAVLink_param_set_message(1, 1, r.choice([b"WPNAV_SPEED", b"WPNAV_ACCEL", b"RTL_ALT", b"LAND_SPEED",
                                                       b"SWRM_CRUISE", b"BATT_CAPACITY", b"WPNAV_SPEED_UP"]),
                                      _odd(r), r.choice([2, 4, 6, 9]))
    yield M.MAVLink_set_position_target_global_int_message(0, 1, 1, r.choice([0, 5, 6, 11]), r.choice([0, 7, 0xFF8]),
                                                           _int32(r), _int32(r), _odd(r), *[0.0] * 8)
    yield M.MAVLink_set_position_target_local_ned_message(0, 1, 1, r.choice([1, 7, 9]), 0, _odd(r), _odd(r), _odd(r),
                                                          *[0.0] * 8)
    yield M.MAVLink_mission_item_int_message(1, 1, 0, r.choice([0, 3, 6, 2]), 16, 2, 1, 0, 0, 0, 0,
                                             _int32(r), _int32(r), _odd(r), 0)
    yield M.MAVLink_set_mode_message(1, r.choice([0, 1, 129]), r.choice([0, 3, 4, 5, 6, 9, 17, 99, 2**32 - 1]))
    yield M.MAVLink_request_data_stream_message(1, 1, r.randint(0, 12), r.randint(0, 65535), r.randint(0, 1))
    yield M.MAVLink_param_request_read_message(1, 1, b"", r.randint(-32768, 32767))


def test_fuzzed_commands_params_and_setpoints_never_raise():
    r = random.Random(4)
    cfg = EmulatorConfig(vehicles=(VehicleSpec(1),), origin=ORIGIN, obstacles=(Box((30, -5, 0), (40, 5, 50)),))
    for round_ in range(4):
        h = Harness(cfg)
        h.upload(0, simple_mission(ORIGIN, [(50.0, 0.0), (0.0, 40.0)], alt=10.0, hold=2.0))
        h.command(0, M.MAV_CMD_DO_SET_MODE, 1, 4)
        h.command(0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        h.command(0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10)
        for step in range(150):
            for m in _messages(r):
                if r.random() < 0.3:
                    h.send(0, m)
            h.tick(r.randint(1, 10))
        assert h.emu.stats["errors"] == 0
        st = h.emu.state(0)
        assert all(math.isfinite(c) for c in st["position"]) and st["position"][2] >= 0.0
