"""Recordings open in Foxglove and Lichtblick: every channel of a recording, the raw-frame forms, the
official schemas, the swarm on the map and in 3D, the mission clock, recordings of the older form and
how often the plan picture is drawn (the schemas alone: test_record_foxglove_schemas.py)."""
import json

import pytest

import foxglove_rules as rules
from record_synth import T0_NS, SynthSpec, raw_frames, synth_run
from swarmlink.record import foxglove as fg
from swarmlink.record.frames import mavlink
from swarmlink.record.reader import read
from swarmlink.record.recorder import Recorder


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("fg") / "synth.mcap")
    return path, synth_run(path, SynthSpec(vehicles=3, targets=6, seed=2))


def messages_of(path):
    out = []
    rec = read(path, lambda ch, m: out.append((ch, m)))
    return rec, out


def decode(rec, ch, data):
    return rules.parse_channel(ch.message_encoding, rec.schemas.get(ch.schema_id) if ch.schema_id else None)(data)


def test_every_channel_of_a_recording_opens(synth):
    path, res = synth
    rep = rules.check(path, per_channel=10_000)
    assert not rep.failures, rep.summary()
    assert rep.channels > 20 and not rep.empty
    rec, _ = messages_of(path)
    assert rec.messages == res.expected["messages_recorded"]


def test_foxglove_schema_names_and_bytes_are_the_sdks(synth):
    path, _ = synth
    rec, _ = messages_of(path)
    fox = {s.name: s for s in rec.schemas.values() if s.name.startswith("foxglove.")}
    assert set(fox) == {fg.LOCATION_FIX, fg.LOG, fg.GEOJSON, fg.SCENE_UPDATE}
    for name, s in fox.items():
        assert (s.name, s.encoding, s.data) == fg.schema(name)


def test_a_location_fix_per_uav_each_in_its_colour(synth):
    path, _ = synth
    rec, msgs = messages_of(path)
    colours = {}
    for ch, m in msgs:
        if ch.topic.endswith("/location"):
            v = decode(rec, ch, m.data)
            assert v.frame_id == f"uav{ch.topic.split('/')[2]}" and 47.39 < v.latitude < 47.41
            colours[ch.topic] = (v.color.r, v.color.g, v.color.b)
    assert sorted(colours) == ["/uav/1/location", "/uav/2/location", "/uav/3/location"]
    assert len(set(colours.values())) == 3


def last_geojson(rec, msgs):
    g = [json.loads(decode(rec, ch, m.data).geojson) for ch, m in msgs if ch.topic == "/plan/geojson"]
    assert g
    return g


def test_the_plan_on_the_map_follows_the_handover(synth):
    path, _ = synth
    rec, msgs = messages_of(path)
    plan = rec.plan()
    gs = last_geojson(rec, msgs)
    first = gs[0]
    routes = {f["properties"]["uav"]: f["properties"]["targets"] for f in first["features"]
              if f["properties"]["kind"] == "route"}
    assert routes == {r["uav"]: r["targets"] for r in plan["routes"]}
    route1 = next(f for f in first["features"]
                  if f["properties"].get("uav") == 1 and f["properties"]["kind"] == "route")
    assert route1["geometry"]["type"] == "LineString" and len(route1["geometry"]["coordinates"]) == len(routes[1]) + 1
    targets = {f["properties"]["target"]: f for f in first["features"] if f["properties"]["kind"] == "target"}
    assert len(targets) == 6 and all(f["properties"]["deadline"] > 0 for f in targets.values())
    assert all("deadline" in f["properties"]["name"] for f in targets.values())
    handed = routes[1][-1]                      # the synthetic run hands UAV 1's last target to UAV 2
    last = gs[-1]
    now = {f["properties"]["uav"]: f["properties"]["targets"] for f in last["features"]
           if f["properties"]["kind"] == "route"}
    assert handed not in now[1] and handed in now[2]
    states = {f["properties"]["target"]: f["properties"]["state"] for f in last["features"]
              if f["properties"]["kind"] == "target"}
    assert set(states.values()) <= {"done", "late"} and "late" in states.values()


