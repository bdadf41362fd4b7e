"""The status question on the authenticated bus: `swarm status` as `observer` is answered by the ground
station's queryable (joined as `gcs`); a status served by anyone else (here the observer) reaches nobody."""
from __future__ import annotations

import json
import queue

import pytest

from groundstation.cli import main
from groundstation.fleet.messages import FleetStatus, status_key
from groundstation.fleet.ops import StatusBoard
from groundstation.fleet.state import MissionClock, RunStatus, Targets, Vehicles
from swarmlink.bus import Bus
from swarmlink.bus import messages as bus_messages
from secure_router import open_free_router
from swarmlink.bus.secure import generate, open_client
from swarmlink.record.summary import RunTally


@pytest.fixture(scope="module")
def secure(tmp_path_factory):
    d = generate(tmp_path_factory.mktemp("pki"), uavs=[1])
    router, ep = open_free_router(d)
    try:
        yield d, ep
    finally:
        router.close()


def test_observer_status_is_answered_by_the_ground_stations_queryable(secure, capsys):
    d, ep = secure
    gcs = Bus(open_client(d, "gcs", ep), name="gcs")
    vehicles = Vehicles({})
    board = StatusBoard("sec-q", RunStatus(), MissionClock(vehicles), Targets({1: 60.0}, {}), vehicles,
                        RunTally("sec-q", 0, 1), bus=gcs)
    try:
        board.publish()           # once: a later answer can only be the queryable's
        rc = main(["status", "--json", "--zenoh-connect", ep, "--zenoh-secure", str(d.root), "--mission", "sec-q",
                   "--timeout", "15"])
    finally:
        board.close()
        gcs.close()
    assert rc == 0
    st = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert st["mission"] == "sec-q" and st["targets"] == 1 and isinstance(st["age_s"], float)


def test_a_status_served_by_an_observer_reaches_nobody(secure):
    d, ep = secure
    forger = Bus(open_client(d, "observer", ep), name="observer")
    gcs = Bus(open_client(d, "gcs", ep), name="gcs")
    asker = Bus(open_client(d, "operator", ep), name="operator")

    def status(mission: str) -> bytes:
        return bus_messages.encode(FleetStatus(mission=mission, time=1.0, state="finished", targets=9,
                                               targets_completed=9, late_targets=0))
    got: queue.SimpleQueue = queue.SimpleQueue()
    try:
        forger.serve(status_key("sec-f"), lambda: (status("sec-f"), b"0.0"))
        gcs.serve(status_key("sec-g"), lambda: (status("sec-g"), b"0.0"))    # declared after the forger's
        asker.ask(status_key("sec-g"), lambda _k, m, _a: got.put(m), timeout=10.0, types=(FleetStatus,))
        assert got.get(timeout=15.0).mission == "sec-g"       # the ground station's is heard
        asker.ask(status_key("sec-f"), lambda _k, m, _a: got.put(m), timeout=1.0, types=(FleetStatus,))
        with pytest.raises(queue.Empty):
            got.get(timeout=1.5)  # the get's own timeout is 1 s: nothing after it
    finally:
        asker.close()
        gcs.close()
        forger.close()
