"""The live Foxglove server with a real WebSocket client: channels advertised, vehicle positions
received, a stalled viewer that slows nobody, and `swarm replay --foxglove`'s library side."""
import threading
import time

import pytest

from foxglove_viewer import Viewer
from record_synth import T0_NS, SynthSpec, synth_run
from waiting import wait_until
from swarmlink.record.frames import mavlink
from swarmlink.record.live import EVERYTHING, Limits, LiveServer
from swarmlink.record.recorder import Recorder


def position_frames(uav, n, start=0):
    mav = mavlink.MAVLink(None, uav, 1)
    return [mav.global_position_int_encode(200 * k, 473977420 + 10 * k, 85455940 + uav * 100, 518000, 30000,
                                           100, 0, 0, 9000).pack(mav) for k in range(start, start + n)]


def test_a_viewer_sees_the_channels_and_the_vehicles_move():
    live = LiveServer(port=0, limits=EVERYTHING)          # positions 5 ms apart: all of them
    rec = Recorder(None)
    rec.add_sink(live)
    v = Viewer(live.url)
    try:
        for u in (1, 2):
            for f in position_frames(u, 1):
                rec.mavlink(f"uav{u}", "rx", f)
        v.pump(lambda got: v.topic("/uav/1/location") and v.topic("/uav/2/location"))
        assert v.topic("/uav/1/location")["schemaName"] == "foxglove.LocationFix"
        raw = v.topic("/mavlink/uav1/rx")
        assert raw["schemaName"] == "mavlink.Frame" and raw["encoding"] == "protobuf"
        v.subscribe("/uav/1/location", "/uav/2/location")
        time.sleep(0.3)                                   # the subscription reaches the server
        stop = threading.Event()

        def fly():
            k = 1
            while not stop.is_set() and k < 5000:
                for u in (1, 2):
                    for f in position_frames(u, 1, k):
                        rec.mavlink(f"uav{u}", "rx", f)
                k += 1
                time.sleep(0.005)
        th = threading.Thread(target=fly)
        th.start()
        try:
            got = v.pump(lambda got: {c["topic"] for c, _, _ in got} == {"/uav/1/location", "/uav/2/location"}
                         and len(got) >= 6)
        finally:
            stop.set()
            th.join()
        for c, t, payload in got:
            fix = v.decoder(c)(payload)
            assert fix.frame_id == "uav" + c["topic"].split("/")[2] and 47.39 < fix.latitude < 47.41
            assert t > 1_600_000_000 * 10 ** 9             # the record's log_time: the wall clock
        lats = [v.decoder(c)(p).latitude for c, _, p in got if c["topic"] == "/uav/1/location"]
        assert len(set(lats)) > 1                          # moving
    finally:
        v.close()
        rec.close()
        live.close()
    assert live.sent > 0


def test_a_stalled_viewer_slows_nobody_and_drops_are_counted():
    live = LiveServer(port=0, client_backlog=64, limits=EVERYTHING)
    rec = Recorder(None)
    rec.add_sink(live)
    stalled = Viewer(live.url)                          # subscribes, then never reads again
    try:
        rec.mavlink("uav1", "rx", position_frames(1, 1)[0])
        stalled.pump(lambda got: stalled.topic("/mavlink/uav1/rx") and stalled.topic("/uav/1/location")
                     and stalled.topic("/uav/1/mavlink/GLOBAL_POSITION_INT"))
        stalled.subscribe("/mavlink/uav1/rx", "/uav/1/location", "/uav/1/mavlink/GLOBAL_POSITION_INT")
        time.sleep(0.3)
        frames = position_frames(1, 5000, 1)
        for f in frames:                                   # 5000 frames, ~20000 records: the producer goes on
            rec.mavlink("uav1", "rx", f)
        rec.flush()
        fresh = Viewer(live.url)                           # a second viewer still gets live data
        try:
            fresh.pump(lambda got: fresh.topic("/uav/1/location"))
            fresh.subscribe("/uav/1/location")
            time.sleep(0.3)
            for f in position_frames(1, 50, 10000):
                rec.mavlink("uav1", "rx", f)
            got = fresh.pump(lambda got: len(got) >= 10)
            assert all(c["topic"] == "/uav/1/location" for c, _, _ in got)
        finally:
            fresh.close()
    finally:
        stalled.close()
        n = rec.close()
        live.close()
    # every record made, none held back: 3 per position (raw, decoded, LocationFix) and telemetry once
    # per vehicle second (positions 200 ms apart: k = 0, 5, ..., 5000 and 10000, ..., 10045)
    assert n == 3 * 5051 + 1001 + 10