def test_the_plan_in_3d_and_the_vehicles(synth):
    path, _ = synth
    rec, msgs = messages_of(path)
    scenes = [decode(rec, ch, m.data) for ch, m in msgs if ch.topic == "/plan/scene"]
    ents = {e.id: e for e in scenes[-1].entities}
    assert set(ents) == {"obstacles", "routes", "targets"} and all(e.frame_id == "map" for e in ents.values())
    assert len(ents["routes"].lines) == 3 and len(ents["targets"].spheres) == 6
    done = {(s.color.r, s.color.g, s.color.b) for s in ents["targets"].spheres}
    assert len(done) == 2                        # done and late: coloured by state
    veh = [decode(rec, ch, m.data) for ch, m in msgs if ch.topic == "/uav/2/scene"]
    assert len(veh) > 5 and veh[-1].entities[0].id == "uav2" and veh[-1].entities[0].cubes[0].pose.position.z == 30


def test_obstacles_from_the_scenario_are_drawn(tmp_path):
    rec = Recorder(tmp_path / "o.mcap", threaded=False)
    toml = ('[mission]\nname = "o"\norigin = { lat = 47.0, lon = 8.0, alt = 400.0 }\n'
            '[[uav]]\nid = 1\nstart = [0.0, 0.0, 30.0]\n'
            '[[target]]\nid = 1\nposition = [100.0, 0.0, 30.0]\ndeadline = 50.0\n'
            '[[obstacle]]\nmin = [40.0, -10.0, 0.0]\nmax = [60.0, 10.0, 80.0]\n')
    rec.write_run_info(scenario="o", vehicles=1, targets=1, scenario_toml=toml,
                       plan={"routes": [{"uav": 1, "targets": [1]}]})
    rec.plan([{"uav": 1, "targets": [1], "path": [[0, 0, 30], [50, 20, 30], [100, 0, 30]]}], time=3.0, reason="test")
    rec.close()
    r, msgs = messages_of(str(tmp_path / "o.mcap"))
    gs = last_geojson(r, msgs)
    obs = [f for f in gs[0]["features"] if f["properties"]["kind"] == "obstacle"]
    assert len(obs) == 1 and obs[0]["geometry"]["type"] == "Polygon" and len(obs[0]["geometry"]["coordinates"][0]) == 5
    route = next(f for f in gs[-1]["features"] if f["properties"]["kind"] == "route")
    assert len(route["geometry"]["coordinates"]) == 3          # the re-plan's path, waypoints and all
    scene = [decode(r, ch, m.data) for ch, m in msgs if ch.topic == "/plan/scene"][-1]
    box = next(e for e in scene.entities if e.id == "obstacles").cubes[0]
    assert (box.size.x, box.size.y, box.size.z) == (20, 20, 80) and box.pose.position.z == 40
    ev = [json.loads(m.data) for ch, m in msgs if ch.topic == "/events/replan"]
    assert ev[0]["reason"] == "test" and ev[0]["routes"][0]["targets"] == [1]
    assert not rules.check(str(tmp_path / "o.mcap")).failures


def test_mission_clock_in_publish_time_and_timestamps(synth):
    path, _ = synth
    rec, msgs = messages_of(path)
    # the synthetic run's wall clock is T0 + mission time: once anchored, publish_time = log_time - T0
    late = [(ch, m) for ch, m in msgs if m.log_time > T0_NS + 20 * 10 ** 9]
    assert late and all(abs((m.log_time - T0_NS) - m.publish_time) < 2 * 10 ** 9 for _, m in late)
    fix = next(decode(rec, ch, m.data) for ch, m in late if ch.topic.endswith("/location"))
    assert 20 <= fix.timestamp.seconds < 200           # mission seconds, not the wall clock's 1.7e9
    tele = [json.loads(m.data) for ch, m in late if ch.topic == "/uav/1/telemetry"]
    assert tele and abs(tele[0]["mission_time"] - (late[0][1].log_time - T0_NS) / 1e9) < 2.5
    assert all(m.log_time >= T0_NS for _, m in msgs)     # log_time stays the wall clock


