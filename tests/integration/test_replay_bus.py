"""Bus and recorder together over real sessions: a tapped hub records the agents' samples, and
`swarm replay --republish` plays a recording back to live subscribers."""
import json
import time

from groundstation.cli import main
from swarmlink.bus import keys as K
from swarmlink.bus import messages as M
from swarmlink.bus import Bus, Loss
from swarmlink.bus.config import BusConfig, free_port, open_hub
from swarmlink.record import rawframe
from swarmlink.record.reader import read
from swarmlink.record.republish import republish
from record_synth import SynthSpec, synth_run
from swarmlink.record.recorder import Recorder
from waiting import wait_until


def test_hub_tap_records_every_sample_even_with_loss_injected(tmp_path):
    path = str(tmp_path / "tap.mcap")
    session, cfg = open_hub()
    hub = Bus(session, name="hub", loss=Loss(incoming=0.5, seed=3))
    rec = Recorder(path)
    rec.attach(hub, K.mission_all("demo"))
    try:
        with Bus.open(BusConfig.client(cfg.endpoint), name="agent") as agent:
            probe = []
            hub.tap(K.mission_all("demo"), lambda k, p: probe.append(k))
            while not probe:
                agent.publish_raw(K.uav_event("demo", 1), b"probe")
                time.sleep(0.05)
            base = rec.messages
            for i in range(300):
                agent.publish(K.uav_state("demo", 1 + i % 5),
                              M.UavState(uav=1 + i % 5, time=i / 10, position=(0.0, 0.0, 30.0), mode="normal", seq=i))
            agent.publish_raw(K.uav_state("demo", 1), b"\x00garbage")
            assert wait_until(lambda: rec.messages >= base + 301)
    finally:
        hub.close()
        rec.close()
    states = []
    r = read(path, lambda ch, m: states.append((ch.topic, ch.message_encoding, m.data))
             if ch.topic.startswith("swarm/demo/uav/") and ch.topic.endswith("/state") else None)
    good = [json.loads(d)["seq"] for t, e, d in states if e == "json"]
    assert good == list(range(300))
    assert [rawframe.payload(e, d) for t, e, d in states if e != "json"] == [b"\x00garbage"]
    assert r.complete


def test_republish_reaches_live_subscribers(tmp_path):
    path = str(tmp_path / "run.mcap")
    synth_run(path, SynthSpec(vehicles=2, targets=2, rate_hz=2))
    counts = {"bus": 0, "mav_rx": 0}

    def count(ch, m):
        if not ch.topic.startswith("/"):
            counts["bus"] += 1
        elif rawframe.is_raw(ch) and ch.metadata["direction"] == "rx":
            counts["mav_rx"] += len(rawframe.frames_of(ch, m.data))
    read(path, count)
    ep = f"tcp/127.0.0.1:{free_port()}"
    with Bus.open(BusConfig.router(ep)), Bus.open(BusConfig.client(ep)) as watcher:
        states, frames = [], []
        watcher.subscribe(K.all_states("synth"), lambda k, m: states.append(m), types=(M.UavState,))
        watcher.subscribe_raw(K.mavlink_all(), lambda k, p: frames.append(k))
        with Bus.open(BusConfig.client(ep)) as probe:    # wait until the subscription is live
            while not states:
                probe.publish(K.uav_state("synth", 9), M.UavState(uav=9, time=0.0, position=(0.0, 0.0, 0.0), mode="x"))
                time.sleep(0.05)
        states.clear()
        # through the CLI, as fast as possible
        assert main(["replay", path, "--republish", "--speed", "0", "--zenoh-connect", ep]) == 0
        assert wait_until(lambda: len(states) == counts["bus"] and len(frames) == counts["mav_rx"])
        assert {m.uav for m in states} == {1, 2}
        assert any(k.startswith("mavlink/1/1/GLOBAL_POSITION_INT") for k in frames)


def test_republish_paces_by_recorded_time_with_an_injected_clock(tmp_path):
    path = str(tmp_path / "run.mcap")
    synth_run(path, SynthSpec(vehicles=1, targets=1, rate_hz=1, collab=False))
    now = [0.0]
    slept = []

    def sleep(d):
        slept.append(d)
        now[0] += d

    class FakeBus:
        n = 0

        def publish_raw(self, key, data, lossy=True):
            self.n += 1

    bus = FakeBus()
    n, rec = republish(path, bus, speed=10.0, clock=lambda: now[0], sleep=sleep)
    assert n == bus.n > 0 and rec.complete
    times = []
    read(path, lambda ch, m: times.append(m.log_time)
         if not ch.topic.startswith("/") or (rawframe.is_raw(ch) and ch.metadata["direction"] == "rx") else None)
    dur = (max(times) - min(times)) / 1e9
    assert abs(now[0] - dur / 10.0) < 0.01