def test_messages_the_pump_cannot_take_are_dropped_and_counted():
    live = LiveServer(port=0, backlog=100, pump=False, limits=EVERYTHING)   # the pump held: nothing leaves
    try:
        live.channel(1, "/x", "json", None, {})
        live.subscribed("/x", +1)                                 # as a viewer's subscription does
        for k in range(250):
            live.message(1, b"{}", k, k)
        assert live.dropped == 150 and live.sent == 0
        live.start()
        wait_until(lambda: live.sent >= 100, 10)
        assert live.sent == 100
    finally:
        live.close()


def test_serving_a_recording_as_a_live_run(tmp_path):
    from groundstation.replay import serve_foxglove
    path = str(tmp_path / "run.mcap")
    synth_run(path, SynthSpec(vehicles=2, targets=3, rate_hz=2))
    live = LiveServer(port=0)
    ready = threading.Event()
    res = {}
    th = threading.Thread(target=lambda: res.update(serve_foxglove(path, server=live, speed=10.0,
                                                                   on_ready=lambda s: ready.set())))
    th.start()
    try:
        assert ready.wait(10)
        v = Viewer(live.url)
        try:
            v.pump(lambda got: v.topic("/uav/2/location") and v.topic("/plan/geojson"))
            v.subscribe("/uav/2/location")
            got = v.pump(lambda got: len(got) >= 3)
            assert all(got_t >= T0_NS for _, got_t, _ in got)     # the recorded log times
        finally:
            v.close()
    finally:
        th.join(120)
    assert not th.is_alive() and res["messages"] > 0 and res["bad_events"] == 0


def test_the_server_listens_on_loopback_by_default():
    from swarmlink.record.live import DEFAULT_HOST, DEFAULT_PORT
    assert (DEFAULT_HOST, DEFAULT_PORT) == ("127.0.0.1", 8765)
    import inspect
    sig = inspect.signature(LiveServer)
    assert sig.parameters["host"].default == "127.0.0.1" and sig.parameters["port"].default == 8765
    from groundstation.replay import serve_foxglove
    sig = inspect.signature(serve_foxglove)
    assert sig.parameters["host"].default == "127.0.0.1" and sig.parameters["port"].default == 8765


@pytest.mark.parametrize("host", ["127.0.0.1"])
def test_a_server_on_a_taken_port_is_a_clear_error(host):
    a = LiveServer(host, 0)
    try:
        with pytest.raises(Exception):
            LiveServer(host, a.port)
    finally:
        a.close()


def test_a_viewer_that_subscribes_late_gets_the_plan_drawn_before():
    live = LiveServer(port=0)
    rec = Recorder(None, threaded=False)
    rec.add_sink(live)
    toml = ('[mission]\nname = "late"\norigin = { lat = 47.397742, lon = 8.545594, alt = 488.0 }\n'
            '[[uav]]\nid = 1\nstart = [0.0, 0.0, 30.0]\n[[target]]\nid = 5\nposition = [50.0, 0.0, 30.0]\n'
            'deadline = 90.0\n')
    rec.write_run_info(scenario="late", vehicles=1, targets=1, scenario_toml=toml,
                       plan={"routes": [{"uav": 1, "targets": [5]}]})          # drawn now, nobody watching
    assert not live.wait_for_viewer(0.2)
    v = Viewer(live.url)
    try:
        v.pump(lambda got: v.topic("/plan/geojson") and v.topic("/plan/scene"))
        v.subscribe("/plan/geojson", "/plan/scene")
        assert live.wait_for_viewer(10)
        got = v.pump(lambda got: {c["topic"] for c, _, _ in got} == {"/plan/geojson", "/plan/scene"})
        geo = next(v.decoder(c)(p) for c, _, p in got if c["topic"] == "/plan/geojson")
        assert '"target": 5' in geo.geojson or '"target":5' in geo.geojson
    finally:
        v.close()
        rec.close()
        live.close()


def test_limits_sort_channels_into_whole_view_and_traffic():
    from swarmlink.record.live import TRAFFIC, VIEW, WHOLE
    kinds = {t: Limits.kind(t) for t in ["/plan/geojson", "/plan/scene", "/log", "/events/target_done",
                                          "/uav/3/location", "/uav/3/telemetry", "/uav/3/scene",
                                          "/mavlink/uav3/rx", "/uav/3/mavlink/GLOBAL_POSITION_INT",
                                          "/uav/3/mavlink_tx/HEARTBEAT", "swarm/m/uav/3/state"]}
    assert [t for t, k in kinds.items() if k == WHOLE] == ["/plan/geojson", "/plan/scene", "/log",
                                                           "/events/target_done"]
    assert [t for t, k in kinds.items() if k == VIEW] == ["/uav/3/location", "/uav/3/telemetry", "/uav/3/scene"]
    assert all(kinds[t] == TRAFFIC for t in ["/mavlink/uav3/rx", "/uav/3/mavlink/GLOBAL_POSITION_INT",
                                             "/uav/3/mavlink_tx/HEARTBEAT", "swarm/m/uav/3/state"])
    lim = Limits(view_hz=10, traffic_hz=2)
    assert (lim.interval_ns("/log"), lim.interval_ns("/uav/1/location"), lim.interval_ns("/mavlink/uav1/rx")) == \
        (0, 100_000_000, 500_000_000)
    assert EVERYTHING.interval_ns("/mavlink/uav1/rx") == 0


