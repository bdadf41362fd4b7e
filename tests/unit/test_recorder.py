"""The recorder on real MCAP files: round trip, signing stripped, thread safety, crash and damage."""
import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarmlink.record import events as record_events
from swarmlink.record.foxglove import read_location
from swarmlink.record.frames import frame_header, strip_signature
from swarmlink.record.reader import RecordingError, read
from record_synth import SIGNING_KEY, SynthSpec, raw_frames, synth_run
from swarmlink.record.recorder import Recorder


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("rec") / "synth.mcap")
    return path, synth_run(path)


def test_round_trip_channels_metadata_and_counts(synth):
    path, res = synth
    msgs = []
    rec = read(path, lambda ch, m: msgs.append((ch, m)))
    assert rec.complete and rec.error is None
    assert rec.messages == len(msgs) == res.expected["messages_recorded"] == res.live["messages_recorded"]
    assert res.live == res.expected
    raw = [c for c in rec.channels.values() if c.topic.startswith("/mavlink/")]
    assert raw and all(c.message_encoding == "protobuf" and rec.schemas[c.schema_id].name == "mavlink.Frame"
                       for c in raw)
    assert {(c.metadata["link"], c.metadata["direction"]) for c in raw} >= {("uav1", "rx"), ("uav1", "tx")}
    by_topic = {c.topic: c for c in rec.channels.values()}
    fix = by_topic["/uav/2/location"]
    assert rec.schemas[fix.schema_id].name == "foxglove.LocationFix"
    assert rec.schemas[by_topic["/log"].schema_id].name == "foxglove.Log"
    gp = rec.schemas[by_topic["/uav/1/mavlink/GLOBAL_POSITION_INT"].schema_id]
    assert gp.encoding == "jsonschema" and "lat" in json.loads(gp.data)["properties"]
    run = rec.run_info()
    assert run["scenario"] == "synth" and run["vehicles"] == 3 and run["seed"] == "0"
    assert set(run["versions"]) >= {"pymavlink", "eclipse-zenoh", "mcap"}
    assert "[[target]]" in rec.metadata["scenario"]["toml"]
    assert rec.plan()["routes"][0]["uav"] == 1
    # decoded JSON mirrors the raw frames one for one (each synthetic frame is on one link only)
    n_raw = sum(1 for ch, _ in msgs if ch.topic.startswith("/mavlink/"))
    n_json = sum(1 for ch, _ in msgs if "/mavlink/" in ch.topic[1:] or "/mavlink_tx/" in ch.topic)
    assert n_raw == n_json > 0
    fixes = [read_location(ch.message_encoding, m.data) for ch, m in msgs if ch.topic == "/uav/1/location"]
    assert abs(fixes[0][0] - 47.3977) < 0.01


def test_signatures_stripped_and_setup_signing_refused(synth):
    path, res = synth
    frames = [f for _, _, f in raw_frames(path)]
    parser = mavlink.MAVLink(None)
    names = set()
    for f in frames:
        h = frame_header(f)
        assert h is not None and not h.signed
        names.add(parser.decode(bytearray(f)).get_type())     # CRC checked by pymavlink
    assert "SETUP_SIGNING" not in names and {"HEARTBEAT", "GLOBAL_POSITION_INT"} <= names
    assert res.refused == 1 and res.stripped > 0
    assert not any(SIGNING_KEY in f for f in frames)


def test_strip_signature_keeps_the_message():
    mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    mav.signing.secret_key, mav.signing.sign_outgoing = SIGNING_KEY, True
    mav.signing.link_id, mav.signing.timestamp = 2, 9
    msg = mav.statustext_encode(4, b"at risk")
    signed = msg.pack(mav)
    assert frame_header(signed).signed
    plain = strip_signature(signed)
    assert len(plain) == len(signed) - 13 and not frame_header(plain).signed
    back = mavlink.MAVLink(None).decode(bytearray(plain))
    assert back.text == "at risk" and back.get_srcSystem() == 7
    unsigned = mavlink.MAVLink(None, 7, 1).heartbeat_encode(1, 2, 3, 4, 5).pack(mavlink.MAVLink(None, 7, 1))
    assert strip_signature(unsigned) == unsigned
    assert strip_signature(mav.setup_signing_encode(1, 1, SIGNING_KEY, 0).pack(mav)) is None


