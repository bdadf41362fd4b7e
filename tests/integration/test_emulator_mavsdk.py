"""MAVSDK 4.x (PX4's own SDK, an independent C++ MAVLink implementation) flies an emulated PX4
multicopter over UDP with the mission the runtime builds for a PX4 UAV: discovery, MissionRaw upload of
its standard items (the slack metadata travels in the sidecar beside it), a download equal to what
PX4's store keeps and bound to that sidecar, arm, start, progress to the end."""
from __future__ import annotations

import asyncio
import threading

import pytest

from emulator import Emulator, RealClock
from groundstation import scenario as sc
from groundstation.fleet.embedded import scenario_config
from groundstation.fleet.prepare import autopilots_of, fleet_missions
from groundstation.planner import plan
from swarmlink.mavlink.autopilots import PX4Multicopter, readback_difference
from swarmlink.mavlink.carriers import mission_identity
from swarmlink.mavlink.gcs import Gcs
from swarmlink.mavlink.items import MissionItem as Item, mavlink as M

from scenario_files import ORIGIN, toml

mavsdk = pytest.importorskip("mavsdk")
pytestmark = pytest.mark.external

SCENARIO = toml("mavsdk-it", uavs={7: (0, 0, 10)}, targets={3: ((40, 0, 10), 60.0), 4: ((40, 30, 12.345), 90.0)},
                autopilots={7: "px4"}, type_name="px4quad",
                quad={"cruise_speed": 8.0, "detect": 1.0, "handle": 0.5, "assess": 0.5}, end="return")
SCN = sc.loads(SCENARIO, "mavsdk-it.toml")
RUNTIME_ITEMS, SIDECARS = fleet_missions(SCN, plan(SCN, solver="sa", seed=1, max_iter=500), autopilots_of(SCN))


def _items(MissionItem):
    """The runtime's PX4 mission for UAV 7 as MAVSDK MissionRaw items (no home item, no metadata items)."""
    return [MissionItem(it.seq, it.frame, it.command, 1 if it.seq == 0 else 0, it.autocontinue, it.param1,
                        it.param2, it.param3, it.param4, it.x, it.y, it.z, it.mission_type) for it in RUNTIME_ITEMS[7]]


def _ours(m) -> Item:
    return Item(m.seq, m.frame, m.command, m.current, m.autocontinue, m.param1, m.param2, m.param3, m.param4,
                m.x, m.y, m.z, m.mission_type)


async def _fly(address, emu):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    report = {}
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        await sdk.add_any_connection(f"udpout://{address[0]}:{address[1]}")
        system = await sdk.first_autopilot(timeout_s=15)
        assert system is not None, "MAVSDK saw no autopilot"
        report["sysid"] = await system.get_system_id()
        telemetry, action, mission = TelemetryAsync(system), ActionAsync(system), MissionRawAsync(system)
        async def first_fix():
            async for pos in telemetry.subscribe_position():
                if pos.latitude_deg == pos.latitude_deg:        # not NaN: a real GLOBAL_POSITION_INT
                    return pos
        pos = await asyncio.wait_for(first_fix(), 10)
        report["lat"] = pos.latitude_deg
        items = _items(MissionItem)
        await asyncio.wait_for(mission.upload_mission(items), 20)
        down = await asyncio.wait_for(mission.download_mission(), 20)
        expected = PX4Multicopter().storage.expected_download([_ours(i) for i in items])
        report["roundtrip"] = readback_difference(expected, [_ours(d) for d in down])
        report["bound"] = SIDECARS[7].identity.matches(mission_identity([_ours(d) for d in down]))
        await asyncio.wait_for(action.arm(), 10)
        async def armed():
            async for a in telemetry.subscribe_armed():
                if a:
                    return a
        report["armed"] = await asyncio.wait_for(armed(), 10)       # seen in the next HEARTBEAT
        await asyncio.wait_for(mission.start_mission(), 10)
        seen = []

        async def progress():
            async for p in mission.subscribe_mission_progress():
                seen.append((p.current, p.total))
                if p.total and p.current >= p.total:
                    return
        await asyncio.wait_for(progress(), 60)
        report["progress"] = seen
    return report


def test_mavsdk_connects_uploads_downloads_and_flies_to_the_end():
    emu = Emulator(scenario_config(SCN, 0), clock=RealClock(speed=10.0)).start()      # its PX4 personality
    ours = {}

    def our_gcs():
        """Our own ground station on the same vehicle at the same time: it watches the flight MAVSDK runs."""
        host, port = emu.address(7)
        with Gcs(f"udpout:{host}:{port}", sysid=254, target=(7, 1)) as g:
            g.connect(timeout=15)
            ours["armed"] = g.wait_for("HEARTBEAT", 30, lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            r, items = g.download()
            ours["download"] = (r.ok, len(items))
    t = threading.Thread(target=our_gcs)
    t.start()
    try:
        report = asyncio.run(_fly(emu.address(7), emu))
        state = emu.state(7)
    finally:
        t.join(30)
        emu.stop()
    assert ours.get("armed") is not None and ours.get("download") == (True, len(RUNTIME_ITEMS[7])), ours
    assert emu.error is None
    assert report["sysid"] == 7
    assert abs(report["lat"] - ORIGIN[0]) < 1e-4
    assert [it.command for it in RUNTIME_ITEMS[7]] == [M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_WAYPOINT,
                                                       M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_RETURN_TO_LAUNCH]
    assert report["roundtrip"] == "", report["roundtrip"]       # equal under PX4's storage rules
    assert report["bound"] and len(SIDECARS[7].entries) == 2    # the sidecar belongs to the mission MAVSDK read
    assert report["armed"] is True
    assert report["progress"][-1] == (len(RUNTIME_ITEMS[7]),) * 2
    assert state["mission_state"] == M.MISSION_STATE_COMPLETE
    assert not state["armed"] and not state["airborne"]        # landed and disarmed at home
    assert abs(state["position"][0]) < 0.5 and abs(state["position"][1]) < 0.5
