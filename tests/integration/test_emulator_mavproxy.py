"""MAVProxy (unmodified, driven through its stdin) loads a mission with `wp load` into the faithful
emulated ArduCopter (stock parameters) and starts it the way ArduCopter needs: GUIDED, arm, takeoff,
AUTO. The mission carries slack metadata as DO_SEND_SCRIPT_MESSAGE items, which ArduPilot keeps."""
from __future__ import annotations

import time
from pathlib import Path

import pytest

from emulator import Emulator, EmulatorConfig, RealClock, VehicleSpec
from swarmlink.geo import enu_to_geodetic
from mavproxy import MavProxy, needs_mavproxy
from waiting import wait_until

pytestmark = pytest.mark.external
ORIGIN = (47.397742, 8.545594, 488.0)


def _wpl(path: Path) -> None:
    rows = ["QGC WPL 110"]

    def row(seq, cmd, e, n, u, p1=0.0, frame=3):
        lat, lon, _ = enu_to_geodetic(e, n, u, *ORIGIN)
        rows.append("\t".join(str(x) for x in (seq, int(seq == 0), 0 if seq == 0 else frame, cmd, p1, 0, 0, 0,
                                                f"{lat:.8f}", f"{lon:.8f}", f"{u:.2f}", 1)))
    row(0, 16, 0, 0, 0)
    row(1, 22, 0, 0, 10)
    row(2, 16, 30, 0, 10, p1=1.0)
    row(3, 217, 0, 0, 0, p1=21264.0, frame=2)  # slack metadata (DO_SEND_SCRIPT_MESSAGE): kept, never flown
    row(4, 16, 30, 20, 10)
    row(5, 21, 0, 0, 0)
    path.write_text("\n".join(rows) + "\n")


@needs_mavproxy
def test_mavproxy_wp_load_auto_arm_flies(tmp_path):
    _wpl(tmp_path / "m.txt")
    cfg = EmulatorConfig(vehicles=(VehicleSpec(sysid=1, family="ardupilot"),), origin=ORIGIN, base_ports=(0,))
    emu = Emulator(cfg, clock=RealClock(speed=10.0)).start()
    host, port = emu.address(1)
    mp = MavProxy(f"udpout:{host}:{port}", "wp,param,cmdlong,misc,mode,arm", tmp_path)
    try:
        def say(cmd, pause=0.0):
            mp.say(cmd)
            time.sleep(pause)

        deadline = time.monotonic() + 20
        while emu.call(lambda e: e.stats["rx"]) == 0 and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(2.0)
        say("wp load m.txt", 0.0)
        deadline = time.monotonic() + 20
        while emu.state(1)["mission_count"] < 6 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert emu.state(1)["mission_count"] == 6, "wp load did not reach the vehicle"
        say("mode GUIDED")                  # stock AUTO_OPTIONS 0: no arming in AUTO
        assert wait_until(lambda: emu.state(1)["mode"] == "GUIDED", 10, poll=0.2), "mode GUIDED refused"
        say("arm throttle")
        assert wait_until(lambda: emu.state(1)["armed"], 10, poll=0.2), "arming refused"
        say("takeoff 10")
        assert wait_until(lambda: emu.state(1)["position"][2] > 9.0, 30, poll=0.2), "take-off refused"
        say("mode AUTO")
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline:
            st = emu.state(1)
            if st["mission_state"] == 5 and not st["armed"]:
                break
            time.sleep(0.3)
        say("wp list", 1.5)
    finally:
        out = mp.close()
        emu.stop()
    st = emu.state(1)
    assert emu.error is None
    assert "armed" in st["events"], out[-2000:]
    assert st["mission_state"] == 5, (st, out[-2000:])        # MISSION_STATE_COMPLETE
    assert not st["armed"] and not st["airborne"]
    assert st["distance"] > 100
    assert "Mission complete" in out or "Saved 6 waypoints" in out or "Requesting 6 waypoints" in out, out[-2000:]