def test_one_decoded_copy_of_a_frame_heard_on_two_links_and_one_in_the_tlog(tmp_path):
    from swarmlink.record.tlog import export_tlog
    path = str(tmp_path / "two.mcap")
    rec = Recorder(path, threaded=False)
    mav, gcs = mavlink.MAVLink(None, 1, 1), mavlink.MAVLink(None, 255, 190)
    for k in range(300):                             # past a sequence wrap: new frames are not duplicates
        f = mav.heartbeat_encode(2, 3, 4, k % 7, 5).pack(mav)
        rec.mavlink("uav1", "rx", f, time_ns=T0_NS + k * 10 ** 7)
        rec.mavlink("agent1", "rx", f, time_ns=T0_NS + k * 10 ** 7 + 1000)
        if k % 10 == 0:
            rec.mavlink("uav1", "tx", gcs.heartbeat_encode(6, 8, 0, 0, 0).pack(gcs), time_ns=T0_NS + k * 10 ** 7 + 2)
    rec.close()
    _, msgs = messages_of(path)
    decoded = [json.loads(m.data) for ch, m in msgs if ch.topic == "/uav/1/mavlink/HEARTBEAT"]
    assert len(decoded) == 300 and {d["_link"] for d in decoded} == {"uav1"}
    assert sum(1 for ch, _ in msgs if ch.topic == "/uav/1/mavlink_tx/HEARTBEAT") == 30
    n, _ = export_tlog(path, str(tmp_path / "one.tlog"))
    assert n == 300 + 30
    n, _ = export_tlog(path, str(tmp_path / "all.tlog"), one_copy=False)
    assert n == 600 + 30
    n, _ = export_tlog(path, str(tmp_path / "agent.tlog"), links={"agent1"})
    assert n == 300


def test_raw_frames_as_json_are_the_other_form_of_the_contract(tmp_path):
    path = str(tmp_path / "j.mcap")
    mav = mavlink.MAVLink(None, 2, 1)
    frames = [mav.heartbeat_encode(2, 3, 4, 5, 6).pack(mav) for _ in range(5)]
    rec = Recorder(path, raw_encoding="json", threaded=False)
    for k, f in enumerate(frames):
        rec.mavlink("uav2", "rx", f, time_ns=T0_NS + k)
    rec.close()
    r, _ = messages_of(path)
    ch = next(c for c in r.channels.values() if c.topic == "/mavlink/uav2/rx")
    assert ch.message_encoding == "json" and r.schemas[ch.schema_id].name == "mavlink.Frame"
    assert [f for _, _, f in raw_frames(path)] == frames
    assert not rules.check(path).failures
    with pytest.raises(ValueError):
        Recorder(None, raw_encoding="cbor")


OLD = "tests/fixtures/old-format-synth.mcap"


def test_old_format_recordings_still_replay(tmp_path, capsys):
    from groundstation import replay
    from groundstation.cli import main
    from swarmlink.record.tlog import export_tlog
    rp = replay.load(OLD, tracks=True)
    got = replay.run_json(rp, OLD)
    pvf = got["planned_vs_flown"]                 # from the recorded plan: its events carry no planned_end
    assert [r["target"] for r in pvf["targets"]] == [1, 2, 3] and pvf["max_relative_error"] >= 0.0
    assert {k: v for k, v in got.items() if k not in ("mcap", "planned_vs_flown")} == {
        "scenario": "synth", "vehicles": 2, "targets": 3, "targets_completed": 3, "late_targets": 0,
        "collaboration_requests": 1, "collaborations_granted": 1, "sim_time_s": 82.983, "wall_time_s": 74.685,
        "messages_recorded": 1352}
    assert rp.links[("uav1", "rx")].frames > 50 and len(rp.tracks[1]) > 50
    n, _ = export_tlog(OLD, str(tmp_path / "old.tlog"))
    assert n == len(raw_frames(OLD)) > 100
    assert main(["replay", OLD, "--check"]) == 0
    assert main(["replay", OLD, "--plot", str(tmp_path / "old.png")]) == 0


