"""MAVProxy (unmodified, driven through its stdin) against our MissionServer: `wp load`, `wp list`,
`wp save` - the WPL file it writes back matches what it loaded, and our own writer's format."""
import time

import pytest

from groundstation import missionfile
from mavproxy import MavProxy, needs_mavproxy
from vehicle_shell import VehicleShell
from waiting import wait_until

pytestmark = pytest.mark.external


@needs_mavproxy
def test_mavproxy_wp_load_list_save(tmp_path):
    rows = ["QGC WPL 110", "0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1",
            "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t10.0\t1"]
    rows += [f"{k}\t0\t3\t16\t0\t0\t0\t0\t{47.3978 + k * 1e-4:.7f}\t8.5456\t30.0\t1" for k in range(2, 30)]
    rows += ["30\t0\t2\t31010\t3\t0\t0\t0\t0\t0\t0\t1", "31\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1"]
    (tmp_path / "m.txt").write_text("\n".join(rows) + "\n")
    expected = missionfile.read(tmp_path / "m.txt").mission
    shell = VehicleShell(heartbeat_interval=0.2).start()
    mp = MavProxy(f"udpout:127.0.0.1:{shell.port}", "wp,param,cmdlong,misc", tmp_path, exit_timeout=5)
    say = mp.say
    try:
        assert wait_until(lambda: shell.link.peer(255, 0) or shell.link.peer(255, 190) or
                          any(p.sysid == 255 for p in shell.link.peers()), 20, poll=0.05), "MAVProxy never talked"
        time.sleep(1.0)   # let it see our heartbeat and settle
        say("wp load m.txt")
        assert wait_until(lambda: len(shell.mission.items()) == len(expected), 20, poll=0.05), \
            "wp load did not reach the vehicle"
        stored = shell.mission.items()
        assert [(i.command, i.frame, i.z) for i in stored] == [(i.command, i.frame, i.z) for i in expected]
        # MAVProxy truncates degrees * 1e7 instead of rounding: allow one unit (1 cm)
        assert all(abs(a.x - b.x) <= 1 and abs(a.y - b.y) <= 1 for a, b in zip(stored, expected))
        say("wp list")
        time.sleep(1.0)
        say("wp save out.txt")
        assert wait_until(lambda: (tmp_path / "out.txt").exists() and
                          len((tmp_path / "out.txt").read_text().splitlines()) == len(expected) + 1, 20, poll=0.05)
        saved = missionfile.read(tmp_path / "out.txt").mission
        assert [(i.command, i.frame) for i in saved] == [(i.command, i.frame) for i in expected]
        assert all(abs(a.x - b.x) <= 1 and abs(a.y - b.y) <= 1 for a, b in zip(saved, expected))
    finally:
        out = mp.close()
        shell.stop()
    assert "Got MISSION_ACK: TYPE_MISSION: ACCEPTED" in out, out[-2000:]
