"""MAVProxy (unmodified, stdin-driven) and a signed emulated vehicle with the same passphrase: refused
before `signing setup PASSPHRASE`, obeyed after it (mode change and a `wp load` mission upload)."""
from __future__ import annotations

import time
from pathlib import Path

import pytest

from emulator import Emulator, EmulatorConfig, RealClock, VehicleSpec
from swarmlink.geo import enu_to_geodetic
from swarmlink.mavlink.signing import passphrase_key
from mavproxy import MavProxy, needs_mavproxy
from waiting import wait_until

pytestmark = pytest.mark.external
ORIGIN = (47.397742, 8.545594, 488.0)
PASSPHRASE = "swarm-secret-42"


def _wpl(path: Path) -> None:
    rows = ["QGC WPL 110"]
    for seq, (cmd, e, n, u) in enumerate([(16, 0, 0, 0), (22, 0, 0, 10), (16, 30, 0, 10), (21, 30, 0, 0)]):
        lat, lon, _ = enu_to_geodetic(e, n, u, *ORIGIN)
        rows.append("\t".join(str(x) for x in (seq, int(seq == 0), 0 if seq == 0 else 3, cmd, 0, 0, 0, 0,
                                                f"{lat:.8f}", f"{lon:.8f}", f"{u:.2f}", 1)))
    path.write_text("\n".join(rows) + "\n")


@needs_mavproxy
def test_mavproxy_signing_setup_passphrase(tmp_path):
    _wpl(tmp_path / "m.txt")
    cfg = EmulatorConfig(vehicles=(VehicleSpec(sysid=1),), origin=ORIGIN, base_ports=(0,),
                         signing_key=passphrase_key(PASSPHRASE))
    emu = Emulator(cfg, clock=RealClock(speed=1.0)).start()
    host, port = emu.address(1)
    mp = MavProxy(f"udpout:{host}:{port}", "wp,param,cmdlong,misc,mode,signing", tmp_path,
                  env={"HOME": str(tmp_path)})
    say = mp.say
    try:
        assert wait_until(lambda: emu.call(lambda e: e.guards[0].rejected) > 0, 20, poll=0.2), \
            "MAVProxy never talked"
        time.sleep(1.0)
        mode0 = emu.state(1)["mode"]
        say("mode GUIDED")                              # unsigned: refused
        time.sleep(2.0)
        assert emu.state(1)["mode"] == mode0 != "GUIDED"
        say(f"signing setup {PASSPHRASE}")             # sends SETUP_SIGNING (unsigned: refused) and signs
        time.sleep(1.0)
        say("mode GUIDED")
        assert wait_until(lambda: emu.state(1)["mode"] == "GUIDED", 15, poll=0.2), "signed MAVProxy was not obeyed"
        say("wp load m.txt")
        assert wait_until(lambda: emu.state(1)["mission_count"] == 4, 20, poll=0.2), \
            "signed wp load did not complete"
    finally:
        out = mp.close()
        emu.stop()
    assert emu.error is None
    assert "Setup signing key" in out, out[-2000:]
    counts = emu.state(1)["signing"]
    assert counts["accepted"] > 0 and counts["unsigned"] > 0 and counts["bad_signature"] == 0