def test_replayed_inputs_make_a_recording_that_opens(tmp_path):
    """The old form fed back through today's recorder: every channel opens (what --foxglove serves)."""
    from groundstation.replay import recorded_inputs
    rec, items = recorded_inputs(OLD)
    out = Recorder(tmp_path / "new.mcap", threaded=False, clock_ns=lambda: items[0][-1])
    run = rec.run_info()
    out.write_run_info(scenario="synth", vehicles=run["vehicles"], targets=run["targets"],
                       scenario_toml=rec.metadata["scenario"]["toml"])
    for it in items:
        if it[0] != "event":
            getattr(out, it[0])(*it[1:-1], time_ns=it[-1])
        else:
            out.event(it[1], time_ns=it[-1], **it[2])
    out.close()
    rep = rules.check(str(tmp_path / "new.mcap"))
    assert not rep.failures, rep.summary()
    assert {"/uav/1/location", "/uav/2/location", "/plan/geojson", "/plan/scene"} <= set(rep.decoded)


def test_bus_payloads_that_are_not_json_open_as_bytes(tmp_path):
    path = str(tmp_path / "b.mcap")
    rec = Recorder(path, threaded=False)
    rec.zenoh("swarm/x/blob", b"\x00\x01binary", time_ns=T0_NS)
    rec.close()
    r, msgs = messages_of(path)
    assert not rules.check(path).failures
    assert decode(r, msgs[0][0], msgs[0][1].data).payload == b"\x00\x01binary"


def test_a_recorder_without_a_file_feeds_its_sinks():
    got = []

    class Sink:
        def channel(self, cid, topic, enc, schema, md):
            got.append(("ch", topic, enc, schema[0] if schema else None))

        def message(self, cid, data, t, pt):
            got.append(("m", cid, t))
    rec = Recorder(None, threaded=False)
    rec.location(1, 47.0, 8.0, 500.0, time_ns=5)
    rec.add_sink(Sink())                         # late: told the channels so far first
    rec.location(1, 47.0, 8.1, 500.0, time_ns=6)
    assert rec.close() == 2 and rec.path == ""
    assert got[0] == ("ch", "/uav/1/location", "protobuf", "foxglove.LocationFix")
    assert got[1][0] == "m" and len(got) == 2