def test_concurrent_writers_lose_nothing(tmp_path):
    path = str(tmp_path / "threads.mcap")
    rec = Recorder(path, decode=False, flush_interval=0.05)
    frame = mavlink.MAVLink(None, 1, 1).heartbeat_encode(1, 2, 3, 4, 5).pack(mavlink.MAVLink(None, 1, 1))

    def work(i):
        for k in range(2000):
            if k % 2:
                rec.mavlink(f"link{i}", "rx", frame)
            else:
                rec.zenoh(f"swarm/x/uav/{i}/state", b'{"type":"t","v":1}')

    ts = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert rec.close() == 8000
    seqs: dict[int, list[int]] = {}
    r = read(path, lambda ch, m: seqs.setdefault(ch.id, []).append(m.sequence))
    assert r.messages == 8000 and r.complete
    assert all(s == list(range(len(s))) for s in seqs.values())


def test_bad_events_raise_clear_errors(tmp_path):
    with Recorder(str(tmp_path / "e.mcap")) as rec:
        with pytest.raises(record_events.EventError, match="unknown event kind 'target_finished'"):
            rec.event("target_finished", time=1.0)
        with pytest.raises(record_events.EventError, match="missing field 'late'"):
            rec.event("target_done", time=1.0, uav=1, target=2, deadline=3.0)
        with pytest.raises(record_events.EventError, match="field 'uav' must be int"):
            rec.event("target_done", time=1.0, uav="1", target=2, deadline=3.0, late=False)
        with pytest.raises(record_events.EventError, match="unknown field"):
            rec.event("log", time=1.0, level="info", text="x", colour="red")
        with pytest.raises(ValueError, match="direction"):
            rec.mavlink("l", "up", b"")
    for kind in record_events.EVENTS:
        s = record_events.json_schema(kind)
        assert s["title"] == f"swarm.event.{kind}" and "time" in s["required"]


CHILD = r"""
import sys, time
from swarmlink.record.recorder import Recorder
rec = Recorder(sys.argv[1], decode=False, flush_interval=0.1, chunk_size=4096)
k = 0
while True:
    rec.zenoh("swarm/k/uav/1/state", b'{"type":"x","v":1,"k":%d}' % k)
    k += 1
    if k % 200 == 0:
        time.sleep(0.005)
"""


def test_sigkilled_recording_is_recovered_up_to_the_last_complete_chunk(tmp_path):
    path = str(tmp_path / "killed.mcap")
    snap = tmp_path / "snapshot.mcap"
    p = subprocess.Popen([sys.executable, "-c", CHILD, path], stderr=subprocess.PIPE)
    try:
        end = time.monotonic() + 30
        seen = 0
        while time.monotonic() < end:
            time.sleep(0.1)
            if os.path.exists(path) and os.path.getsize(path) > 20000:
                with open(path, "rb") as f:     # readable while being written: a prefix of it, as
                    snap.write_bytes(f.read())  # it was then (the live file grows faster than it reads)
                seen = read(str(snap)).messages
                if seen > 1000:
                    break
        assert seen > 1000, p.stderr.read().decode() if p.poll() is not None else "child too slow"
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=10)
    assert p.returncode == -signal.SIGKILL
    ks = []
    rec = read(path, lambda ch, m: ks.append(json.loads(m.data)["k"]))
    assert not rec.complete and ("writer" in rec.error or "truncated" in rec.error)
    assert rec.messages >= seen and ks == list(range(len(ks)))   # a gapless prefix


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("dmg") / "small.mcap")
    synth_run(path, SynthSpec(vehicles=2, targets=2, rate_hz=2), chunk_size=8192)
    return path, read(path).messages