def test_the_mission_transfer_channels_are_not_announced_while_the_traffic_is_sampled():
    hidden = ["/uav/3/mavlink/MISSION_REQUEST_INT", "/uav/3/mavlink_tx/MISSION_ITEM_INT",
              "/uav/12/mavlink/MISSION_ACK", "/uav/12/mavlink_tx/MISSION_COUNT"]
    kept = ["/uav/3/mavlink/MISSION_CURRENT", "/uav/3/mavlink/MISSION_ITEM_REACHED", "/uav/3/mavlink/HEARTBEAT",
            "/mavlink/uav3/tx", "/events/mission_uploaded", "/uav/3/telemetry", "swarm/m/uav/3/MISSION_ACK"]
    assert [t for t in hidden + kept if not Limits().shown(t)] == hidden
    assert all(EVERYTHING.shown(t) and Limits(traffic_hz=0).shown(t) for t in hidden)
    live = LiveServer(port=0, pump=False)
    try:
        for cid, topic in enumerate(hidden + kept, 1):
            live.channel(cid, topic, "json", None, {})
            live.subscribed(topic, +1)          # a subscription by topic cannot reach an unannounced channel
        for cid in range(1, len(hidden + kept) + 1):
            live.message(cid, b"{}", T0_NS, 0)
        assert live.hidden == len(hidden) and live.dropped == live.limited == 0
        live.start()
        wait_until(lambda: live.sent >= len(kept), 10)
        assert live.sent == len(kept)           # the kept channels' messages, none of the hidden ones
    finally:
        live.close()


def test_only_subscribed_channels_are_queued_and_the_limits_count_what_they_hold_back():
    live = LiveServer(port=0, pump=False, limits=Limits(view_hz=10, traffic_hz=1))
    try:
        for cid, topic in enumerate(["/mavlink/uav1/rx", "/uav/1/location", "/log", "/mavlink/uav2/rx"], 1):
            live.channel(cid, topic, "json", None, {})
        for topic in ("/mavlink/uav1/rx", "/uav/1/location", "/log"):
            live.subscribed(topic, +1)
        for k in range(300):                   # 3 s of log time, a message of each every 10 ms
            for cid in (1, 2, 3, 4):
                live.message(cid, b"{}", T0_NS + k * 10_000_000, 0)
        # raw frames 1 a second: 3; locations 10 a second: 30; the log whole: 300; uav2 unwatched: none
        assert live.limited == (300 - 3) + (300 - 30) and live.dropped == 0
        live.start()
        wait_until(lambda: live.sent >= 333, 10)
        assert live.sent == 333
    finally:
        live.close()


def test_a_viewer_gets_the_traffic_sampled_and_the_view_whole_while_the_file_keeps_all():
    live = LiveServer(port=0)                  # the default limits, as `swarm run --foxglove` has them
    rec = Recorder(None)
    rec.add_sink(live)
    v = Viewer(live.url)
    try:
        frames = position_frames(1, 61)
        rec.mavlink("uav1", "rx", frames[0], time_ns=T0_NS)
        v.pump(lambda got: v.topic("/mavlink/uav1/rx") and v.topic("/uav/1/location"))
        v.subscribe("/mavlink/uav1/rx", "/uav/1/location", "/uav/1/mavlink/GLOBAL_POSITION_INT")
        assert live.wait_for_viewer(10)
        wait_until(lambda: live.subscriptions >= 3, 10)
        for k, f in enumerate(frames[1:], 1):          # 12 s of log time, a position every 200 ms
            rec.mavlink("uav1", "rx", f, time_ns=T0_NS + 10**9 + k * 200_000_000)
        got = v.pump(lambda got: sum(c["topic"] == "/uav/1/location" for c, _, _ in got) >= 60)
        n = rec.close()
    finally:
        v.close()
        live.close()
    by = {}
    for c, _, _ in got:
        by[c["topic"]] = by.get(c["topic"], 0) + 1
    assert by["/uav/1/location"] == 60                  # 5 a second: under view_hz, every one
    assert by["/mavlink/uav1/rx"] == by["/uav/1/mavlink/GLOBAL_POSITION_INT"] == 12    # 1 a second
    assert n == 3 * 61 + 13 and live.limited == 2 * (60 - 12)   # the file: all of them (+ telemetry 1/s)
