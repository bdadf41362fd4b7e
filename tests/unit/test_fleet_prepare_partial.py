"""`swarm run`'s upload phase (groundstation.fleet.prepare.Preparation) after a failed upload: the vehicle,
still heard, is read back, what it holds is logged ("partial mission: items 0..k-1 of the new one") and
the mission uploaded again; after the last attempt the run stops naming what the vehicle holds. The
vehicle is the shared MissionServer with ArduPilot's upload rules (in place) behind a real UDP socket,
refusing item 3 as ArduPilot refuses an item it does not store."""
from __future__ import annotations

import select
import socket
import time
from types import SimpleNamespace

import pytest

from groundstation.fleet.errors import FleetError
from groundstation.fleet.link import VehicleLink
from groundstation.fleet.options import FleetOptions
from groundstation.fleet.prepare import ATTEMPTS, Preparation
from groundstation.fleet.state import Timeline, Vehicle, Vehicles
from groundstation.fleet.track import Tracker
from swarmlink.mavlink.autopilots import ArduCopter
from swarmlink.mavlink.items import MissionItem, mavlink as M
from swarmlink.mavlink.mission_server import MissionServer

ORIGIN = (47.397742, 8.545594, 488.0)
LIMIT = 60.0            # wall s: a safety net, the transfers take milliseconds


def items(n, tag):
    """Waypoints as ArduPilot stores them (frame 3, whole centimetres), item 0 its home."""
    return [MissionItem(seq=k, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT, command=M.MAV_CMD_NAV_WAYPOINT,
                        x=473977420 + 1000 * tag + 10 * k, y=85455940, z=30.0) for k in range(n)]


class Log:
    def __init__(self):
        self.said = []

    def event(self, kind, **f):
        pass

    def say(self, text, level="info"):
        self.said.append((level, text))


class Vehicle1:
    """A vehicle on 127.0.0.1: the MissionServer with ArduPilot's rules, HEARTBEATs from MAVLink 1:1."""

    def __init__(self, refuse_seq=None, drop_final_ack=False):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx = M.MAVLink(None)
        self.peer = None
        self.srv = MissionServer(1, 1, rules=ArduCopter().storage.upload_rules, item_timeout=1.0, retries=7,
                                 validate=lambda it: M.MAV_MISSION_UNSUPPORTED if it.seq == refuse_seq else None)
        self.drop_final_ack = drop_final_ack       # the first MISSION_ACK ACCEPTED is lost on the way

    def serve(self, now):
        while select.select([self.sock], [], [], 0.002)[0]:
            data, self.peer = self.sock.recvfrom(65536)
            for m in self.rx.parse_buffer(data) or []:
                self.send(self.srv.handle(m, now))
        self.send(self.srv.poll(now))

    def send(self, msgs):
        for m in msgs:
            if self.drop_final_ack and m.get_type() == "MISSION_ACK" and m.type == M.MAV_MISSION_ACCEPTED:
                self.drop_final_ack = False
                continue
            if self.peer is not None:
                self.sock.sendto(m.pack(self.mav), self.peer)

    def heartbeat(self):
        self.send([M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3, 3)])

    def prepare(self, link, prep) -> bool:
        """Serve this vehicle, the ground station's link and `prep` until prep is ready (True) or LIMIT
        passed (False); a FleetError of prep goes up. The link and this vehicle are closed after."""
        end = time.monotonic() + LIMIT
        try:
            while time.monotonic() < end:
                now = time.monotonic()
                link.poll(now)
                self.serve(now)
                if self.peer is not None:
                    self.heartbeat()
                link.receive()
                if prep.advance():
                    return True
            return False
        finally:
            link.close()
            self.sock.close()


def test_a_failed_upload_is_read_back_logged_retried_and_finally_named():
    veh = Vehicle1(refuse_seq=3)
    veh.srv.load(0, items(8, tag=1))
    link = VehicleLink(1, f"udpout:127.0.0.1:{veh.port}", ORIGIN)
    log = Log()
    vehicles = Vehicles({1: Vehicle(1, link, Tracker(1, None, (1.0, 1.0, 1.0), {}))})
    new = items(6, tag=2)
    prep = Preparation(vehicles, {1: new}, None, None, log, Timeline(time.monotonic), FleetOptions(),
                       time.monotonic)
    prep.begin()
    with pytest.raises(FleetError) as e:
        veh.prepare(link, prep)
    held = "partial mission: items 0..2 of the new one, then items 3..5 of another one (6 items)"
    assert str(e.value) == ("mission upload to UAV 1 failed: upload: vehicle answered MAV_MISSION_UNSUPPORTED for "
                            f"item 3; the vehicle now holds {held}")
    retried = [t for lvl, t in log.said if lvl == "warning"]
    assert len(retried) == ATTEMPTS - 1 and all(held in t and "uploading again" in t for t in retried)
    assert list(veh.srv.items()) == new[:3] + items(8, tag=1)[3:6]      # ArduPilot's in-place store


def test_a_lost_final_ack_is_verified_by_the_read_back_not_uploaded_again():
    """ArduPilot answers the re-sent last item MAV_MISSION_ERROR (GCS_MAVLINK::handle_mission_item,
    libraries/GCS_MAVLink/GCS_Common.cpp: not receiving); the CHECK read-back is the new mission, so the
    vehicle is ready after one upload, with no warning and no second upload."""
    veh = Vehicle1(drop_final_ack=True)
    veh.srv.load(0, items(8, tag=1))
    link = VehicleLink(1, f"udpout:127.0.0.1:{veh.port}", ORIGIN)
    log = Log()
    vehicles = Vehicles({1: Vehicle(1, link, Tracker(1, None, (1.0, 1.0, 1.0), {}))})
    new = items(6, tag=2)
    new[1] = MissionItem(seq=1, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT, command=M.MAV_CMD_NAV_TAKEOFF, z=30.0)
    new[5] = MissionItem(seq=5, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT, command=M.MAV_CMD_NAV_LAND,
                         param4=1.0, x=new[4].x, y=new[4].y)          # as ArduPilot stores it
    prep = Preparation(vehicles, {1: new}, SimpleNamespace(mission=SimpleNamespace(origin=ORIGIN)), None, log,
                       Timeline(time.monotonic), FleetOptions(), time.monotonic)
    prep.begin()
    done = veh.prepare(link, prep)
    assert done and not veh.drop_final_ack and prep.attempts[1] == 1, log.said
    assert not [t for lvl, t in log.said if lvl == "warning"]
    assert any("MAV_MISSION_ERROR" in t and "verified by the read-back" in t for _, t in log.said), log.said
    assert list(veh.srv.items()) == new
