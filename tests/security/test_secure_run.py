"""A secured `swarm run --connect`: signed vehicles (an emulator standing in for real autopilots), the bus
on a `swarm router --secure` router, the ground station joining it as `gcs` and `swarm status --watch`
following as `observer`; the run completes, and the vehicles rejected nothing."""
from __future__ import annotations

import json
import threading
from pathlib import Path

from emulator import Emulator, RealClock
from groundstation import scenario as sc
from groundstation import liverun
from groundstation.cli import main
from groundstation.fleet.embedded import scenario_config
from secure_router import open_free_router
from swarmlink.bus.secure import generate
from swarmlink.mavlink.signing import new_key, write_key

SN1 = Path(__file__).resolve().parents[2] / "missions" / "sn1.toml"


def test_secured_run_with_status(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    key = new_key()
    write_key(tmp_path / "swarm.key", key)
    s = sc.load(SN1)
    d = generate(tmp_path / "pki", uavs=[u.id for u in s.uavs])
    router, ep = open_free_router(d)
    emu = Emulator(scenario_config(s, 0, signing_key=key), clock=RealClock(20.0)).start()
    try:
        addrs = [f"{u.id}=udpout:{emu.address(u.id)[0]}:{emu.address(u.id)[1]}" for u in s.uavs]
        watched = {}

        def watch():
            import time
            for _ in range(100):
                if liverun.runs():
                    break
                time.sleep(0.05)
            watched["rc"] = main(["status", "--watch", "--json", "--timeout", "10", "--zenoh-connect", ep,
                                  "--zenoh-secure", str(d.root)])
        th = threading.Thread(target=watch, daemon=True)
        th.start()
        rc = main(["run", str(SN1), "--json", "--speed", "20", "--plan-iterations", "2000",
                   "--record", str(tmp_path / "c.mcap"), "--connect", *addrs, "--zenoh-connect", ep,
                   "--zenoh-secure", str(d.root), "--signing-key", str(tmp_path / "swarm.key")])
        th.join(30)
        signing = [emu.state(u.id)["signing"] for u in s.uavs]
    finally:
        emu.stop()
        router.close()
    assert rc == 0 and watched.get("rc") == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.strip().splitlines()]
    r = next(x for x in lines if "messages_recorded" in x)
    assert r["targets_completed"] == 3 and r["late_targets"] == 0, r
    states = [x for x in lines if "rows" in x]
    assert states and states[-1]["state"] == "finished"
    assert all(c["accepted"] > 0 and c["rejected"] == 0 for c in signing), signing
    assert states[-1]["rejected"]["signing_rejected"] == 0 and states[-1]["rejected"]["vehicle_signing_rejected"] == 0
