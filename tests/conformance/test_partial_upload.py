"""A failed upload is never a success, and `swarm mission upload` says what the vehicle holds after it,
from a read-back: an emulated ArduCopter (in place: "partial mission: items 0..k-1 of the new one, then
... of the old one") and an emulated PX4 (atomic: "old mission intact"), one emulator process, real
UDP, the link cut by a relay at a chosen item or an item the autopilot refuses; and a lost final ACK,
which the read-back decides."""
from __future__ import annotations

import json
import threading

import pytest

from emulator.config import EmulatorConfig, VehicleSpec
from emulator.process import EmulatorProcess
from groundstation.cli import main
from lossy_relay import LossyRelay
from swarmlink.mavlink.items import mavlink as M

ORIGIN = (47.397742, 8.545594, 488.0)
FAMILY = {1: "ardupilot", 2: "px4"}


def wpl(n: int, tag: int, bad_at: int | None = None) -> str:
    """Home, a take-off, waypoints; `bad_at`: that item is MAV_CMD_USER_1 (neither autopilot stores it)."""
    rows = ["QGC WPL 110", f"0\t1\t0\t16\t0\t0\t0\t0\t{ORIGIN[0]}\t{ORIGIN[1]}\t{ORIGIN[2]}\t1",
            "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t30\t1"]
    for k in range(2, n):
        cmd = 31010 if k == bad_at else 16
        rows.append(f"{k}\t0\t3\t{cmd}\t0\t0\t0\t0\t{47.3978 + k * 1e-5 + tag * 1e-3:.7f}\t8.5456\t30\t1")
    return "\n".join(rows) + "\n"


@pytest.fixture(scope="module")
def emu():
    cfg = EmulatorConfig(vehicles=tuple(VehicleSpec(s, home=(5.0 * s, 0.0, 0.0), family=f)
                                        for s, f in FAMILY.items()), origin=ORIGIN, base_ports=(0,), seed=5)
    with EmulatorProcess(cfg).start() as e:
        yield e


def upload(tmp_path, capsys, name, text, address, *extra):
    (tmp_path / name).write_text(text)
    code = main(["mission", "upload", str(tmp_path / name), "--to", address, "--json", "-q",
                 "--connect-timeout", "20", *extra])
    return code, json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def direct(emu, sysid):
    return "udpout:%s:%d" % emu.address(sysid)


@pytest.mark.parametrize("sysid, says", [
    (1, "partial mission: items 0..5 of the new one, then items 6..19 of the old one (20 items)"),
    (2, "old mission intact (29 items)")])
def test_a_refused_item_ends_the_upload_and_the_message_says_what_is_held(emu, tmp_path, capsys, sysid, says):
    assert upload(tmp_path, capsys, "old.txt", wpl(30, 1), direct(emu, sysid))[0] == 0
    code, report = upload(tmp_path, capsys, "new.txt", wpl(20, 2, bad_at=6), direct(emu, sysid), "--raw")
    assert code == 1 and not report["ok"]
    assert report["transfers"][0]["status"] == "nack" and report["holds"] == says, report


@pytest.mark.parametrize("sysid, says", [
    (1, "partial mission: items 0..9 of the new one, then items 10..24 of the old one (25 items)"),
    (2, "old mission intact (29 items)")])
def test_a_link_cut_mid_upload_fails_and_the_read_back_says_what_is_held(emu, tmp_path, capsys, sysid, says):
    assert upload(tmp_path, capsys, "old.txt", wpl(30, 1), direct(emu, sysid))[0] == 0
    parser = M.MAVLink(None)
    cut = threading.Event()

    def tap(data, to_vehicle):
        if cut.is_set() or not to_vehicle:
            return
        for m in parser.parse_buffer(data) or []:
            if m.get_type() == "MISSION_ITEM_INT" and m.seq == 10:     # items 0..9 got through: cut here
                relay.loss = 1.0
                cut.set()
                threading.Timer(2.5, lambda: setattr(relay, "loss", 0.0)).start()   # the link comes back
    with LossyRelay(emu.address(sysid)[1], loss=0.0, dup=0.0, jitter=0.0, tap=tap) as relay:
        code, report = upload(tmp_path, capsys, "new.txt", wpl(25, 2), relay.address, "--budget", "1",
                              "--retries", "1")
    assert cut.is_set()
    assert code == 1 and not report["ok"] and report["transfers"][0]["status"] == "timeout"
    assert report["holds"] == says, report


@pytest.mark.parametrize("sysid, confirmed", [(1, True), (2, False)])
def test_a_lost_final_ack_is_decided_by_the_read_back(emu, tmp_path, capsys, sysid, confirmed):
    """The relay drops the vehicle's first MISSION_ACK ACCEPTED; the client re-sends the last item.
    ArduPilot answers it MAV_MISSION_ERROR (GCS_MAVLINK::handle_mission_item, GCS_Common.cpp: not
    receiving), the read-back is the new mission: a success, "confirmed_by": "readback". PX4 ACKs the
    repeat ACCEPTED (handle_mission_item_both, mavlink_mission.cpp): a success of its own."""
    assert upload(tmp_path, capsys, "old.txt", wpl(12, 1), direct(emu, sysid))[0] == 0
    parser = M.MAVLink(None)
    dropped = threading.Event()

    def tap(data, to_vehicle):
        relay.loss = 0.0
        if to_vehicle or dropped.is_set():
            return
        for m in parser.parse_buffer(data) or []:
            if m.get_type() == "MISSION_ACK" and m.type == M.MAV_MISSION_ACCEPTED:
                relay.loss = 1.0                       # this datagram only: the next one resets it
                dropped.set()
    with LossyRelay(emu.address(sysid)[1], loss=0.0, dup=0.0, jitter=0.0, tap=tap) as relay:
        code, report = upload(tmp_path, capsys, "new.txt", wpl(15, 2), relay.address)
    assert dropped.is_set()
    tr = report["transfers"][0]
    assert code == 0 and report["ok"] and tr["status"] == "success", report
    assert (tr.get("confirmed_by") == "readback") is confirmed, report
    if confirmed:
        assert report["holds"].startswith("the whole new mission") and "MAV_MISSION_ERROR" in tr["message"], report
