"""Foxglove's decoding rules applied to our schemas: the checker refuses what Foxglove refuses, the raw
MAVLink frame schema, every decoded-message and event schema, LocationFix bytes and the 3D vehicle template
equal to the SDK's messages."""
import base64
import json
import random

import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

import foxglove_rules as rules
from swarmlink.record import events as record_events
from swarmlink.record import foxglove as fg
from swarmlink.record import rawframe
from swarmlink.record.frames import mavlink, message_schema


class S:      # an mcap Schema record, as the checker sees one
    def __init__(self, name, encoding, data):
        self.name, self.encoding = name, encoding
        self.data = data if isinstance(data, bytes) else json.dumps(data).encode()


def opens(encoding, schema):
    try:
        rules.parse_channel(encoding, schema)
        return True
    except rules.ChannelError:
        return False


def test_the_checker_refuses_what_foxglove_refuses():
    ok = {"type": "object", "properties": {"a": {"type": "number"},
                                           "b": {"type": "string", "contentEncoding": "base64"},
                                           "c": {"type": "array", "items": {"type": "integer"}},
                                           "d": {"type": "object", "properties": {}},
                                           "e": {"oneOf": [{"const": 1, "title": "X"}, {"const": 2, "title": "Y"}]}}}
    assert opens("json", S("x", "jsonschema", ok))
    for bad_prop in ({"enum": ["rx", "tx"]}, {"const": "plan"}, {"type": ["number", "null"]},
                     {"anyOf": [{"type": "integer"}, {"type": "null"}]}, {"type": "null"}, {"type": "object"},
                     {"type": "array"}, {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
                     {"type": "string", "contentEncoding": "hex"}, {"oneOf": [{"const": "a"}]}):
        assert not opens("json", S("x", "jsonschema", {"type": "object", "properties": {"p": bad_prop}})), bad_prop
    assert not opens("json", None) and not opens("json", S("x", "protobuf", b""))
    assert not opens("mavlink", None) and not opens("application/octet-stream", None)
    assert not opens("protobuf", S("nope.Frame", "protobuf", rawframe.DESCRIPTOR_SET))
    assert not opens("protobuf", S("mavlink.Frame", "protobuf", b"\xff\xff"))
    dec = rules.parse_channel("json", S("x", "jsonschema", ok))
    with pytest.raises(rules.ChannelError):
        dec(b'{"b": "not base64!"}')
    assert dec(b'{"b": "AAE="}')["b"] == b"\x00\x01"


def test_the_recordings_of_the_older_form_fail_the_checker():
    rep = rules.check("tests/fixtures/old-format-synth.mcap")
    assert any(t.startswith("/mavlink/") for t in rep.failures) and "/mavlink_json/HEARTBEAT" in rep.failures
    assert any(t.startswith("/events/") for t in rep.failures)


def test_mavlink_frame_schema_is_one_bytes_field_as_protobuf_reads_it():
    fds = descriptor_pb2.FileDescriptorSet.FromString(rawframe.DESCRIPTOR_SET)
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    d = pool.FindMessageTypeByName("mavlink.Frame")
    assert [(f.name, f.number, f.type) for f in d.fields] == [("frame", 1, d.fields[0].TYPE_BYTES)]
    cls = message_factory.GetMessageClass(d)
    rnd = random.Random(3)
    for n in (0, 1, 12, 127, 128, 280, 511, 512, 4000):
        raw = bytes(rnd.randrange(256) for _ in range(n))
        assert rawframe.encode_protobuf(raw) == cls(frame=raw).SerializeToString()
        assert rawframe.payload("protobuf", rawframe.encode_protobuf(raw)) == raw
        js = rawframe.encode_json(raw)
        assert json.loads(js) == {"frame": base64.b64encode(raw).decode()}
        assert rawframe.payload("json", js) == raw
    dec = rules.parse_channel("json", S("mavlink.Frame", "jsonschema", rawframe.JSON_SCHEMA))
    assert dec(rawframe.encode_json(b"\xfd\x01"))["frame"] == b"\xfd\x01"


def test_a_message_may_hold_several_whole_frames():
    mav = mavlink.MAVLink(None, 3, 1)
    fr = [mav.heartbeat_encode(2, 3, 4, 5, 6).pack(mav), mav.attitude_encode(1, 0.1, 0.2, 0.3, 0, 0, 0).pack(mav),
          mavlink.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3).pack(mavlink.MAVLink(None, 4, 1), force_mavlink1=True)]

    class Ch:
        message_encoding, metadata = "protobuf", {"source": "mavlink", "direction": "rx"}
    assert rawframe.frames_of(Ch, rawframe.encode_protobuf(b"".join(fr))) == fr
    assert rawframe.split(fr[0] + b"\x00\x01") == [fr[0], b"\x00\x01"]      # what is not a frame is kept


def test_schemas_of_every_mavlink_message_and_every_event_open():
    names = sorted({c.msgname for c in mavlink.mavlink_map.values()})
    assert len(names) > 200
    for n in names:
        rules.parse_channel("json", S(f"mavlink.{n}", "jsonschema", message_schema(n)))
    for kind in record_events.EVENTS:
        rules.parse_channel("json", S(f"swarm.event.{kind}", "jsonschema", record_events.json_schema(kind)))


def test_location_fix_bytes_equal_the_sdks():
    fm = fg.messages()
    enc = fg.LocationFixes()
    rnd = random.Random(5)
    for _ in range(500):
        lat, lon = rnd.choice([0.0, rnd.uniform(-90, 90)]), rnd.uniform(-180, 180)
        alt = rnd.choice([0.0, -0.0, rnd.uniform(-10, 900)])
        t, u = rnd.choice([0, rnd.randrange(0, 2 ** 32 * 10 ** 9)]), rnd.randint(1, 300)
        r, g, b, a = fg.rgba(u)
        ref = fm.LocationFix(timestamp=fg.timestamp(t), frame_id=f"uav{u}", latitude=lat, longitude=lon, altitude=alt,
                             color=fm.Color(r=r, g=g, b=b, a=a)).encode()
        assert enc.encode(u, lat, lon, alt, t) == ref
        assert fg.read_location("protobuf", ref) == (lat, lon, alt)


def test_the_vehicle_template_decodes_as_the_sdks_message():
    from swarmlink.record.view import SwarmView, World, vehicle_scene
    dec = rules.parse_channel("protobuf", S(*fg.schema(fg.SCENE_UPDATE)))
    v = SwarmView(World((47.0, 8.0, 400.0), {1: (0.0, 0.0, 30.0)}))
    rnd = random.Random(9)
    for uav in (1, 7, 200):
        for lost in (False, True):
            (v.lost.add if lost else v.lost.discard)(uav)
            for _ in range(20):
                p = (rnd.uniform(-5e3, 5e3), rnd.uniform(-5e3, 5e3), rnd.uniform(1, 300))
                v.position(uav, *p)
                want = vehicle_scene(uav, (*p, p[0], p[1], p[2] + 5), lost).encode()
                assert dec(v.vehicle_message(uav, 0)) == dec(want)
    v.position(1, 0.0, 0.0, 0.0)
    c = dec(v.vehicle_message(1, 0)).entities[0].cubes[0].pose.position
    assert (c.x, c.y, c.z) == (0.0, 0.0, 0.0)
