"""`swarm conformance` against the vehicle shell: all checks pass, missions are restored, an armed vehicle
is left alone, and a non-conforming vehicle is caught."""
import json

from groundstation.cli import main
from groundstation.conformance import FAIL, PASS, SKIP, run_conformance, probe_items
from swarmlink.mavlink.items import mavlink as M
from vehicle_shell import VehicleShell


def _run(shell, **kw):
    return run_conformance(shell.address, timeout=0.5, connect_timeout=5, **kw)


def test_all_pass_and_missions_restored():
    shell = VehicleShell(heartbeat_interval=0.3)
    mission = tuple(i.with_seq(k) for k, i in enumerate(probe_items(0, (46.0, 7.0, 400.0)) * 3))
    fence = tuple(probe_items(1, (46.0, 7.0, 400.0)))
    shell.mission.load(0, mission)
    shell.mission.load(1, fence)
    shell.start()
    try:
        report = _run(shell)
    finally:
        shell.stop()
    failed = [c for c in report.checks if c.result != PASS]
    assert failed == [] and report.ok and len(report.checks) >= 25
    names = {c.name for c in report.checks}
    assert {"round trip fence", "round trip rally", "repeated last item (lost final ACK)", "restore mission"} <= names
    assert shell.mission.items(0) == mission and shell.mission.items(1) == fence and shell.mission.items(2) == ()


def test_armed_vehicle_is_not_touched(capsys):
    shell = VehicleShell(heartbeat_interval=0.3, armed=True)
    mission = tuple(probe_items(0))
    shell.mission.load(0, mission)
    shell.start()
    try:
        assert main(["conformance", shell.address, "--json", "--timeout", "0.5"]) == 0
    finally:
        shell.stop()
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["vehicle"]["armed"] and report["skipped"] == 1 and report["failed"] == 0
    assert shell.mission.items(0) == mission and shell.mission.pop_events() == []


def test_non_conforming_vehicle_is_caught(capsys):
    # a vehicle that accepts any frame and has no rally support
    shell = VehicleShell(heartbeat_interval=0.3, frames=range(256), mission_types=(0, 1))
    shell.start()
    try:
        status = main(["conformance", shell.address, "--timeout", "0.5"])
    finally:
        shell.stop()
    out = capsys.readouterr().out
    assert status == 1
    line = next(ln for ln in out.splitlines() if ln.startswith("UNSUPPORTED_FRAME"))
    assert "FAIL" in line and "ACCEPTED" in line
    assert any(ln.startswith("download rally") and SKIP.upper() in ln for ln in out.splitlines())
    assert "failed" in out.splitlines()[-1]
    assert shell.mission.items(0) == ()      # restored to the empty mission it found
    assert FAIL == "fail" and M.MAV_MISSION_TYPE_RALLY == 2


def test_no_vehicle():
    report = run_conformance("udpout:127.0.0.1:9", connect_timeout=0.3)
    assert not report.ok and report.checks[0].result == FAIL
