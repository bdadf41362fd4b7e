"""`swarm run --foxglove` and `swarm replay --foxglove` with real WebSocket clients (foxglove.sdk.v1):
the advertised channels, vehicle positions during a real run (emulator, agents, Zenoh hub, recorder),
the plan on the map, a stalled viewer that slows nobody (what it missed is measured), and a
recording served the same way."""
import json
import os
import socket
import subprocess
import sys

import pytest

from foxglove_viewer import Viewer
from scenario_files import toml
from swarmlink.record.reader import read

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCENARIO = toml("fox-live", uavs={1: (0, 0, 30), 2: (150, 150, 30), 3: (300, 0, 30), 4: (0, 300, 30),
                                  5: (300, 300, 30), 6: (150, 0, 30)},
                targets={1: ((60, 0, 30), 150.0), 2: ((60, 120, 30), 120.0), 3: ((150, 90, 30), 140.0),
                         4: ((250, 60, 30), 130.0), 5: ((300, 150, 30), 160.0), 6: ((100, 200, 30), 170.0),
                         7: ((40, 260, 30), 150.0), 8: ((260, 260, 30), 150.0), 9: ((200, 20, 30), 150.0)}) \
    + "\n[[obstacle]]\nmin = [90.0, 20.0, 0.0]\nmax = [120.0, 60.0, 80.0]\n"
LOCATIONS = ["/uav/1/location", "/uav/2/location", "/uav/3/location"]


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stalled_viewer(url):
    """A viewer whose socket takes 4 KiB and is never read again after subscribing: TCP pushes back at
    once, and the server's per-client queue is what fills."""
    from websockets.sync.client import connect
    host, port = url.rsplit("/", 1)[-1].split(":")
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect(("127.0.0.1", int(port)))
    v = Viewer.__new__(Viewer)
    v._cm = connect(url, sock=sock, subprotocols=["foxglove.sdk.v1"], open_timeout=10, max_queue=2, max_size=None)
    v.ws, v.channels, v.subs = v._cm.__enter__(), {}, {}
    return v


def fixes(v, got, topic):
    return [v.decoder(c)(p) for c, _, p in got if c["topic"] == topic]


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    """One `swarm run --foxglove`, a keen viewer and a stalled one connected while it flies."""
    d = tmp_path_factory.mktemp("fox-live")
    sc = d / "fox-live.toml"
    sc.write_text(SCENARIO)
    mcap, port = str(d / "run.mcap"), free_port()
    url = f"ws://localhost:{port}"
    out, err = open(d / "stdout", "w+"), open(d / "stderr", "w+")
    p = subprocess.Popen([sys.executable, "-m", "groundstation", "run", str(sc), "--json", "--speed", "10",
                          "--record", mcap, "--foxglove", "--foxglove-port", str(port)],
                         stdout=out, stderr=err, text=True, cwd=ROOT)
    res = {"url": url, "mcap": mcap}
    try:
        keen = Viewer.when_listening(url, alive=lambda: p.poll() is None)
        # the agents' links are recorded first (they start while the ground station plans): wait for the
        # ground station's own link to UAV 1 as well
        keen.pump(lambda got: all(keen.topic(t) for t in LOCATIONS + ["/plan/geojson", "/mavlink/uav1/rx"]),
                  timeout=120)
        stalled = stalled_viewer(url)
        stalled.pump(lambda got: all(stalled.topic(f"/uav/{u}/location") for u in range(1, 7)))
        everything = sorted(c["topic"] for c in stalled.channels.values())
        stalled.subscribe(*everything)          # every channel advertised so far, then never read
        res["stalled_topics"] = set(everything)
        keen.subscribe(*LOCATIONS, "/plan/geojson")
        res["early"] = keen.pump(lambda got: all(len(fixes(keen, got, t)) >= 3 for t in LOCATIONS)
                                 and any(c["topic"] == "/plan/geojson" for c, _, _ in got), timeout=120)
        res["channels"] = {c["topic"]: c for c in keen.channels.values()}
        late = []                               # the keen viewer keeps reading until the run ends
        try:
            while True:
                late += keen.pump(lambda got: len(got) >= 1, timeout=240)
        except Exception:                       # the server closed at the end of the run
            pass
        res["late"] = late
        res["announced"] = {c["topic"] for c in keen.channels.values()}    # every channel of the whole run
        keen.close()
        got = []                                # what the stalled viewer has, read only now
        try:
            while True:
                got += stalled.pump(lambda g: len(g) >= 1, timeout=30)
        except Exception:
            pass
        res["stalled"] = got
        stalled.close()
        p.wait(timeout=240)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    out.seek(0)
    err.seek(0)
    res["rc"], res["stdout"], res["stderr"] = p.returncode, out.read(), err.read()
    return res


