"""The bus over real Zenoh sessions on loopback: round trips, malformed input, loss injection, router."""
import time

import pytest

from swarmlink.bus import keys as K
from swarmlink.bus import messages as M
from swarmlink.bus import Bus, Loss
from swarmlink.bus.config import BusConfig, BusConfigError, check_endpoint, free_port, open_hub
from waiting import wait_until

TIMEOUT = 15.0   # safety net only: loopback delivery takes well under a millisecond


def state(uav=1, seq=0):
    return M.UavState(uav=uav, time=float(seq), position=(1.0, 2.0, 3.0), mode="normal", seq=seq)


def settle(pub: Bus, sub_got: list, key: str):
    """Publish probes until the subscriber sees one: subscriptions propagate asynchronously."""
    n = 0
    while not sub_got and n < TIMEOUT * 20:
        pub.publish(key, state(seq=-1))
        time.sleep(0.05)
        n += 1
    assert sub_got, "subscription never became live"
    time.sleep(0.05)
    sub_got.clear()


@pytest.fixture
def hub():
    session, cfg = open_hub()
    bus = Bus(session, name="hub")
    yield bus, cfg
    bus.close()


def client(cfg, **kw):
    return Bus.open(BusConfig.client(cfg.endpoint), **kw)


def test_round_trip_between_two_client_sessions_through_the_hub(hub):
    _, cfg = hub
    with client(cfg, name="a") as a, client(cfg, name="b") as b:
        got = []
        b.subscribe(K.all_states("demo"), lambda k, m: got.append((k, m)), types=(M.UavState,))
        settle(a, got, K.uav_state("demo", 1))
        for i in range(20):
            a.publish(K.uav_state("demo", 1 + i % 3), state(1 + i % 3, i))
        assert wait_until(lambda: len(got) == 20)
        assert [m.seq for _, m in got] == list(range(20))
        assert got[1] == ("swarm/demo/uav/2/state", state(2, 1))
        assert b.counters.malformed == 0


def test_malformed_and_unexpected_messages_are_counted_and_dropped(hub):
    hb, cfg = hub
    with client(cfg) as b:
        got = []
        b.subscribe(K.all_states("demo"), lambda k, m: got.append(m), types=(M.UavState,))
        settle(hb, got, K.uav_state("demo", 1))
        key = K.uav_state("demo", 9)
        bad = [b"not json", b'{"type":"uav_state","v":7}', b'{"type":"uav_state","v":1}',
               M.encode(M.GcsCommand(uav=1, command="x"))]
        for p in bad:
            hb.publish_raw(key, p)
        hb.publish(key, state(9, 1))
        assert wait_until(lambda: len(got) == 1 and b.counters.malformed == 4)
        assert got == [state(9, 1)]
        reasons = [r for _, r in b.malformed_reasons]
        assert any("not JSON" in r for r in reasons) and any("unexpected type" in r for r in reasons)


def test_a_failing_callback_is_counted_not_propagated(hub):
    hb, cfg = hub
    with client(cfg) as b:
        got = []

        def cb(k, m):
            got.append(m)
            raise RuntimeError("agent bug")

        b.subscribe(K.all_states("demo"), cb)
        n = 0
        while not got and n < 300:
            hb.publish(K.uav_state("demo", 1), state())
            time.sleep(0.05)
            n += 1
        hb.publish(K.uav_state("demo", 1), state(seq=5))
        assert wait_until(lambda: any(m.seq == 5 for m in got))
        assert b.counters.callback_errors == len(got)


def test_outgoing_loss_is_seeded_and_about_the_requested_fraction(hub):
    hb, cfg = hub
    with client(cfg) as b, client(cfg, loss=Loss(outgoing=0.2, seed=42)) as a:
        got = []
        b.subscribe(K.all_states("demo"), lambda k, m: got.append(m.seq))
        tap = []
        hb.tap(K.all_states("demo"), lambda k, p: tap.append(p))
        settle(hb, got, K.uav_state("demo", 1))
        sent = [a.publish(K.uav_state("demo", 1), state(seq=i)) for i in range(500)]
        delivered = sum(sent)
        assert wait_until(lambda: len(got) == delivered)
        assert [i for i, ok in enumerate(sent) if ok] == got
        assert a.counters.dropped_out == 500 - delivered
        assert 0.12 < (500 - delivered) / 500 < 0.28
        # the same seed drops the same samples: what the collaboration tests rely on
        import random
        rng = random.Random(42)
        assert sent == [not (rng.random() < 0.2) for _ in range(500)]


