"""The uploads made in flight after a lost final MISSION_ACK: a re-plan's upload (the ground station's
MissionOps) and an agent's handover edit (vehicle_agent.mission_edits) ask the read-back as `swarm
mission upload` does (readback_verdict). One emulator in this process (an ArduCopter and a PX4), real
UDP through a relay that drops the vehicle's first MISSION_ACK ACCEPTED. ArduPilot answers the re-sent
last item with MAV_MISSION_ERROR (GCS_MAVLINK::handle_mission_item, GCS_Common.cpp: not receiving):
the read-back is the whole new mission, so it is a success confirmed by the read-back and never a second
upload. PX4 re-ACKs the repeat ACCEPTED (handle_mission_item_both, mavlink_mission.cpp): a success of its
own, no read-back needed."""
from __future__ import annotations

import threading
import time

import pytest

from emulator import Emulator, RealClock
from emulator.config import EmulatorConfig, VehicleSpec
from groundstation.fleet.link import VehicleLink
from groundstation.fleet.missionops import MissionOps
from groundstation.fleet.state import MissionClock, Vehicle, Vehicles
from groundstation.fleet.track import Tracker
from lossy_relay import LossyRelay
from runlog import RunLog
from swarmlink.collab.values import InsertReason, InsertWork
from swarmlink.mavlink.autopilots import SIDECAR, ArduCopter, PX4Multicopter
from swarmlink.mavlink.items import mavlink as M
from swarmlink.mavlink.mission_client import MissionClient
from swarmlink.mavlink.slackmeta import (MissionSchedule, MissionVisit, TargetMeta, decode, encode_with_sidecar,
                                        flavor_for)
from swarmlink.mavlink.transport import Connection
from vehicle_agent import predict
from vehicle_agent.mission_edits import MissionEdits, MissionView

ORIGIN = (47.397742, 8.545594, 488.0)
FAMILY = {1: ArduCopter, 2: PX4Multicopter}
NAMES = {1: "ardupilot", 2: "px4"}
LIMIT = 30.0                 # wall s: generous, the transfers take well under a second


@pytest.fixture(scope="module")
def emu():
    cfg = EmulatorConfig(vehicles=tuple(VehicleSpec(s, home=(5.0 * s, 0.0, 0.0), family=f)
                                        for s, f in NAMES.items()), origin=ORIGIN, base_ports=(0,), seed=5)
    e = Emulator(cfg, clock=RealClock(1.0)).start()
    yield e
    e.stop()


class FinalAckDropper:
    """A relay to one vehicle that drops its first MISSION_ACK ACCEPTED and counts the uploads begun
    (MISSION_COUNTs sent to it)."""

    def __init__(self, port: int):
        self.parser, self.back = M.MAVLink(None), M.MAVLink(None)
        self.dropped = threading.Event()
        self.counts = 0
        self.relay = LossyRelay(port, loss=0.0, dup=0.0, jitter=0.0, tap=self.tap)

    def tap(self, data, to_vehicle):
        self.relay.loss = 0.0
        if to_vehicle:
            self.counts += sum(m.get_type() == "MISSION_COUNT" for m in self.back.parse_buffer(data) or [])
            return
        if self.dropped.is_set():
            return
        for m in self.parser.parse_buffer(data) or []:
            if m.get_type() == "MISSION_ACK" and m.type == M.MAV_MISSION_ACCEPTED:
                self.relay.loss = 1.0                   # this datagram only: the next one resets it
                self.dropped.set()

    def __enter__(self):
        self.relay.start()
        return self

    def __exit__(self, *exc):
        self.relay.stop()


def schedule(targets, version=1) -> MissionSchedule:
    vs = tuple(MissionVisit(TargetMeta(t, 300.0, 5.0, 200.0, 10.0 * t, 9.0 * t, version), (40.0 * t, 10.0, 30.0),
                            4.0, ((40.0 * t, 10.0, 30.0),)) for t in targets)
    return MissionSchedule(start=(0.0, 0.0, 30.0), visits=vs)


class GroundOps:
    """The ground station's MissionOps over one real link to a vehicle at `address`, pumped by the test."""

    def __init__(self, uav: int, address: str):
        self.link = VehicleLink(uav, address, ORIGIN, autopilot=FAMILY[uav]())
        self.vehicles = Vehicles({uav: Vehicle(uav, self.link, Tracker(uav, None, (1.0, 1.0, 1.0), {}))})
        self.log = RunLog()
        self.ops = MissionOps(self.vehicles, None, ORIGIN, self.log, MissionClock(self.vehicles), time.monotonic)

    def pump(self):
        self.link.receive()
        self.link.poll(time.monotonic())
        self.ops.poll()
        time.sleep(0.002)

    def until(self, pred):
        until(pred, self.pump)