def test_truncated_file_gives_clear_error_and_what_could_be_read(small, tmp_path):
    path, total = small
    data = open(path, "rb").read()
    cut = str(tmp_path / "cut.mcap")
    open(cut, "wb").write(data[: len(data) // 2])
    rec = read(cut)
    assert not rec.complete and "truncated" in rec.error
    assert 0 < rec.messages < total
    assert "run" in rec.metadata


def test_corrupted_chunk_gives_clear_error(small, tmp_path):
    path, total = small
    data = bytearray(open(path, "rb").read())
    mid = len(data) // 2
    data[mid: mid + 64] = bytes(64)
    bad = str(tmp_path / "bad.mcap")
    open(bad, "wb").write(bytes(data))
    rec = read(bad)
    assert "corrupt" in rec.error and not rec.complete
    assert rec.messages < total


@pytest.mark.parametrize("content", [b"", b"hello world, not mcap", b"\x89MCAP0\r"])
def test_not_mcap_at_all(tmp_path, content):
    p = tmp_path / "x.mcap"
    p.write_bytes(content)
    with pytest.raises(RecordingError, match="not an MCAP file"):
        read(str(p))


def test_unthreaded_mode_writes_the_same_recording(synth, tmp_path):
    path, res = synth
    other = str(tmp_path / "inline.mcap")
    res2 = synth_run(other, threaded=False)
    a, b = [], []
    read(path, lambda ch, m: a.append((ch.topic, m.log_time, m.data)))
    read(other, lambda ch, m: b.append((ch.topic, m.log_time, m.data)))
    assert a == b and res2.expected == dict(res.expected, mcap=other)


def test_a_full_backlog_blocks_the_producer_instead_of_losing(tmp_path):
    path = str(tmp_path / "bp.mcap")
    rec = Recorder(path, max_backlog=50)
    for k in range(5000):
        rec.zenoh("swarm/b/uav/1/state", b'{"type":"x","v":1,"k":%d}' % k)
        assert rec.backlog <= 51
    assert rec.close() == 5000
    ks = []
    read(path, lambda ch, m: ks.append(json.loads(m.data)["k"]))
    assert ks == list(range(5000))


def test_the_mcap_librarys_seeking_reader_opens_it(synth):
    from mcap.reader import make_reader

    path, res = synth
    with open(path, "rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        assert summary.statistics.message_count == res.expected["messages_recorded"]
        assert {s.name for s in summary.schemas.values()} >= {"foxglove.LocationFix", "foxglove.Log", "swarm.bus"}
        fixes = list(r.iter_messages(topics=["/uav/1/location"]))
        assert fixes and all(ch.topic == "/uav/1/location" for _, ch, _ in fixes)
        assert {m.name for m in r.iter_metadata()} >= {"run", "scenario", "plan"}


def test_back_pressure_waits_only_until_the_backlog_is_under_its_bound(tmp_path):
    """Waiting until the backlog was half of its bound held a caller (the run loop) while the writer
    did 50,000 inputs; now it goes on as soon as the backlog is back under its bound (1% margin)."""
    gate = threading.Semaphore(0)

    class Gated:                        # a viewer that takes one record per permit
        def channel(self, *a):
            pass

        def message(self, *a):
            gate.acquire()

    def until(pred):
        end = time.monotonic() + 30
        while not pred():
            assert time.monotonic() < end
            time.sleep(0.001)

    path = str(tmp_path / "g.mcap")
    rec = Recorder(path, max_backlog=100)
    rec.add_sink(Gated())
    sent = [0]

    def produce():
        for k in range(300):
            rec.zenoh("swarm/g", b'{"k":%d}' % k)
            sent[0] += 1
    th = threading.Thread(target=produce, daemon=True)
    th.start()
    # the writer stuck on its first record, the producer waiting: 101 queued, or 100 when the writer took
    # its first input only after the producer had filled the queue (a late thread start, under load)
    until(lambda: rec.backlog >= 100 and sent[0] - rec.backlog == 1)
    s0 = sent[0]
    gate.release(3)                             # three inputs written: under the bound again, the producer
    until(lambda: sent[0] >= s0 + 3)            # refills (waiting for half the bound it would stay put)
    gate.release(10_000)
    th.join(30)
    assert rec.close() == 300 and rec.held_s > 0
    ks = []
    read(path, lambda ch, m: ks.append(json.loads(m.data)["k"]))
    assert ks == list(range(300))