def test_incoming_loss_does_not_affect_the_recorder_tap(hub):
    hb, cfg = hub
    with client(cfg) as a:
        hb.set_loss(Loss(incoming=0.5, seed=1))
        got, tap = [], []
        hb.subscribe(K.all_states("demo"), lambda k, m: got.append(m.seq))
        hb.tap(K.all_states("demo"), lambda k, p: tap.append(p))
        n = 0
        while not tap and n < 300:
            a.publish(K.uav_state("demo", 1), state(seq=-1))
            time.sleep(0.05)
            n += 1
        base_tap, base_got = len(tap), len(got)
        for i in range(400):
            a.publish(K.uav_state("demo", 1), state(seq=i))
        assert wait_until(lambda: len(tap) == base_tap + 400)
        lost = 400 - (len(got) - base_got)
        assert 100 < lost < 300
        assert hb.counters.dropped_in >= lost


def test_router_mode_and_clients(tmp_path):
    cfg = BusConfig.router(f"tcp/127.0.0.1:{free_port()}")
    with Bus.open(cfg), client(cfg) as a, client(cfg) as b:
        q, _ = b.inbox(K.collab(mission="m", kind="request"), types=(M.CollabRequest,))
        req = M.CollabRequest(request_id="1-1", uav=1, target=2, activities=("assess",), deadline=9.0,
                              predicted_end=12.0, time=1.0)
        end = time.monotonic() + TIMEOUT
        while q.empty() and time.monotonic() < end:
            a.publish(K.collab("m", "request", "1-1"), req)
            time.sleep(0.05)
        key, msg = q.get(timeout=1)
        assert key == "swarm/m/collab/request/1-1" and msg == req
        woke = []
        b.on_mail = woke.append                  # periodic state read at the next step wakes nobody
        quiet, _ = b.inbox(K.collab(mission="m", kind="done"), types=(M.CollabRequest,), wake=False)
        while quiet.empty() and time.monotonic() < end:
            a.publish(K.collab("m", "done", "1-1"), req)
            time.sleep(0.05)
        assert quiet.get(timeout=1)[1] == req and woke == []


def test_config_errors_are_clear():
    with pytest.raises(BusConfigError, match="expected tcp/HOST:PORT"):
        check_endpoint("localhost:7447")
    with pytest.raises(BusConfigError, match="port must be"):
        check_endpoint("tcp/127.0.0.1:70000")
    with pytest.raises(BusConfigError, match="needs an endpoint"):
        BusConfig(mode="client")
    with pytest.raises(BusConfigError, match="bad Zenoh mode"):
        BusConfig(mode="brokered")
    port = free_port()
    cfg = BusConfig.router(f"tcp/127.0.0.1:{port}")
    with Bus.open(cfg):
        with pytest.raises(BusConfigError, match="cannot open a Zenoh router session.*in use"):
            Bus.open(cfg)


def test_zenoh_config_disables_multicast_and_pins_loopback():
    import json
    hub = BusConfig.hub().to_zenoh()
    assert json.loads(hub.get_json("scouting/multicast/enabled")) is False
    assert json.loads(hub.get_json("mode")) == "router"
    [ep] = json.loads(hub.get_json("listen/endpoints"))
    assert ep.startswith("tcp/127.0.0.1:")
    cl = BusConfig.client("tcp/127.0.0.1:7447").to_zenoh()
    assert json.loads(cl.get_json("listen/endpoints")) == []      # a client never listens
    assert json.loads(cl.get_json("scouting/multicast/enabled")) is False


def test_mavlink_telemetry_bridge_keys(hub):
    import os
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    hb, cfg = hub
    frame = mavlink.MAVLink(None, 7, 1).heartbeat_encode(2, 3, 0, 0, 4).pack(mavlink.MAVLink(None, 7, 1))
    with client(cfg) as b:
        got = []
        b.subscribe_raw(K.mavlink_all(7), lambda k, p: got.append((k, p)))
        end = time.monotonic() + TIMEOUT
        while not got and time.monotonic() < end:
            hb.publish_mavlink(frame)
            time.sleep(0.05)
        assert got[0] == ("mavlink/7/1/HEARTBEAT", frame)
    with pytest.raises(ValueError, match="not a MAVLink frame"):
        hb.publish_mavlink(b"\x00\x01")
