"""MAVSDK 4.x against our code over UDP loopback: MAVSDK's client against our MissionServer (in the
vehicle shell), and MAVSDK's mission_raw_server as the vehicle against our MissionClient."""
import asyncio
import socket
import threading

import pytest

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionItem as SdkItem, MissionRawAsync  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw_server import MissionRawServerAsync  # noqa: E402

from swarmlink.mavlink.gcs import Gcs  # noqa: E402
from swarmlink.mavlink.items import MissionItem, mavlink as M  # noqa: E402
from vehicle_shell import VehicleShell  # noqa: E402

pytestmark = pytest.mark.external


def sdk_items(n, t=0, cmd=16):
    return [SdkItem(k, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, int(k == 0), 1, float(n if t == 1 else 0), 0.0,
                    0.0, 0.0, 473977420 + 100 * k, 85455940, 30.0, t) for k in range(n)]


def test_mavsdk_client_against_our_server():
    shell = VehicleShell(heartbeat_interval=0.2).start()

    async def main():
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
            await sdk.add_any_connection(f"udpout://127.0.0.1:{shell.port}")
            system = await sdk.first_autopilot(timeout_s=15)
            assert system is not None
            mr = MissionRawAsync(system)
            await mr.upload_mission(sdk_items(120))
            stored = shell.mission.items()
            assert len(stored) == 120 and stored[5].x == 473977420 + 500 and stored[0].current == 1
            got = await mr.download_mission()
            assert [(i.seq, i.command, i.x, i.y) for i in got] == [(i.seq, i.command, i.x, i.y) for i in stored]
            await mr.set_current_mission_item(4)
            assert shell.mission.current == 4
            await mr.upload_geofence(sdk_items(4, 1, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION))
            assert len(shell.mission.items(1)) == 4
            await mr.upload_rally_points(sdk_items(2, 2, M.MAV_CMD_NAV_RALLY_POINT))
            assert len(shell.mission.items(2)) == 2
            assert len(await mr.download_geofence()) == 4
            await mr.clear_mission()
            # MAVSDK "clears" an ArduPilot mission by uploading a lone placeholder item (ArduPilot keeps home)
            assert len(shell.mission.items()) <= 1
            # the command protocol: MAVSDK's COMMAND_LONG sender against our CommandServer
            action = ActionAsync(system)
            await action.arm()
            assert shell.armed
            await action.disarm()
            assert not shell.armed
    try:
        asyncio.run(asyncio.wait_for(main(), 60))
    finally:
        shell.stop()


def _free_udp_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_our_client_against_mavsdk_mission_raw_server():
    port = _free_udp_port()
    items = [MissionItem(seq=k, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=16, current=int(k == 0),
                         x=470000000 + k, y=80000000, z=20.0) for k in range(80)]
    res = {}

    def gcs():
        try:
            with Gcs(f"udpout:127.0.0.1:{port}") as g:
                res["peer"] = g.connect(15)
                res["up"] = g.upload(items)
                res["down"] = g.download()
                res["clear"] = g.clear()
        except Exception as e:  # reported by the assertions below
            res["error"] = e

    async def main():
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT)) as sdk:
            await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            server = MissionRawServerAsync(await sdk.server_component())
            incoming = []

            async def listen():
                async for result, plan in server.subscribe_incoming_mission():
                    incoming.append(len(plan.mission_items))
            task = asyncio.create_task(listen())
            th = threading.Thread(target=gcs)
            th.start()
            while th.is_alive():
                await asyncio.sleep(0.05)
            task.cancel()
            return incoming

    incoming = asyncio.run(asyncio.wait_for(main(), 60))
    assert "error" not in res, res.get("error")
    assert res["up"].ok, res["up"]
    r, got = res["down"]
    assert r.ok and [(i.x, i.command) for i in got] == [(i.x, i.command) for i in items]
    assert res["clear"].ok
    assert incoming and incoming[0] == 80


def test_cli_against_mavsdk_vehicle_drops_home_item(tmp_path):
    """MAVSDK's server is not ArduPilot: `swarm mission upload` leaves out the WPL's home item 0 and
    `download` puts a placeholder home back, so files keep the QGC/MAVProxy convention."""
    from groundstation.cli import main
    port = _free_udp_port()
    rows = ["QGC WPL 110", "0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488\t1"]
    rows += [f"{k}\t0\t3\t16\t0\t0\t0\t0\t{47.3978 + k * 1e-4:.7f}\t8.5456\t30\t1" for k in range(1, 8)]
    (tmp_path / "m.txt").write_text("\n".join(rows) + "\n")
    codes = []

    def cli():
        addr = f"udpout:127.0.0.1:{port}"
        codes.append(main(["mission", "upload", str(tmp_path / "m.txt"), "--to", addr, "-q"]))
        codes.append(main(["mission", "download", "--from", addr, "--out", str(tmp_path / "got.txt"), "-q"]))

    async def run():
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT)) as sdk:
            await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            server = MissionRawServerAsync(await sdk.server_component())
            incoming = []

            async def listen():
                async for result, plan in server.subscribe_incoming_mission():
                    incoming.append(plan.mission_items)
            task = asyncio.create_task(listen())
            th = threading.Thread(target=cli)
            th.start()
            while th.is_alive():
                await asyncio.sleep(0.05)
            task.cancel()
            return incoming

    incoming = asyncio.run(asyncio.wait_for(run(), 60))
    assert codes == [0, 0]
    assert len(incoming[0]) == 7 and incoming[0][0].x == int(round((47.3978 + 1e-4) * 1e7))
    from groundstation import missionfile
    got = missionfile.read(tmp_path / "got.txt").mission
    assert len(got) == 8 and got[0].x == 0 and got[1].x == incoming[0][0].x
