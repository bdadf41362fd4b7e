"""MissionOps.take_sidecar and the read-back of a PX4 vehicle's mission, in every order they can meet:
the agent's sidecar before the read-back, after it, a stale one (of a mission the vehicle no longer
flies) and one of another mission. The read-back is a real MissionClient download fed with pymavlink
messages; the vehicle is tracked along a mission only with the sidecar that belongs to it."""
from __future__ import annotations

import socket

import pytest

from groundstation.fleet.link import GCS_COMPID, GCS_SYSID, VehicleLink
from groundstation.fleet.missionops import MissionOps
from groundstation.fleet.state import MissionClock, Vehicle, Vehicles
from groundstation.fleet.track import Tracker
from swarmlink.mavlink.autopilots import PX4Multicopter
from swarmlink.mavlink.codec import over_the_wire
from swarmlink.mavlink.items import mavlink as M
from swarmlink.mavlink.slackmeta import MissionSchedule, MissionVisit, TargetMeta, encode_with_sidecar, flavor_for

ORIGIN = (47.397742, 8.545594, 488.0)
UAV = 3


def px4_mission(targets, version=1):
    """(the items as PX4 hands them back, their Sidecar)."""
    ap = PX4Multicopter()
    vs = tuple(MissionVisit(TargetMeta(t, 300.0, 5.0, 20.0, 10.0 * t, 9.0 * t, version), (40.0 * t, 10.0, 30.0),
                            4.0, ((40.0 * t, 10.0, 30.0),)) for t in targets)
    items, sc = encode_with_sidecar(MissionSchedule(start=(0.0, 0.0, 30.0), visits=vs), ORIGIN, flavor_for(ap),
                                    ap.storage)
    return ap.storage.expected_download(items), sc


class Log:
    def __init__(self):
        self.said = []

    def event(self, kind, **f):
        pass

    def say(self, text, level="info"):
        self.said.append(text)


class Run:
    def __init__(self):
        self.w = 0.0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        link = VehicleLink(UAV, f"udpout:127.0.0.1:{self.sock.getsockname()[1]}", ORIGIN, wall=lambda: self.w,
                           autopilot=PX4Multicopter())
        self.vehicles = Vehicles({UAV: Vehicle(UAV, link, Tracker(UAV, None, (1.0, 1.0, 1.0), {}))})
        self.log = Log()
        self.ops = MissionOps(self.vehicles, None, ORIGIN, self.log, MissionClock(self.vehicles), lambda: self.w)

    @property
    def v(self):
        return self.vehicles[UAV]

    def read_back(self, items):
        """The vehicle's mission changed on board: MissionOps downloads it (over the real client)."""
        self.ops.reread(UAV)
        self.ops.poll()
        c = self.v.link.mission
        out = c.poll(self.w)
        assert [m.get_type() for m in out] == ["MISSION_REQUEST_LIST"]
        out = c.handle(over_the_wire(M.MAVLink_mission_count_message(GCS_SYSID, GCS_COMPID, len(items), 0), UAV, 1),
                       self.w)
        while out and out[0].get_type() == "MISSION_REQUEST_INT":
            out = c.handle(over_the_wire(items[out[0].seq].to_int_msg(GCS_SYSID, GCS_COMPID), UAV, 1), self.w)
        self.ops.poll()
        assert not self.ops.busy(UAV)

    def tracked(self):
        s = self.v.tracker.schedule
        return None if s is None else [vis.target for vis in s.visits]

    def close(self):
        self.v.link.close()
        self.sock.close()


@pytest.fixture
def r():
    run = Run()
    yield run
    run.close()


def test_sidecar_before_the_read_back_is_used_by_it(r):
    items, sc = px4_mission([1, 2])
    assert r.ops.take_sidecar(UAV, sc.to_json())
    assert r.tracked() is None                      # nothing read back yet: nothing to track along
    r.read_back(items)
    assert r.tracked() == [1, 2] and r.ops.sidecars[UAV] == sc


def test_sidecar_after_the_read_back_tracks_the_vehicle_at_once(r):
    items, sc = px4_mission([4])
    r.read_back(items)
    assert r.tracked() is None                      # a PX4 mission alone holds no metadata
    assert r.ops.take_sidecar(UAV, sc.to_json())
    assert r.tracked() == [4]


def test_a_stale_sidecar_is_kept_but_not_used_for_a_newer_mission(r):
    old_items, old_sc = px4_mission([1, 2])
    new_items, new_sc = px4_mission([1, 2, 5], version=2)
    r.read_back(new_items)
    assert r.ops.take_sidecar(UAV, old_sc.to_json())    # late: the mission it belongs to is gone
    assert r.tracked() is None
    assert r.ops.take_sidecar(UAV, new_sc.to_json())
    assert r.tracked() == [1, 2, 5]
    r.read_back(old_items)                          # the agent went back to the older mission: its sidecar
    assert r.tracked() == [1, 2] and r.ops.sidecars[UAV] == old_sc


def test_a_sidecar_of_another_mission_is_never_applied(r):
    items, _ = px4_mission([7])
    _, other = px4_mission([8])
    r.read_back(items)
    assert r.ops.take_sidecar(UAV, other.to_json())
    assert r.tracked() is None
    r.read_back(items)
    assert r.tracked() is None
    assert not r.ops.take_sidecar(UAV, "{not json")
    assert any("sidecar refused" in s for s in r.log.said)
