"""Reattach (groundstation.fleet.resume) and a PX4 mission whose sidecar the resumed ground station does
not have (its agent changed it while no ground station ran): it asks (the plan publication the agents
answer), decodes the mission once the agent's sidecar comes (MissionOps.take_sidecar), and ends with a
FleetError naming the vehicle when no answer comes within SIDECAR_WAIT. The read-back is a real
MissionClient download fed with pymavlink messages; the wall clock is fake."""
from __future__ import annotations

import socket

import pytest

from groundstation.fleet.errors import FleetError
from groundstation.fleet.link import GCS_COMPID, GCS_SYSID, VehicleLink
from groundstation.fleet.missionops import MissionOps
from groundstation.fleet.options import FleetOptions
from groundstation.fleet.resume import SIDECAR_WAIT, Reattach, Stage
from groundstation.fleet.state import MissionClock, Targets, Timeline, Vehicle, Vehicles
from groundstation.fleet.track import Tracker
from swarmlink.mavlink.autopilots import PX4Multicopter
from swarmlink.mavlink.codec import over_the_wire
from swarmlink.mavlink.items import mavlink as M
from swarmlink.mavlink.slackmeta import MissionSchedule, MissionVisit, TargetMeta, encode_with_sidecar, flavor_for

ORIGIN = (47.397742, 8.545594, 488.0)
UAV = 3
POS = {t: (40.0 * t, 10.0, 30.0) for t in (1, 2, 3)}


def px4_mission(targets):
    ap = PX4Multicopter()
    vs = tuple(MissionVisit(TargetMeta(t, 300.0, 5.0, 200.0, 10.0 * t, 9.0 * t, 1), POS[t], 4.0, (POS[t],))
               for t in targets)
    items, sc = encode_with_sidecar(MissionSchedule(start=(0.0, 0.0, 30.0), visits=vs), ORIGIN, flavor_for(ap),
                                    ap.storage)
    return ap.storage.expected_download(items), sc


class Log:
    def __init__(self, clock):
        self.clock, self.said = clock, []

    def event(self, kind, **f):
        pass

    def say(self, text, level="info"):
        self.said.append(text)


class Resume:
    def __init__(self):
        self.w = 0.0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.link = VehicleLink(UAV, f"udpout:127.0.0.1:{self.sock.getsockname()[1]}", ORIGIN, wall=lambda: self.w,
                                autopilot=PX4Multicopter())
        self.vehicles = Vehicles({UAV: Vehicle(UAV, self.link, Tracker(UAV, None, (1.0, 1.0, 1.0), {}))})
        clock = MissionClock(self.vehicles)
        self.log = Log(clock)
        self.ops = MissionOps(self.vehicles, None, ORIGIN, self.log, clock, lambda: self.w)
        self.asked = 0
        self.r = Reattach(self.vehicles, Targets({t: 300.0 for t in POS}, dict(POS)), self.ops, self.log,
                          Timeline(lambda: self.w), FleetOptions(), lambda: self.w, ask=self.ask)

    def ask(self):
        self.asked += 1

    def read(self, items):
        """The vehicle is heard; Reattach downloads its mission (answered message by message)."""
        self.link.heard = True
        self.r.begin()
        self.r.advance()
        c = self.link.mission
        out = c.poll(self.w)
        assert [m.get_type() for m in out] == ["MISSION_REQUEST_LIST"]
        out = c.handle(over_the_wire(M.MAVLink_mission_count_message(GCS_SYSID, GCS_COMPID, len(items), 0), UAV, 1),
                       self.w)
        while out and out[0].get_type() == "MISSION_REQUEST_INT":
            out = c.handle(over_the_wire(items[out[0].seq].to_int_msg(GCS_SYSID, GCS_COMPID), UAV, 1), self.w)
        self.r.advance()

    def close(self):
        self.link.close()
        self.sock.close()


@pytest.fixture
def res():
    r = Resume()
    yield r
    r.close()


def test_the_agents_sidecar_decodes_the_mission_it_changed(res):
    _, planned = px4_mission([1, 2, 3])
    res.ops.sidecars[UAV] = planned                        # what the dead run knew: the plan's mission
    items, edited = px4_mission([1, 3])                    # the agent gave target 2 away meanwhile
    res.read(items)
    assert res.r.stage[UAV] is Stage.SIDECAR and res.asked == 1
    res.w += 1.0
    res.r.advance()
    assert res.asked == 1                                  # asked again only every ASK_EVERY s
    assert res.ops.take_sidecar(UAV, edited.to_json())     # the agent's answer on the bus
    res.r.advance()
    assert UAV not in res.r.waiting and UAV in res.r.placing     # decoded: placed at its MISSION_CURRENT
    assert [v.target for v in res.r.placing[UAV].visits] == [1, 3]
    assert any("decoded with the sidecar the agent sent" in s for s in res.log.said)


def test_no_answer_is_an_error_naming_the_vehicle(res):
    items, _ = px4_mission([1, 3])
    res.read(items)
    assert res.r.stage[UAV] is Stage.SIDECAR
    res.w += SIDECAR_WAIT / 2
    res.r.advance()
    assert res.asked == 2                                  # asked again meanwhile
    res.w += SIDECAR_WAIT
    with pytest.raises(FleetError, match=f"UAV {UAV}: its mission .* its agent sent no sidecar"):
        res.r.advance()