def test_a_viewer_sees_the_run_live(live_run):
    r = live_run
    assert r["rc"] in (0, 1), r["stderr"][-2000:]
    assert r["url"] in r["stderr"]                              # the URL to open, printed
    ran = json.loads(r["stdout"].strip().splitlines()[-1])
    assert ran["targets_completed"] >= 1
    ch = r["channels"]
    assert ch["/uav/1/location"]["schemaName"] == "foxglove.LocationFix" and ch["/uav/1/location"]["encoding"] == \
        "protobuf"
    assert ch["/mavlink/uav1/rx"]["schemaName"] == "mavlink.Frame"
    assert ch["/plan/geojson"]["schemaName"] == "foxglove.GeoJSON"
    got = r["early"] + r["late"]
    viewer = Viewer.__new__(Viewer)
    for t in LOCATIONS:
        fx = [viewer.decoder(c)(p) for c, _, p in got if c["topic"] == t]
        assert len(fx) >= 3 and all(47.39 < f.latitude < 47.41 and 8.54 < f.longitude < 8.56 for f in fx)
        assert len({(f.latitude, f.longitude, f.altitude) for f in fx}) > 1          # it moves (or climbs)
    geo = [json.loads(viewer.decoder(c)(p).geojson) for c, _, p in got if c["topic"] == "/plan/geojson"]
    kinds = [f["properties"]["kind"] for f in geo[0]["features"]]
    assert kinds.count("target") == 9 and kinds.count("obstacle") == 1


def test_the_mission_transfers_stay_in_the_file_and_out_of_the_live_view(live_run):
    """The uploads open MISSION_COUNT / MISSION_ITEM_INT / ... channels per UAV and direction: recorded,
    never announced to viewers while the traffic is sampled (the default), unlike the rest of the traffic."""
    from swarmlink.record.live import MISSION_TRANSFER
    r = live_run
    assert r["rc"] in (0, 1), r["stderr"][-2000:]
    recorded = set()
    assert read(r["mcap"], lambda c, m: recorded.add(c.topic)).complete

    def transfer(t):
        return t.startswith("/uav/") and t.count("/") == 4 and t.rsplit("/", 1)[1] in MISSION_TRANSFER
    in_file = {t for t in recorded if transfer(t)}
    assert {f"/uav/{u}/mavlink_tx/{m}" for u in range(1, 7) for m in ("MISSION_COUNT", "MISSION_ITEM_INT")} <= in_file
    assert {f"/uav/{u}/mavlink/{m}" for u in range(1, 7) for m in ("MISSION_ACK",)} <= in_file
    announced = r["announced"]
    assert not {t for t in announced if transfer(t)}
    # the rest of the traffic is announced as before, the mission's progress with it
    assert {"/uav/1/mavlink/HEARTBEAT", "/uav/1/mavlink/GLOBAL_POSITION_INT", "/mavlink/uav1/rx"} <= announced
    assert {t for t in recorded if t.endswith("/MISSION_CURRENT")} <= announced
    assert len(announced) >= len(recorded) - len(in_file) - 5     # a channel opened in the last instants may miss


