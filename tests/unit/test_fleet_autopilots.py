"""Each UAV's autopilot decides its mission: scenario `autopilot`, fleet_missions per family (carrier,
home item, holds, refusals before upload), verification under its storage, the family on the link."""
from __future__ import annotations

import select
import socket
from dataclasses import dataclass, replace

import pytest

from groundstation import scenario as sc
from groundstation.fleet.errors import FleetError
from groundstation.fleet.link import VehicleLink
from groundstation.fleet.prepare import autopilots_of, fleet_missions
from swarmlink.mavlink.autopilots import ArduCopter, PX4Multicopter, readback_difference
from swarmlink.mavlink.carriers import mission_identity, script
from swarmlink.mavlink.items import mavlink as M
from swarmlink.mavlink.slackmeta import decode, flavor_for

from scenario_files import ORIGIN, toml


def text(ap1: str | None = None, ap2: str | None = "px4", assess: float = 3.5) -> str:
    return toml("ap-unit", uavs={1: (0, 0, 20), 2: (0, 50, 20)},
                targets={7: ((40, 0, 20), 100.0), 8: ((40, 50, 20), 100.0)},
                autopilots={1: ap1, 2: ap2}, quad={"detect": 2.0, "handle": 3.0, "assess": assess})


@dataclass(frozen=True)
class Visit:      # the planner's shape, read by attribute
    target: int
    arrival: float
    start: float
    slack: float
    latest_start: float


@dataclass(frozen=True)
class Route:
    uav: int
    schedule: tuple


@dataclass(frozen=True)
class Plan:
    routes: tuple


PLAN = Plan((Route(1, (Visit(7, 4.0, 4.0, 50.0, 60.0),)), Route(2, (Visit(8, 4.0, 4.0, 50.0, 60.0),))))


def test_scenario_autopilot_defaults_to_ardupilot_and_round_trips():
    s = sc.loads(text(), "x.toml")
    assert [t.autopilot for t in s.uav_types] == ["ardupilot", "px4"]
    out = sc.dumps(s)
    assert out.count("autopilot = ") == 1 and 'autopilot = "px4"' in out      # written only when not default
    assert sc.loads(out, "y.toml") == replace(s, source=sc.loads(out, "y.toml").source)
    with pytest.raises(sc.ScenarioError, match=r"key 'autopilot'.*ardupilot, px4.*'betaflight'"):
        sc.loads(text(ap2="betaflight"), "bad.toml")


def test_fleet_missions_are_built_for_each_autopilot():
    s = sc.loads(text(assess=3.5), "x.toml")                       # work 8.5 s: ArduCopter keeps whole seconds
    aps = autopilots_of(s)
    assert (aps[1].name, aps[2].name) == ("ardupilot", "px4")
    missions, sidecars = fleet_missions(s, PLAN, aps)
    ap, px = missions[1], missions[2]
    # ArduCopter: home item, take-off, the target with its hold rounded up, three script-message items
    assert [it.command for it in ap[:3]] == [M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_WAYPOINT]
    assert ap[2].param1 == 9.0 and [script.part(it) for it in ap[3:6]] == [0, 1, 2] and sidecars[1] is None
    # PX4: no home item, no metadata items; the hold as planned; the sidecar bound to what PX4 stores
    assert [it.command for it in px] == [M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM]
    assert px[1].param1 == 8.5
    down = PX4Multicopter().storage.expected_download(px)
    assert sidecars[2].identity.matches(mission_identity(down))
    sched = decode(down, ORIGIN, flavor_for(aps[2]), sidecars[2])
    assert [(v.target, v.waypoint_seq, v.meta.slack) for v in sched.visits] == [(8, 1, 50.0)]
    # what ArduCopter hands back verifies, and a changed item does not
    back = ArduCopter().storage.expected_download(ap)
    assert readback_difference(ArduCopter().storage.expected_download(ap), back, skip_home=True) == ""
    assert "param1" in readback_difference(back, [*back[:2], replace(back[2], param1=8.0), *back[3:]], skip_home=True)


def test_a_mission_over_the_autopilots_capacity_is_reported_before_flying():
    s = sc.loads(text(), "x.toml")
    many = tuple(Visit(7 if k % 2 == 0 else 8, 4.0 + k, 4.0 + k, 50.0, 60.0) for k in range(170))
    with pytest.raises(FleetError, match=r"UAV 1: .*items, the ardupilot store keeps 650 .*NO_SPACE"):
        fleet_missions(s, Plan((Route(1, many), Route(2, ()))), autopilots_of(s))


def heartbeat(autopilot: int) -> bytes:
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, autopilot, 0, 0, M.MAV_STATE_STANDBY, 3).pack(mav)


@pytest.mark.parametrize("heard, flown, mismatch", [
    (M.MAV_AUTOPILOT_PX4, ArduCopter(), "it is px4 (HEARTBEAT autopilot 12), the scenario says ardupilot"),
    (M.MAV_AUTOPILOT_PX4, PX4Multicopter(), ""),
    (M.MAV_AUTOPILOT_GENERIC, ArduCopter(), ""),                   # unknown: nothing to contradict
])
def test_the_link_names_modes_by_its_family_and_sees_another_family(heard, flown, mismatch):
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    link = VehicleLink(1, f"udpout:127.0.0.1:{vehicle.getsockname()[1]}", ORIGIN, autopilot=flown)
    try:
        link.send([M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3)])        # so we learn its port
        _, gcs = vehicle.recvfrom(1024)
        vehicle.sendto(heartbeat(heard), gcs)
        select.select([link.fileno()], [], [], 10.0)                                  # waits for it, no longer
        link.receive()
        assert link.heard and link.family_mismatch() == mismatch
        assert link.mode_name == flown.mode_name(0)
    finally:
        link.close()
        vehicle.close()
