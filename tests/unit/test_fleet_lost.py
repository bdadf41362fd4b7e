"""groundstation.fleet.lost.LinkWatch tells a starved ground station from a silent vehicle (issue 18):
a stall of the ground station's loop (it served no link while the vehicles went on) declares nobody
lost once what arrived meanwhile is read, even when one vehicle's datagrams are read a turn after
the others'; a vehicle silent while the others are heard is lost once the silence outlasts the
mission-time limit, the served-time floor and the grace; a fleet silent all at once is not lost.

Real VehicleLinks on loopback sockets, frames packed by pymavlink, an injected wall clock."""
from __future__ import annotations

import socket
import time

from groundstation.fleet.link import VehicleLink
from groundstation.fleet.lost import ALL_SILENT, SERVED_FLOOR, LinkWatch
from groundstation.fleet.options import FleetOptions
from groundstation.fleet.state import MissionClock, Targets, Vehicle, Vehicles
from groundstation.fleet.track import Tracker
from swarmlink.mavlink.items import mavlink as M
from runlog import RunLog

ORIGIN = (47.397742, 8.545594, 488.0)
SPEED = 20.0


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


class Sim:
    """Two (or n) emulated vehicles on loopback sockets and the ground station's view of them."""

    def __init__(self, n=2):
        self.wall = Clock()
        self.socks, links = {}, {}
        for u in range(1, n + 1):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            self.socks[u] = s
            links[u] = VehicleLink(u, f"udpout:127.0.0.1:{s.getsockname()[1]}", ORIGIN, speed=SPEED, wall=self.wall)
        self.targets = Targets({}, {})
        self.vehicles = Vehicles({u: Vehicle(u, links[u], Tracker(u, None, (1.0, 1.0, 1.0), {})) for u in links})
        self.clock = MissionClock(self.vehicles)
        self.log = RunLog()
        self.watch = LinkWatch(self.vehicles, self.targets, self.clock, self.log, None,
                               FleetOptions(speed=SPEED, lost_after=3.0), self.wall)
        self.boot = {u: 10.0 for u in links}         # each vehicle's sim clock, s
        for u in links:
            self.send(u)
        for u in links:
            self.read(u)
        self.clock.start(10.0)

    def close(self):
        for u, v in self.vehicles.items():
            v.link.close()
            self.socks[u].close()

    def send(self, u):
        mav = M.MAVLink(None, srcSystem=u, srcComponent=1)
        dest = self.vehicles[u].link.conn.conn.port.getsockname()
        hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 3, 4, 3)
        pos = M.MAVLink_global_position_int_message(int(self.boot[u] * 1000), int(ORIGIN[0] * 1e7),
                                                    int(ORIGIN[1] * 1e7), 518000, 30000, 0, 0, 0, 0)
        for m in (hb, pos):
            self.socks[u].sendto(m.pack(mav), dest)

    def read(self, u):
        end = time.monotonic() + 5.0                  # safety net only: loopback delivery is immediate
        while not self.vehicles[u].link.receive() and time.monotonic() < end:
            time.sleep(0.001)

    def turn(self, dt=0.02, heard=(1, 2)):
        """One loop turn of dt wall s: the vehicles in `heard` sent and were read, then the check."""
        self.wall.t += dt
        for u in self.boot:                           # sim time passes for all, heard or not
            self.boot[u] += dt * SPEED
        for u in heard:
            self.send(u)
            self.read(u)
        self.watch.check()

    def lost(self):
        return [u for u, v in self.vehicles.items() if v.lost]


def test_a_stalled_ground_station_declares_nobody_lost():
    s = Sim()
    try:
        for _ in range(20):
            s.turn()
        s.wall.t += 8.0                               # the loop served nothing for 8 wall s (160 sim s) ...
        for u in (1, 2):
            s.boot[u] += 8.0 * SPEED
            s.send(u)                                 # ... while the vehicles went on
        s.read(1)                                     # UAV 1's datagrams are read first ...
        s.clock.now()
        s.watch.check()
        assert s.lost() == []
        s.turn(heard=(2,))                            # ... UAV 2's (and UAV 1's next) a turn later
        s.turn()
        for _ in range(50):
            s.turn()
        assert s.lost() == []
        assert not [e for e in s.log.events if e[0] == "link"]
    finally:
        s.close()


def test_a_silent_vehicle_is_lost_once_its_silence_outlasts_every_floor():
    s = Sim()
    try:
        for _ in range(10):
            s.turn()
        turns = 0
        while not s.lost() and turns < 500:
            s.turn(heard=(1,))                        # UAV 2 is silent, UAV 1 heard
            turns += 1
        assert s.lost() == [2]
        silent = turns * 0.02
        assert silent >= SERVED_FLOOR and silent * SPEED > 3.0      # neither floor alone decided
        assert [f["state"] for k, f in s.log.events if k == "link"] == ["lost"]
        for _ in range(10):
            s.turn(heard=(1,))                        # still silent: lost, not "regained" by a short silence
        assert s.lost() == [2] and [f["state"] for k, f in s.log.events if k == "link"] == ["lost"]
        for _ in range(5):
            s.turn()                                  # heard again: regained
        assert s.lost() == [] and [f["state"] for k, f in s.log.events if k == "link"] == ["lost", "regained"]
    finally:
        s.close()


def test_turns_that_ran_long_count_little_towards_a_loss():
    s = Sim()
    try:
        for _ in range(10):
            s.turn()
        for _ in range(2):
            s.turn(dt=2.0, heard=(1,))                # a starved loop: 2 wall s per turn, 4 s at face value
        assert s.lost() == []                         # served: 2 turns x MAX_TURN, not past the floor
    finally:
        s.close()


def test_a_fleet_silent_all_at_once_is_not_lost():
    s = Sim()
    try:
        for _ in range(10):
            s.turn()
        for _ in range(int((SERVED_FLOOR + ALL_SILENT) / 0.05) - 10):
            s.turn(dt=0.05, heard=())                 # the emulator (or the radio) stopped for everyone
        assert s.lost() == []
    finally:
        s.close()


def test_the_vehicle_read_a_turn_late_after_an_emulator_stall_is_not_lost():
    s = Sim()
    try:
        for _ in range(10):
            s.turn()
        for _ in range(100):
            s.turn(heard=())                          # the emulator stalled 2 wall s; the loop served on
        s.turn(heard=(1,))                            # it resumes: UAV 1's datagrams (40 sim s later) first ...
        s.turn(heard=(1, 2))                          # ... UAV 2's a turn after
        for _ in range(20):
            s.turn()
        assert s.lost() == [] and not [e for e in s.log.events if e[0] == "link"]      # never lost, not even briefly
    finally:
        s.close()


def test_a_check_reads_each_vehicle_clock_a_bounded_number_of_times():
    """The mission time is read once per check, not once per vehicle: each read looks at every
    vehicle's clock, so at 250 vehicles a read per vehicle cost 62,500 clock reads a turn."""
    n = 40
    s = Sim(n)
    try:
        reads = [0]
        for v in s.vehicles.values():
            real = v.link.sim_now

            def counted(real=real):
                reads[0] += 1
                return real()
            v.link.sim_now = counted
        s.turn(heard=tuple(range(1, n + 1)))
        reads[0] = 0
        s.watch.check()
        assert 0 < reads[0] <= 2 * n
        assert s.lost() == []
    finally:
        s.close()
