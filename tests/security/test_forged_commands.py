"""Forged commands over real UDP: an attacker process sends unsigned, wrongly signed, timestamp-poisoning
and replayed (captured, re-sent) ARM, MISSION_COUNT and PARAM_SET to a signed emulated vehicle. All are
rejected and counted, state and mission stay as they were, and the signed ground station keeps working."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from emulator import Emulator, EmulatorConfig, RealClock, grid
from emulator.harness import simple_mission
from swarmlink.mavlink.gcs import Gcs
from swarmlink.mavlink.items import mavlink as M

KEY = bytes(range(7, 39))
ATTACKER = Path(__file__).with_name("attacker.py")
sys.path.insert(0, str(Path(__file__).parent))
from udp_tap import Tap  # noqa: E402

ORIGIN = (47.397742, 8.545594, 488.0)


def rtl_alt(emu) -> float:
    return emu.call(lambda e: e.vehicles[0].params["RTL_ALT"][0])


def set_param(g: Gcs, value: float) -> float:
    reply = g.exchange(M.MAVLink_param_set_message(1, 1, b"RTL_ALT", value, M.MAV_PARAM_TYPE_INT32), "PARAM_VALUE",
                       where=lambda m: m.param_id == "RTL_ALT", timeout=3)
    assert reply is not None
    return reply.param_value


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    emu = Emulator(EmulatorConfig(vehicles=grid(1), base_ports=(0,), signing_key=KEY, origin=ORIGIN),
                   clock=RealClock(1.0)).start()
    emu.call(lambda e: setattr(e.guards[0], "warn_interval", 0.5))     # warn often: the test need not wait
    tap = Tap(emu.address(1)).start()
    g = Gcs(f"udpout:127.0.0.1:{tap.port}", signing_key=KEY, timeout=0.5, command_timeout=0.5)
    try:
        g.connect(10)
        # the legitimate session an eavesdropper records: param, mission A, arm and disarm, then mission B
        assert set_param(g, 2000) == 2000
        assert g.upload(simple_mission(ORIGIN, [(10, 0)])).ok                        # 4 items: COUNT(4)
        assert g.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, (1,)).ok
        assert g.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, (0,)).ok
        assert set_param(g, 1500) == 1500
        mission_b = simple_mission(ORIGIN, [(10, 0), (20, 5), (30, 10)])
        assert g.upload(mission_b).ok
        capture = tmp_path_factory.mktemp("capture") / "frames.hex"
        parser = M.MAVLink(None)
        parser.robust_parsing = True
        wanted = []
        for d in tap.captured:
            for m in parser.parse_buffer(d) or []:
                t = m.get_type()
                if (t == "COMMAND_LONG" and m.command == M.MAV_CMD_COMPONENT_ARM_DISARM and m.param1 == 1) or \
                        t == "MISSION_COUNT" or (t == "PARAM_SET" and m.param_value == 2000):
                    wanted.append(d.hex())
        assert len(wanted) >= 3
        capture.write_text("\n".join(wanted) + "\n")
        yield emu, g, capture, mission_b
    finally:
        g.close()
        tap.stop()
        emu.stop()


def attack(port: int, mode: str, capture=None) -> dict:
    cmd = [sys.executable, str(ATTACKER), "--port", str(port), "--mode", mode]
    if capture:
        cmd += ["--capture", str(capture)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=60, env={**os.environ, "MAVLINK20": "1"})
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("mode", ["unsigned", "wrongkey", "poison", "replay"])
def test_attack_rejected_and_gcs_keeps_working(setup, mode):
    emu, g, capture, mission_b = setup
    before = emu.state(1)
    rejected = before["signing"]["rejected"]
    result = attack(emu.address(1)[1], mode, capture if mode == "replay" else None)
    answers = {k: v for k, v in result["answers"].items() if not k.startswith("STATUSTEXT")}
    assert answers == {}, f"the vehicle answered a forged {mode} command: {answers}"
    after = emu.state(1)
    assert after["armed"] is False and after["mission_count"] == len(mission_b)
    assert rtl_alt(emu) == 1500
    counts = after["signing"]
    assert counts["rejected"] - rejected >= result["sent"]
    reason = {"unsigned": "unsigned", "wrongkey": "bad_signature", "poison": "bad_signature",
              "replay": "replayed"}[mode]
    assert counts[reason] - before["signing"][reason] >= result["sent"]
    # the legitimate, signed ground station still commands the vehicle (after `poison` too)
    assert set_param(g, 1500) == 1500
    res, items = g.download(0)
    assert res.ok and len(items) == len(mission_b)
    assert g.command_long(M.MAV_CMD_REQUEST_MESSAGE, (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,)).ok


def test_vehicle_warns_by_statustext(setup):
    emu, g, _, _ = setup
    attack(emu.address(1)[1], "unsigned")
    text = g.wait_for("STATUSTEXT", timeout=10, where=lambda m: m.text.startswith("SIGNING rejected"))
    assert text is not None and text.severity == M.MAV_SEVERITY_WARNING
