"""The telemetry an accelerated run asks for (groundstation.fleet.streams), and a link's fair share of
each loop turn (groundstation.fleet.link.READ_PER_TURN): real loopback sockets, the real emulator on a
lock-step clock, frames packed by pymavlink."""
from __future__ import annotations

import socket
import time

from emulator import Emulator, EmulatorConfig, LockstepClock, grid
from emulator.telemetry import K
from groundstation.fleet.link import READ_PER_TURN, FleetIO
from groundstation.fleet.streams import MAX_INTERVAL, NEED, intervals
from swarmlink.mavlink.items import mavlink as M

GPI, MC = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_MISSION_CURRENT
SYS, ATT = M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_ATTITUDE
ORIGIN = (47.397742, 8.545594, 488.0)


def test_real_time_asks_for_nothing_and_speed_keeps_wall_rates_within_the_runtimes_needs():
    assert intervals(1.0) == {} and intervals(0.5) == {}
    at20 = intervals(20.0)
    # what the runtime needs stays at least once a vehicle second; the rest at its real-time wall rate
    # (MISSION_CURRENT is needed once a second: what autopilots send anyway, so not asked)
    assert at20 == {GPI: int(NEED * 1e6), SYS: 20_000_000, ATT: 20_000_000}
    assert MC not in intervals(1000.0) and M.MAVLINK_MSG_ID_HEARTBEAT not in intervals(1000.0)
    assert intervals(2.0) == {GPI: 400_000, SYS: 2_000_000, ATT: 2_000_000}   # MISSION_CURRENT: its default
    assert intervals(1000.0)[SYS] == int(MAX_INTERVAL * 1e6)                   # what ArduPilot honours at most


def test_an_accelerated_run_gets_the_streams_it_asked_for_from_the_emulated_autopilot():
    emu = Emulator(EmulatorConfig(vehicles=grid(1), base_ports=(0,)), clock=LockstepClock()).start()
    port = emu.address(1)[1]
    io = FleetIO({1: f"udpout:127.0.0.1:{port}"}, ORIGIN, speed=20.0)
    counts: dict[str, int] = {}
    vl = io[1]
    vl.listeners.append(lambda link, msg: counts.__setitem__(msg.get_type(), counts.get(msg.get_type(), 0) + 1))
    try:
        emu.step(1)
        assert io.run_until(lambda: vl.heard and vl.stream_ops and all(op.done for op in vl.stream_ops), 20.0)
        assert all(op.result.ok for op in vl.stream_ops), [op.result for op in vl.stream_ops]
        got = emu.call(lambda e: {k: e.interval(0, K[k]) for k in ("GLOBAL_POSITION_INT", "MISSION_CURRENT",
                                                                   "SYS_STATUS", "ATTITUDE", "HEARTBEAT")})
        assert got == {"GLOBAL_POSITION_INT": 1.0, "MISSION_CURRENT": 1.0, "SYS_STATUS": 20.0, "ATTITUDE": 20.0,
                       "HEARTBEAT": 1.0}
        counts.clear()
        for _ in range(40):                       # 40 vehicle seconds, the link read between steps
            emu.advance(1.0)
            io.run_until(lambda: False, 0.01)
        end = time.monotonic() + 10.0             # safety net only: what was sent is on loopback
        while counts.get("HEARTBEAT", 0) < 40 and time.monotonic() < end:
            io.step(0.01)
        assert 38 <= counts.get("GLOBAL_POSITION_INT", 0) <= 42, counts     # 1 Hz, not the default 5 Hz
        assert 1 <= counts.get("SYS_STATUS", 0) <= 3 and 1 <= counts.get("ATTITUDE", 0) <= 3, counts
        assert counts.get("HEARTBEAT", 0) >= 38, counts
    finally:
        io.close()
        emu.stop()


def test_a_flooded_link_reads_a_bounded_share_per_turn_and_the_rest_on_later_turns():
    flood, quiet = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    for s in (flood, quiet):
        s.bind(("127.0.0.1", 0))
    io = FleetIO({1: f"udpout:127.0.0.1:{flood.getsockname()[1]}", 2: f"udpout:127.0.0.1:{quiet.getsockname()[1]}"},
                 ORIGIN)
    try:
        io.step(0.0)                              # our first datagrams: the sockets are bound and known
        hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 3, 0, 3)
        n = 4 * READ_PER_TURN                     # what the socket buffer holds
        for k in range(n):
            flood.sendto(hb.pack(M.MAVLink(None, srcSystem=1, srcComponent=1)), io[1].conn.conn.port.getsockname())
        quiet.sendto(hb.pack(M.MAVLink(None, srcSystem=2, srcComponent=1)), io[2].conn.conn.port.getsockname())
        end = time.monotonic() + 10.0             # safety net only: loopback delivery is immediate
        while not io[2].heard and time.monotonic() < end:
            io.step(0.01)
        assert io[2].heard
        assert io[1].conn.received <= READ_PER_TURN * 2     # the flood did not keep the quiet link waiting
        turns = 0
        while io[1].conn.received < n and time.monotonic() < end:
            io.step(0.01)
            turns += 1
        assert io[1].conn.received == n and turns >= n // READ_PER_TURN - 2   # all read, turn by turn
    finally:
        io.close()
        flood.close()
        quiet.close()

