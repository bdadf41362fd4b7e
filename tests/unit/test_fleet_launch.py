"""groundstation.fleet.launch: a mode change whose every re-send went unanswered is sent again while its
vehicle is still heard (its answers were only late: a backlogged link), a repeated take-off is not,
and a vehicle no longer heard fails the step (real loopback sockets, frames packed by pymavlink, an
injected wall clock that moves with every reading so the command timeouts pass at once)."""
from __future__ import annotations

import socket

import pytest

from groundstation import scenario as sc
from groundstation.fleet.errors import FleetError
from groundstation.fleet.launch import AGAIN_ROUNDS, Launch
from groundstation.fleet.link import FleetIO
from groundstation.fleet.loop import Pump
from groundstation.fleet.state import MissionClock, RunStatus, Timeline, Vehicle, Vehicles
from groundstation.fleet.track import Tracker
from swarmlink.mavlink.autopilots import Command
from swarmlink.mavlink.items import mavlink as M

from scenario_files import toml

SCENARIO = toml("launch-unit", uavs={1: (0, 0, 30)}, targets={1: ((50, 0, 30), 100.0)},
                quad={"detect": 1.0, "handle": 1.0, "assess": 1.0})


class Ticking:
    def __init__(self):
        self.t = 1000.0

    def __call__(self) -> float:
        self.t += 0.05
        return self.t


class Autopilot:
    """The vehicle's side on a real socket, stepped between the loop's turns: it sends a HEARTBEAT
    each turn while `alive`, and answers a command only after `ignore` copies of it (of that command)."""

    def __init__(self, ignore: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx = M.MAVLink(None)
        self.ignore, self.alive, self.got, self.gcs = ignore, True, [], None

    def tick(self) -> None:
        while True:
            try:
                data, self.gcs = self.sock.recvfrom(4096)
            except BlockingIOError:
                break
            for m in self.rx.parse_buffer(data) or []:
                if m.get_type() == "COMMAND_LONG":
                    self.got.append(m.command)
                    if self.got.count(m.command) > self.ignore:
                        self._send(M.MAVLink_command_ack_message(m.command, M.MAV_RESULT_ACCEPTED, 0, 0, 255, 190))
        if self.alive and self.gcs is not None:
            self._send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 4, 0, 3))

    def _send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.gcs)


def launch_with(ap: Autopilot):
    s = sc.loads(SCENARIO, "launch.toml")
    wall = Ticking()
    io = FleetIO({1: f"udpout:127.0.0.1:{ap.sock.getsockname()[1]}"}, (47.397742, 8.545594, 488.0), wall=wall)
    vehicles = Vehicles({1: Vehicle(1, io[1], Tracker(1, None, (1.0, 1.0, 1.0), {}))})
    pump = Pump(io, ap)                                   # the autopilot runs between the loop's turns
    return io, Launch(s, vehicles, io, pump, RunStatus(), MissionClock(vehicles), Timeline(wall), None, 1.0)


def mode(custom: int) -> Command:
    return Command(M.MAV_CMD_DO_SET_MODE, (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom))


def test_a_mode_change_unanswered_through_its_resends_is_sent_again_while_the_vehicle_is_heard():
    ap = Autopilot(ignore=6 + 3)                          # a whole command's 6 sends, and some of the next
    io, launch = launch_with(ap)
    try:
        launch._steps({1: (mode(3),)}, "mission start", 120.0)
        assert ap.got.count(M.MAV_CMD_DO_SET_MODE) == 10  # answered at last, by the second command
    finally:
        io.close()
        ap.sock.close()


def test_the_rounds_are_bounded_and_a_take_off_is_never_repeated():
    ap = Autopilot(ignore=10_000)
    io, launch = launch_with(ap)
    try:
        with pytest.raises(FleetError, match="refused"):
            launch._steps({1: (mode(3),)}, "mission start", 300.0)
        assert ap.got.count(M.MAV_CMD_DO_SET_MODE) == 6 * (1 + AGAIN_ROUNDS)
        ap.got.clear()
        with pytest.raises(FleetError, match="refused"):
            launch._steps({1: (Command(M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, 30.0)),)}, "take-off", 300.0)
        assert ap.got == [M.MAV_CMD_NAV_TAKEOFF] * 6    # one command's re-sends, never a second take-off
    finally:
        io.close()
        ap.sock.close()


def test_a_vehicle_no_longer_heard_is_not_asked_again():
    ap = Autopilot(ignore=10_000)
    io, launch = launch_with(ap)
    try:
        io.run_until(lambda: io[1].heard, 5.0, idle=ap.tick)
        ap.alive = False                                  # silent from now on
        with pytest.raises(FleetError, match="refused"):
            launch._steps({1: (mode(3),)}, "mission start", 300.0)
        assert ap.got.count(M.MAV_CMD_DO_SET_MODE) == 6
    finally:
        io.close()
        ap.sock.close()
