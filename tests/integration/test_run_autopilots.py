"""Issue 16: the runtime and the agents fly real autopilots their own way.

- `swarm run --connect` with agents (`VehicleAgent`, as `python -m vehicle_agent` runs it) through
  tests/fixtures/ardupilot_relay.py (ArduPilot's storage rules applied from outside, one relay for the
  ground station and one for the agent of each vehicle) in front of stock-ArduCopter emulated vehicles:
  a disturbance makes UAV 1 hand target 2 over; every target done, none late, no item refused.
- The same scenario embedded (`swarm run`) with PX4 vehicles (metadata in the sidecar, the mission of
  standard items only), and with a mixed ArduPilot / PX4 fleet. The PX4 helper's handover edit comes
  with a new sidecar from its agent: the ground station decodes the mission it reads back with it and
  tracks the helper to the inserted target itself (not from the agents' TargetDone).
"""
from __future__ import annotations

import json

import pytest

from emulator import Emulator, RealClock
from groundstation import scenario as sc
from groundstation.cli import main
from groundstation.fleet.embedded import profile, scenario_config
from groundstation.fleet.run import RunInfo, RunOptions, fly
from swarmlink.bus import Bus
from swarmlink.bus.config import BusConfig, open_hub
from swarmlink.mavlink.carriers import script
from swarmlink.mavlink.items import mavlink as M
from vehicle_agent.agent import VehicleAgent

from ardupilot_relay import ArduPilotRelay
from scenario_files import toml

SPEED = 8.0


def scenario_text(autopilot_1: str = "ardupilot", autopilot_2: str = "ardupilot") -> str:
    """UAV 1 is held 40 s on its way to target 1: it cannot make target 2's deadline and asks for help;
    UAV 2, done with target 3 early, has the slack. Each UAV has a type of its own, so its autopilot."""
    return toml("ap-it", uavs={1: (0, 0, 30), 2: (0, 100, 30)},
                targets={1: ((60, 0, 30), 75.0), 2: ((120, 0, 30), 70.0), 3: ((60, 100, 30), 75.0)},
                disturbances=[{"uav": 1, "at": 3.0, "kind": "hold", "duration": 40.0}],
                autopilots={1: autopilot_1, 2: autopilot_2}, end="loiter", handover_time=2.0)


def assert_flown(r: dict) -> None:
    assert r["targets_completed"] == 3 and r["late_targets"] == 0, r
    assert r["collaborations_granted"] >= 1, r


def test_run_connect_with_agents_through_the_ardupilot_double(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "ap.toml"
    path.write_text(scenario_text())
    s = sc.load(path)
    emu = Emulator(scenario_config(s, 0), clock=RealClock(SPEED)).start()
    assert {st["family"] for st in emu.states()} == {"ardupilot"}          # stock ArduCopter, not the lenient one
    hub_session, hub_cfg = open_hub()
    hub = Bus(hub_session, name="hub")
    relays, agents, buses = [], [], []
    try:
        gcs_relays = {u.id: ArduPilotRelay(emu.address(u.id)[1]).start() for u in s.uavs}
        relays += gcs_relays.values()
        for u in s.uavs:
            mine = ArduPilotRelay(emu.address(u.id)[1]).start()                # the agent's own link to it
            relays.append(mine)
            bus = Bus.open(BusConfig.client(hub_cfg.endpoint), name=f"a{u.id}")
            buses.append(bus)
            agents.append(VehicleAgent(profile(s, u.id), mine.address, bus).start())
        rc = main(["run", str(path), "--json", "--speed", str(SPEED), "--plan-iterations", "2000",
                   "--record", str(tmp_path / "ap.mcap"), "--zenoh-connect", hub_cfg.endpoint,
                   "--connect", *(f"{u}={r.address}" for u, r in gcs_relays.items())])
        errors = sum(a.errors for a in agents)
        kept = emu.call(lambda e: [it for v in e.vehicles for it in v.mission.items()])
    finally:
        for a in agents:
            a.stop()
        for b in buses:
            b.close()
        hub.close()
        for r in relays:
            r.stop()
        emu.stop()
    assert rc == 0
    r = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert_flown(r)
    assert errors == 0
    assert [x.filter.refused for x in relays] == [[]] * len(relays)       # no item refused, by anyone
    assert any(script.is_item(it) for it in kept)                          # the metadata rode in 217 items
    assert not any(it.command == M.MAV_CMD_USER_1 for it in kept)


@pytest.mark.parametrize("autopilots", [("px4", "px4"), ("ardupilot", "px4")], ids=["px4", "mixed"])
def test_embedded_run_flies_px4_and_mixed_fleets(tmp_path, monkeypatch, autopilots):
    monkeypatch.chdir(tmp_path)
    s = sc.loads(scenario_text(*autopilots), "ap.toml")
    info = RunInfo()
    seen = {}

    def on_fleet(fleet):
        seen["fleet"] = fleet
    r = fly(s, RunOptions(speed=SPEED, plan_iterations=2000, record=str(tmp_path / "ap.mcap")), info=info,
            on_fleet=on_fleet)
    assert_flown(r)
    assert info.agent_errors == 0
    for uav, ap in zip((1, 2), autopilots):
        v = seen["fleet"].vehicles[uav]
        assert v.link.autopilot.name == ap and v.link.heard_autopilot == v.link.autopilot.mav_autopilot
        stored = [it.command for it in v.items]
        if ap == "px4":           # standard items only: home outside the mission, metadata in the sidecar
            assert stored[0] == M.MAV_CMD_NAV_TAKEOFF and M.MAV_CMD_DO_SEND_SCRIPT_MESSAGE not in stored
        else:
            assert stored[1] == M.MAV_CMD_NAV_TAKEOFF
    helper = seen["fleet"].vehicles[2].tracker          # UAV 2 (PX4 in both runs) took target 2 over
    assert helper.schedule is not None and 2 in [x.target for x in helper.schedule.visits]
    assert 2 in helper.started and 2 in helper.done     # seen arriving at its waypoint, by the GS's own decoding
