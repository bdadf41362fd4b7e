"""groundstation.fleet.custody: the race of issue 18 - the ground station re-uploads a vehicle's mission
with an added target while the vehicle's agent uploads its own edit made from the mission before it;
the agent's upload lands last and the target is gone from every mission. Custody sees that no live
vehicle holds it any more and places it again, one epoch above any seen; a handover between two
read-backs, a target an agent claims or closed, and one offered to the swarm are left alone.

Real run state (Targets, Vehicles with VehicleLinks on loopback sockets and Trackers fed decoded
missions, MissionOps), a placer that records what it is asked to place, fake clocks."""
from __future__ import annotations

import socket

import pytest

from groundstation.fleet.custody import ORPHAN_AFTER, Custody
from groundstation.fleet.link import VehicleLink
from groundstation.fleet.missionops import MissionOps
from groundstation.fleet.state import MissionClock, Targets, Vehicle, Vehicles
from groundstation.fleet.track import Tracker
from swarmlink.collab.messages import Claims
from swarmlink.mavlink.slackmeta import ARDUPILOT, MissionSchedule, MissionVisit, TargetMeta, decode, encode
from runlog import RunLog

ORIGIN = (47.397742, 8.545594, 488.0)


def mission(visits, version=1):
    vs = tuple(MissionVisit(meta=TargetMeta(target=t, deadline=200.0, slack=0.0, latest_start=0.0, start=0.0,
                                            arrival=0.0, version=version), position=p, hold=10.0, path=(p,))
               for t, p in visits)
    return decode(encode(MissionSchedule(start=(0.0, 0.0, 30.0), visits=vs), ORIGIN, ARDUPILOT), ORIGIN)


class Placer:
    def __init__(self):
        self.asked = []

    def flying(self):
        return [1]

    def place(self, targets):
        self.asked.append([(t.target, t.epoch) for t in targets])
        return {"placed": {t.target: (1, 50.0, False) for t in targets}, "unplaced": [], "how": "insertion"}


class Run:
    def __init__(self):
        self.w = 0.0
        pos = {1: (100.0, 0.0, 30.0), 2: (200.0, 0.0, 30.0), 21: (400.0, 250.0, 30.0)}
        self.targets = Targets({1: 200.0, 2: 200.0}, {1: pos[1], 2: pos[2]}, next_id=3)
        self.pos = pos
        self.socks = {u: socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for u in (1, 2)}
        links = {}
        for u, s in self.socks.items():
            s.bind(("127.0.0.1", 0))
            links[u] = VehicleLink(u, f"udpout:127.0.0.1:{s.getsockname()[1]}", ORIGIN, wall=self.wall)
        self.vehicles = Vehicles({u: Vehicle(u, links[u], Tracker(u, None, (1.0, 1.0, 1.0), self.targets.deadlines))
                                  for u in (1, 2)})
        self.clock = MissionClock(self.vehicles)
        self.clock.start_sim = 0.0                          # flying
        self.log, self.placer, self.claims = RunLog(), Placer(), {}
        self.missions = MissionOps(self.vehicles, None, ORIGIN, self.log, self.clock, self.wall)
        self.custody = Custody(self.vehicles, self.targets, self.missions, self.placer, self.log, self.clock,
                               self.claims, self.wall)

    def wall(self):
        return self.w

    def close(self):
        for u, v in self.vehicles.items():
            v.link.close()
            self.socks[u].close()

    def read_back(self, uav, visits, version=1):
        """The vehicle's mission as the ground station downloaded it."""
        self.vehicles[uav].tracker.set_schedule(mission([(t, self.pos[t]) for t in visits], version))

    def run_for(self, seconds):
        end = self.w + seconds
        while self.w < end:
            self.w += 0.1
            self.custody.check()


@pytest.fixture
def r():
    run = Run()
    yield run
    run.close()


def test_a_target_lost_to_racing_uploads_is_placed_again_one_epoch_up(r):
    r.read_back(1, [1])
    r.read_back(2, [2])
    r.targets.add(21, r.pos[21], 200.0)                     # `swarm target add`: placed on UAV 2 at epoch 1
    r.targets.epochs[21] = 1
    r.read_back(2, [2, 21])                                 # the ground station's upload landed ...
    r.run_for(ORPHAN_AFTER * 2)
    assert r.placer.asked == []
    r.read_back(2, [2])                                     # ... then the agent's, made before it: 21 is gone
    r.run_for(ORPHAN_AFTER / 2)
    assert r.placer.asked == []                             # a moment unheld: maybe a handover in between
    r.run_for(ORPHAN_AFTER)
    assert r.placer.asked == [[(21, 2)]]
    r.read_back(1, [1, 21], version=2)                      # placed again: held, not asked twice
    r.run_for(ORPHAN_AFTER * 2)
    assert r.placer.asked == [[(21, 2)]] and r.custody.replaced == [21]


def test_the_new_epoch_is_above_every_epoch_seen_in_missions(r):
    r.read_back(1, [1])
    r.read_back(2, [2], version=4)                          # target 2 went through handovers: epoch 4
    r.run_for(0.5)
    r.read_back(2, [])
    r.run_for(ORPHAN_AFTER + 1.0)
    assert r.placer.asked == [[(2, 5)]]


def test_claims_and_closed_targets_hold_what_missions_do_not(r):
    r.read_back(1, [1])
    r.read_back(2, [])
    r.claims[2] = (r.w, Claims(uav=2, owned=((2, 3),)))      # its agent owns it (its upload is under way)
    r.run_for(1.0)
    r.claims[2] = (r.w, Claims(uav=2, owned=(), closed=(2,)))   # skipped by its policy: settled
    r.run_for(1.5)
    assert r.placer.asked == []
    r.run_for(3.0)                                          # claims that old count for nothing
    assert r.placer.asked == [[(2, 4)]]


def test_done_offered_and_pending_targets_are_not_orphans(r):
    r.read_back(1, [])
    r.read_back(2, [])
    r.targets.record_done({"target": 1, "uav": 1, "late": False})
    r.missions.replace(2, mission([(2, r.pos[2])]))          # waiting to be uploaded: held
    r.targets.add(21, r.pos[21], 200.0)
    r.targets.offered.add(21)                               # the swarm's to place (groundstation.fleet.adds)
    r.run_for(ORPHAN_AFTER * 2)
    assert r.placer.asked == []


def test_a_lost_vehicles_mission_holds_nothing(r):
    r.read_back(1, [1])
    r.read_back(2, [2])
    r.vehicles[2].lost = True                               # its orphans are groundstation.fleet.lost's
    r.run_for(ORPHAN_AFTER + 0.5)
    assert r.placer.asked == [[(2, 2)]]