def until(pred, pump) -> None:
    end = time.monotonic() + LIMIT
    while not pred():
        assert time.monotonic() < end, "not within the limit"
        pump()


@pytest.mark.parametrize("uav, confirmed", [(1, True), (2, False)])
def test_a_replan_upload_whose_final_ack_is_lost_is_decided_by_the_read_back(emu, uav, confirmed):
    with FinalAckDropper(emu.address(uav)[1]) as d:
        g = GroundOps(uav, d.relay.address)
        ops, log, vehicles = g.ops, g.log, g.vehicles
        try:
            g.until(lambda: g.link.heard)
            ops.replace(uav, schedule([1, 2, 3]))
            g.until(lambda: ops.pending(uav) is None and not ops.busy(uav))
        finally:
            g.link.close()
    assert d.dropped.is_set()
    assert d.counts == 1, f"{d.counts} uploads: the lost final ACK cost a re-upload"
    uploaded = [f for k, f in log.events if k == "mission_uploaded"]
    assert len(uploaded) == 1 and (uploaded[0].get("confirmed_by") == "readback") is confirmed, (uploaded, log.said)
    assert [v.target for v in vehicles[uav].tracker.schedule.visits] == [1, 2, 3]


@pytest.mark.parametrize("uav, confirmed", [(1, True), (2, False)])
def test_an_agents_handover_edit_whose_final_ack_is_lost_is_made(emu, uav, confirmed, caplog):
    ap = FAMILY[uav]()
    flavor = flavor_for(ap)
    items, sc = encode_with_sidecar(schedule([1, 2]), ORIGIN, flavor, ap.storage)
    view = MissionView(items=items, schedule=decode(items, ORIGIN, flavor, sc), flavor=flavor, storage=ap.storage,
                       seq=0, total=ap.mission_total(len(items)))
    profile = predict.UavProfile(uav=uav, cruise_speed=5.0, max_accel=2.0, detect=1.0, handle=1.0, assess=1.0,
                                 origin=ORIGIN)
    inserted: list = []
    kept: list = []
    with FinalAckDropper(emu.address(uav)[1]) as d:
        conn = Connection(d.relay.address, sysid=uav, compid=M.MAV_COMP_ID_ONBOARD_COMPUTER)
        client = MissionClient(target=(uav, 1), sysid=uav, compid=M.MAV_COMP_ID_ONBOARD_COMPUTER)
        client.int_items = True
        edits = MissionEdits(client, view, time.monotonic, uav=uav, profile=lambda: profile,
                             progress=lambda now: predict.Progress(now=now, position=(0.0, 0.0, 30.0), seq=0),
                             now=lambda: 0.0, on_download=lambda got: None,
                             on_inserted=lambda req, ok: inserted.append((req, ok)), on_sidecar=kept.append,
                             wait_for_plan=True)      # no read of the mission at start: it is given here
        edits.queue([InsertWork(9, 2, (100.0, 40.0, 30.0), 300.0, 1, InsertReason.AWARD, req_id="r9")])

        def pump():
            for msg in conn.receive(0.002):
                for m in client.handle(msg, time.monotonic()):
                    conn.send(m)
            for m in client.poll(time.monotonic()):
                conn.send(m)
            edits.step()
        try:
            until(lambda: inserted and edits.idle, pump)
        finally:
            conn.close()
    assert d.dropped.is_set()
    assert inserted == [("r9", True)], caplog.text
    assert d.counts == 1, f"{d.counts} uploads"
    assert 9 in [v.target for v in view.schedule.visits]
    assert len(kept) == (1 if flavor.carrier == SIDECAR else 0)      # a PX4 edit's sidecar: published once


def test_a_schedule_replaced_while_its_predecessor_uploads_is_uploaded_next(emu):
    """A re-plan that lands while the previous one is being uploaded is not lost when that upload ends."""
    uav = 1
    g = GroundOps(uav, "udpout:%s:%d" % emu.address(uav))
    ops = g.ops
    try:
        g.until(lambda: g.link.heard)
        ops.replace(uav, schedule([1, 2, 3]))
        g.until(lambda: ops.busy(uav))
        ops.replace(uav, schedule([4, 5]))                  # while [1, 2, 3] is on its way
        g.until(lambda: ops.pending(uav) is None and not ops.busy(uav))
    finally:
        g.link.close()
    assert [v.target for v in g.vehicles[uav].tracker.schedule.visits] == [4, 5]