def test_a_stalled_viewer_slows_nobody_and_what_it_missed_is_measured(live_run):
    r = live_run
    assert r["rc"] in (0, 1), r["stderr"][-2000:]
    rec_counts, fix_times = {}, {t: [] for t in LOCATIONS}
    rec = read(r["mcap"], lambda c, m: (rec_counts.__setitem__(c.topic, rec_counts.get(c.topic, 0) + 1),
                                        c.topic in fix_times and fix_times[c.topic].append(m.log_time)))
    assert rec.complete and rec.error is None                  # the recording whole, whatever the viewers did
    # the keen viewer was served to the end while the other one did not read: its last position of each
    # UAV is one of the run's last (the server stops with the run; the very last may not leave)
    keen_last = {}
    for c, t, _ in r["late"]:
        keen_last[c["topic"]] = max(t, keen_last.get(c["topic"], 0))
    assert all(keen_last.get(t, 0) >= sorted(fix_times[t])[-20] for t in LOCATIONS), keen_last
    # the stalled one got a part only: the rest was held back or dropped for it (counted here)
    recorded = sum(n for t, n in rec_counts.items() if t in r["stalled_topics"])
    received = len(r["stalled"])
    print(f"\nstalled viewer: {received} of {recorded} messages on its {len(r['stalled_topics'])} channels "
          f"received, {recorded - received} not (held back by the live limits or dropped for it)")
    assert received < recorded


def test_a_recording_is_served_like_a_live_run(live_run, tmp_path):
    port = free_port()
    url = f"ws://localhost:{port}"
    err = open(tmp_path / "stderr", "w+")
    p = subprocess.Popen([sys.executable, "-m", "groundstation", "replay", live_run["mcap"], "--foxglove",
                          "--foxglove-port", str(port), "--speed", "20"], stdout=subprocess.DEVNULL, stderr=err,
                         cwd=ROOT)
    try:
        v = Viewer.when_listening(url, alive=lambda: p.poll() is None)
        try:
            v.pump(lambda got: all(v.topic(t) for t in ["/plan/geojson", "/plan/scene"]))
            v.subscribe("/plan/geojson")               # playing starts once someone subscribes
            v.pump(lambda got: v.topic("/uav/2/location"))
            v.subscribe("/uav/2/location")
            got = v.pump(lambda got: len(fixes(v, got, "/uav/2/location")) >= 5
                         and any(c["topic"] == "/plan/geojson" for c, _, _ in got))
        finally:
            v.close()
        assert all(47.39 < f.latitude < 47.41 for f in fixes(v, got, "/uav/2/location"))
        p.wait(timeout=240)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    err.seek(0)
    text = err.read()
    assert p.returncode == 0, text[-2000:]
    assert url in text and "served" in text


@pytest.mark.parametrize("argv, says", [
    (["run", "SCENARIO", "--foxglove", "--foxglove-port", "70000"], "--foxglove-port must be 0..65535"),
    (["run", "SCENARIO", "--foxglove-host", "0.0.0.0"], "need --foxglove"),
    (["replay", "FILE", "--foxglove-port", "9000"], "need --foxglove"),
    (["run", "SCENARIO", "--foxglove", "--foxglove-traffic", "-1"], "--foxglove-traffic must be >= 0"),
])
def test_bad_foxglove_flags_are_refused(tmp_path, argv, says):
    sc = tmp_path / "s.toml"
    sc.write_text(SCENARIO)
    f = tmp_path / "r.mcap"
    f.write_bytes(b"")
    argv = [str(sc) if a == "SCENARIO" else str(f) if a == "FILE" else a for a in argv]
    r = subprocess.run([sys.executable, "-m", "groundstation", *argv], capture_output=True, text=True, timeout=120,
                       cwd=ROOT)
    assert r.returncode == 2 and says in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_a_taken_port_is_a_clear_error(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text(SCENARIO)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "groundstation", "run", str(sc), "--foxglove", "--foxglove-port",
                            str(port), "--record", str(tmp_path / "x.mcap")], capture_output=True, text=True,
                           timeout=240, cwd=ROOT)
    assert r.returncode == 3 and f"cannot serve Foxglove on 127.0.0.1:{port}" in r.stderr, r.stderr[-2000:]
    assert "Traceback" not in r.stderr