def walk(obj):
    """Every (key, value) pair of a nested layout."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield k, v
            yield from walk(v)
    elif isinstance(obj, list):
        for x in obj:
            yield from walk(x)


def test_the_layout_is_the_generators_and_names_topics_a_recording_has(synth):
    from swarmlink.record.content import TELEMETRY_SCHEMA
    from swarmlink.record.layout import layout
    with open("docs/foxglove/swarm-layout.json") as f:
        assert json.load(f) == json.loads(layout(5))
    lay = json.loads(layout(3))
    kinds = [v for k, v in walk(lay) if k == "panelType"]
    assert sorted(kinds) == ["Log", "Map", "Plot", "Plot", "Plot", "ThreeDee"]
    strings = [v for _, v in walk(lay) if isinstance(v, str) and v.startswith("/")] + \
        [k for k, _ in walk(lay) if k.startswith("/")]
    wanted = {s.split(".")[0] for s in strings}
    path, _ = synth
    rec, _ = messages_of(path)
    have = {c.topic for c in rec.channels.values()}
    expected = {"/uav/3/location", "/uav/3/scene", "/uav/3/telemetry", "/plan/scene", "/log"}
    assert expected <= wanted <= have, wanted - have
    fields = {s.split(".", 1)[1] for s in strings if s.startswith("/uav/1/telemetry.")}
    assert fields == {"altitude", "speed", "battery"} and fields <= set(TELEMETRY_SCHEMA["properties"])


def _world_toml(n_targets):
    head = ('[mission]\nname = "p"\norigin = { lat = 47.0, lon = 8.0, alt = 400.0 }\n'
            '[[uav]]\nid = 1\nstart = [0.0, 0.0, 30.0]\n')
    return head + "".join(f'[[target]]\nid = {i}\nposition = [{10.0 * i}, {5.0 * (i % 40)}, 30.0]\n'
                          f'deadline = 900.0\n' for i in range(1, n_targets + 1))


def _pictures(path):
    rec, msgs = messages_of(path)
    geo = [(m.log_time, json.loads(decode(rec, ch, m.data).geojson)) for ch, m in msgs if ch.topic == "/plan/geojson"]
    scenes = [m.log_time for ch, m in msgs if ch.topic == "/plan/scene"]
    assert [t for t, _ in geo] == scenes
    return geo, msgs


def test_the_plan_picture_is_bounded_per_log_second_and_the_last_state_is_drawn(tmp_path):
    """A target_start or target_done redraws the whole plan (~0.5 MB at 1000 targets): one per event made
    the writer fall minutes behind on a 1000-target run, and its back-pressure held the run loop."""
    from swarmlink.record.content import PICTURE_NS
    path = str(tmp_path / "p.mcap")
    rec = Recorder(path, threaded=False, clock_ns=lambda: T0_NS)
    rec.write_run_info(scenario="p", vehicles=1, targets=3, scenario_toml=_world_toml(3),
                       plan={"routes": [{"uav": 1, "targets": [1, 2, 3]}]})
    ms = 1_000_000
    for i, tid in enumerate((1, 2, 3)):                 # six events within the first 0.6 s
        rec.event("target_start", time_ns=T0_NS + (200 * i + 100) * ms, time=i, uav=1, target=tid)
        rec.event("target_done", time_ns=T0_NS + (200 * i + 200) * ms, time=i + 0.5, uav=1, target=tid,
                  deadline=900.0, late=tid == 2)
    rec.zenoh("swarm/x", b'{"type":"x"}', time_ns=T0_NS + 1500 * ms)     # past the gap: the due picture
    rec.event("link", time_ns=T0_NS + 1600 * ms, time=2.0, uav=1, state="lost")    # 0.1 s later: not yet
    rec.close()                                           # the one still due, at the last input's time
    geo, msgs = _pictures(path)
    assert [t - T0_NS for t, _ in geo] == [0, 1500 * ms, 1600 * ms] and 1500 * ms >= PICTURE_NS
    state = [{f["properties"]["target"]: f["properties"]["state"] for f in g["features"]
              if f["properties"]["kind"] == "target"} for _, g in geo]
    assert state[0] == {1: "pending", 2: "pending", 3: "pending"}
    assert state[1] == {1: "done", 2: "late", 3: "done"} == state[2]
    kinds = [ch.topic for ch, _ in msgs if ch.topic.startswith("/events/target")]
    assert len(kinds) == 6                                # every event is still its own record


def test_a_big_plan_picture_is_drawn_less_often(tmp_path):
    from swarmlink.record.content import PICTURE_NS, PICTURE_RATE
    path = str(tmp_path / "b.mcap")
    rec = Recorder(path, threaded=False, clock_ns=lambda: T0_NS)
    n = 600
    rec.write_run_info(scenario="b", vehicles=1, targets=n, scenario_toml=_world_toml(n),
                       plan={"routes": [{"uav": 1, "targets": list(range(1, n + 1))}]})
    for i in range(1, 41):                               # an event every 0.25 s for 10 s
        rec.event("target_start", time_ns=T0_NS + i * 250_000_000, time=float(i), uav=1, target=i)
    rec.close()
    r, msgs = messages_of(path)
    pics = [(m.log_time, len(m.data)) for ch, m in msgs if ch.topic in ("/plan/geojson", "/plan/scene")]
    times = sorted({t for t, _ in pics})
    size = {t: sum(s for u, s in pics if u == t) for t in times}
    gaps = [(b - a, size[a]) for a, b in zip(times, times[1:])]
    assert gaps and all(gap >= max(PICTURE_NS, s * 1_000_000_000 // PICTURE_RATE) for gap, s in gaps)
    assert any(gap > PICTURE_NS for gap, _ in gaps)      # the size, not the second, set the gap here
    assert len(times) < 10
