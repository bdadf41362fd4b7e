"""Our client against our server over real UDP loopback sockets, clean and through a lossy relay."""
import threading

import pytest

from lossy_relay import LossyRelay
from swarmlink.mavlink.mission_table import ATOMIC
from swarmlink.mavlink.gcs import Gcs, LinkError
from swarmlink.mavlink.items import MissionItem, mavlink as M
from vehicle_shell import VehicleShell


def items(n, t=0, tag=0):
    cmd = {0: 16, 1: M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, 2: M.MAV_CMD_NAV_RALLY_POINT}[t]
    return [MissionItem(seq=k, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=cmd, current=int(k == 0 and t == 0),
                        param1=float(n if t == 1 else 0), x=473977420 + 100 * k + tag, y=85455940, z=30.0 + tag,
                        mission_type=t) for k in range(n)]


@pytest.fixture
def shell():
    s = VehicleShell(heartbeat_interval=0.2).start()
    yield s
    s.stop()


@pytest.mark.parametrize("t", [0, 1, 2])
def test_round_trip_each_type(shell, t):
    with Gcs(shell.address) as g:
        peer = g.connect(5)
        assert (peer.sysid, peer.autopilot) == (1, M.MAV_AUTOPILOT_ARDUPILOTMEGA)
        its = items(60, t)
        assert g.upload(its, t).ok
        assert shell.mission.items(t) == tuple(its)
        r, got = g.download(t)
        assert r.ok and got == tuple(its)
        assert g.clear(t).ok and shell.mission.items(t) == ()


def test_500_items_set_current_identity_and_commands(shell):
    with Gcs(shell.address) as g:
        g.connect(5)
        its = items(500)
        assert g.upload(its).ok
        r, got = g.download()
        assert got == tuple(its)
        assert g.set_current(7).ok and shell.mission.current == 7
        cr = g.command_long(M.MAV_CMD_DO_SET_MISSION_CURRENT, (9,))
        assert cr.ok and shell.mission.current == 9
        av = g.request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION")
        assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        assert g.command_long(31010).result == M.MAV_RESULT_UNSUPPORTED
        assert g.wait_for("MISSION_CURRENT", 3).seq == 9


def test_nack_reaches_client_with_name(shell):
    with Gcs(shell.address) as g:
        g.connect(5)
        r = g.upload(items(1001))
        assert r.status == "nack" and "MAV_MISSION_NO_SPACE" in r.message


def test_no_vehicle_is_a_clear_error():
    with Gcs("udpout:127.0.0.1:9") as g:
        with pytest.raises(LinkError, match="no vehicle heartbeat"):
            g.connect(0.5)


def test_lossy_relay_30_percent_each_way_100_items():
    shell = VehicleShell(item_timeout=0.02, retries=25, heartbeat_interval=0.2, rules=ATOMIC)   # PX4's store
    old, new = tuple(items(100, tag=1)), tuple(items(100, tag=2))
    shell.mission.load(0, old)
    partial = []
    lock = threading.Lock()
    inner = shell.mission.handle

    def watched(msg, now):  # the vehicle's stored mission after every message: old or new, never a mix
        out = inner(msg, now)
        with lock:
            if shell.mission.items() not in (old, new):
                partial.append(len(shell.mission.items()))
        return out
    shell.mission.handle = watched
    shell.start()
    relay = LossyRelay(shell.port, loss=0.3, dup=0.05, jitter=0.004, seed=7).start()
    try:
        with Gcs(relay.address, timeout=0.06, item_timeout=0.02, retries=25) as g:
            g.connect(10)
            r = g.upload(list(new))
            assert r.ok, r
            assert shell.mission.items() == new
            r, got = g.download()
            assert r.ok, r
            assert got == new
    finally:
        relay.stop()
        shell.stop()
    assert partial == []
    assert relay.stats["dropped"] > 50 and relay.stats["duplicated"] > 0


def test_two_ground_stations_at_once():
    """A second GCS that starts an upload mid-transfer is DENIED; the first completes; never a mix."""
    shell = VehicleShell(heartbeat_interval=0.2, item_timeout=2.0).start()   # a long window, not a race
    big, small = items(400, tag=1), items(5, tag=2)
    try:
        with Gcs(shell.address, 255) as a, Gcs(shell.address, 254) as b:
            a.connect(5)
            b.connect(5)
            a.send(M.MAVLink_mission_count_message(1, 1, len(big), 0))      # A's upload is under way
            assert a.driver.run_until(lambda: shell.mission.state.value == "receiving", 10)
            rb = b.upload(small)
            assert rb.status == "nack" and "MAV_MISSION_DENIED" in rb.message, rb
            assert shell.mission.items() == ()
            ra = a.upload(big)                                             # same GCS: restarts, completes
            assert ra.ok, ra
            assert shell.mission.items() == tuple(big)
    finally:
        shell.stop()
