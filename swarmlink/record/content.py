"""What each input of the recorder becomes: which channels, which encodings, which times.

Channels (topic: message_encoding, schema) - every one opens in Foxglove and Lichtblick:
  /mavlink/<link>/<rx|tx>        protobuf, mavlink.Frame      raw frames as the link carried them (signatures
                                                              stripped); metadata link, direction, source=mavlink
  /uav/<id>/mavlink/<MSG>        json, mavlink.<MSG>          a frame received from UAV <id>, decoded; once per
                                                              frame when several links carry it (field _link:
                                                              the first); + _direction _sysid _compid _seq
  /uav/<id>/mavlink_tx/<MSG>     json, mavlink.<MSG>          frames sent to UAV <id> (the link's vehicle)
  /mavlink_tx/<link>/<MSG>       json, mavlink.<MSG>          sent on a link whose vehicle is not known yet
  /uav/<id>/location             protobuf, foxglove.LocationFix  from GLOBAL_POSITION_INT or location(); colour per UAV
  /uav/<id>/telemetry            json, swarm.Telemetry        altitude, speed, climb, heading, battery (plots),
                                                              <= 1 per vehicle s (its GLOBAL_POSITION_INT clock)
  /uav/<id>/scene                protobuf, foxglove.SceneUpdate  the vehicle in the 3D panel (<= 1 per vehicle s)
  /plan/geojson                  protobuf, foxglove.GeoJSON   the plan on the map, after every change
  /plan/scene                    protobuf, foxglove.SceneUpdate  the plan in 3D (frame `map`, ENU metres)
  /events/<kind>                 json, swarm.event.<kind>     see swarmlink.record.events
  /log                           protobuf, foxglove.Log       one line per event
  <zenoh key>                    json, swarm.bus              every sample of the tapped key space (JSON payloads);
                                 protobuf, swarm.BusBytes     other payloads, as `bytes payload = 1`
The plan picture is the whole plan (every target, route and obstacle: ~0.5 MB and ~0.1 s of Python
at 1000 targets), so it is redrawn at most once per PICTURE_NS of log time and at most PICTURE_RATE
bytes a log second (at 1000 targets once every ~2.5 s), as the view stands then (deterministic: log
times and sizes only): the first at once, one due with the next input past the gap, or at finish().
Every event is still its own record; without the bound a 1000-target run drew one per target_start
and target_done, the writer fell minutes behind and the recorder's back-pressure held the run loop.
Times: log_time = wall clock (receive or send time: the tlog export writes it); publish_time and the
`timestamp` fields of Foxglove messages = the mission clock (swarmlink.record.clock; 0 = mission
start); telemetry carries `mission_time` in seconds for plots against mission time.
"""
from __future__ import annotations

import json
import math
from typing import Any

from swarmlink.geo import geodetic_to_enu
from swarmlink.record import events as record_events
from swarmlink.record import foxglove as fg
from swarmlink.record import rawframe
from swarmlink.record.clock import MissionClock
from swarmlink.record.frames import GLOBAL_POSITION_INT, Decoder, JsonFields, mavlink, message_schema_record
from swarmlink.record.output import Output

SYS_STATUS = mavlink.MAVLINK_MSG_ID_SYS_STATUS
BUS_SCHEMA = {"title": "swarm.bus", "type": "object",
              "properties": {"type": {"type": "string"}, "v": {"type": "integer"}}}
BUS_BYTES = ("swarm.BusBytes", "protobuf", rawframe.descriptor_set("swarm", "BusBytes", "payload"))
TELEMETRY_SCHEMA = {"title": "swarm.Telemetry", "type": "object", "properties": {
    "mission_time": {"type": "number", "description": "s since mission start"},
    "altitude": {"type": "number", "description": "m above home (relative_alt)"},
    "altitude_amsl": {"type": "number", "description": "m above mean sea level"},
    "speed": {"type": "number", "description": "ground speed, m/s"},
    "climb": {"type": "number", "description": "m/s, up positive"},
    "heading": {"type": "number", "description": "deg, -1 unknown"},
    "battery": {"type": "number", "description": "remaining %, -1 unknown"}}}
_TELEMETRY = ('{"mission_time":%r,"altitude":%r,"altitude_amsl":%r,"speed":%r,"climb":%r,"heading":%r,'
              '"battery":%r}')
_RAW_SCHEMA = (rawframe.SCHEMA_NAME, "protobuf", rawframe.DESCRIPTOR_SET)
_RAW_JSON_SCHEMA = (rawframe.SCHEMA_NAME, "jsonschema", json.dumps(rawframe.JSON_SCHEMA).encode())
SLOW_MS = 1000               # telemetry and the vehicle in 3D: at most once per this much vehicle time
PICTURE_NS = 1_000_000_000   # the plan picture: at most once per this much log (wall) time, the latest state
PICTURE_RATE = 200_000       # bytes of plan picture per log s at most (a bigger plan is drawn less often)


def _dumps(d: Any) -> bytes:
    return json.dumps(d, separators=(",", ":"), allow_nan=False).encode()


def _js(name: str, schema: dict[str, Any]) -> tuple[str, str, bytes]:
    return name, "jsonschema", _dumps(schema)


_BUS_JS = _js("swarm.bus", BUS_SCHEMA)             # built once: a channel per vehicle and key uses them
_TELEMETRY_JS = _js("swarm.Telemetry", TELEMETRY_SCHEMA)


class Content:
    """The recorder's writer-thread side: turns inputs into records on `out` (not thread-safe)."""

    def __init__(self, out: Output, *, decode: bool = True, locations: bool = True, raw_encoding: str = "protobuf"):
        if raw_encoding not in ("protobuf", "json"):
            raise ValueError(f"raw_encoding must be 'protobuf' or 'json', got {raw_encoding!r}")
        self.out, self._decode, self._locations = out, decode, locations
        self._raw_enc = raw_encoding
        self._raw = rawframe.encode_protobuf if raw_encoding == "protobuf" else rawframe.encode_json
        self._raw_schema = _RAW_SCHEMA if raw_encoding == "protobuf" else _RAW_JSON_SCHEMA
        self._decoder = Decoder()
        self._json = JsonFields()
        self._fixes = fg.LocationFixes()
        self.clock = MissionClock()
        self.view: Any = None                       # swarmlink.record.view.SwarmView once the world is known
        self._seen: dict[tuple[int, int], dict[int, tuple[str, bytes]]] = {}
        self._link_uav: dict[str, int] = {}
        self._raw_cid: dict[tuple[str, str], int] = {}
        self._dec_cid: dict[Any, int] = {}
        self._last_fix: dict[int, int] = {}
        self._last_slow: dict[int, int] = {}
        self._battery: dict[int, int] = {}
        self._picture_due = False
        self._last_picture: int | None = None       # log time of the last plan picture
        self._last_t = 0                             # log time of the last input
        self._picture_gap = PICTURE_NS               # log ns until the next picture (longer for big ones)
        self.pictures = 0                            # plan pictures drawn (each a /plan/geojson and a /plan/scene)

    # -- MAVLink -------------------------------------------------------------------------------
    def mavlink(self, link: str, direction: str, raw: bytes, h: Any, msg: Any, t: int) -> None:
        if self._picture_due:
            self._picture_if_time(t)
        out = self.out
        pt = self.clock.mission_ns(t)
        cid = self._raw_cid.get((link, direction))
        if cid is None:
            cid = self._raw_cid[(link, direction)] = out.channel(
                f"/mavlink/{link}/{direction}", self._raw_enc, self._raw_schema,
                {"link": link, "direction": direction, "source": "mavlink"})
        out.add(cid, self._raw(raw), t, pt)
        if h is None:
            return
        gpi = h.msgid == GLOBAL_POSITION_INT
        if not (self._decode or (self._locations and (gpi or h.msgid == SYS_STATUS))):
            return                                  # the raw frame is all: no duplicate check to pay for
        rx = direction == "rx"
        if rx:
            if link not in self._link_uav and h.sysid != 255:
                self._link_uav[link] = h.sysid
            seen = self._seen.get((h.sysid, h.compid))
            if seen is None:
                seen = self._seen[(h.sysid, h.compid)] = {}
            prev = seen.get(h.seq)
            if prev is not None and prev[0] != link and prev[1] == raw:
                return                              # the same frame, carried by a second link
            seen[h.seq] = (link, raw)
        if msg is None:
            msg = self._decoder.decode(raw)
            if msg is None:
                return
        if self._decode:
            key = (h.sysid, h.msgid) if rx else None
            cid = self._dec_cid.get(key) if rx else None
            if cid is None:
                name = h.name
                if rx:
                    topic = f"/uav/{h.sysid}/mavlink/{name}"
                else:
                    uav = self._link_uav.get(link) or getattr(msg, "target_system", 0)
                    topic = f"/uav/{uav}/mavlink_tx/{name}" if uav else f"/mavlink_tx/{link}/{name}"
                cid = out.channel(topic, "json", lambda: message_schema_record(name))
                if rx:
                    self._dec_cid[key] = cid
            out.add(cid, self._json.encode(msg, link, direction, h.sysid, h.compid, h.seq), t, pt)
        if rx and self._locations:
            if gpi and self._last_fix.get(h.sysid) != msg.time_boot_ms:
                self._last_fix[h.sysid] = msg.time_boot_ms
                self._position(h.sysid, msg, t, pt)
            elif h.msgid == SYS_STATUS:
                self._battery[h.sysid] = msg.battery_remaining

    def _position(self, uav: int, msg: Any, t: int, pt: int) -> None:
        lat, lon, amsl = msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0
        self.location(uav, lat, lon, amsl, t, pt)
        last = self._last_slow.get(uav)
        if last is not None and 0 <= msg.time_boot_ms - last < SLOW_MS:
            return                          # telemetry and the 3D vehicle: once per vehicle second
        self._last_slow[uav] = msg.time_boot_ms
        vx, vy, vz = msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0
        vals = (pt / 1e9, msg.relative_alt / 1000.0, amsl, math.hypot(vx, vy), -vz,
                msg.hdg / 100.0 if msg.hdg != 65535 else -1.0, float(self._battery.get(uav, -1)))
        out = self.out
        cid = out.channel(f"/uav/{uav}/telemetry", "json", _TELEMETRY_JS)
        out.add(cid, (_TELEMETRY % vals).encode(), t, pt)
        v = self.view
        if v is not None:
            v.position(uav, *geodetic_to_enu(lat, lon, amsl, *v.world.origin))
            self.vehicle(uav, t, pt)

    def vehicle(self, uav: int, t: int, pt: int) -> None:
        data = self.view.vehicle_message(uav, pt) if self.view is not None else None
        if data is not None:
            self.out.add(self.out.channel(f"/uav/{uav}/scene", "protobuf", lambda: fg.schema(fg.SCENE_UPDATE)),
                         data, t, pt)

    def location(self, uav: int, lat: float, lon: float, alt: float, t: int, pt: int | None = None) -> None:
        pt = self.clock.mission_ns(t) if pt is None else pt
        cid = self.out.channel(f"/uav/{uav}/location", "protobuf", lambda: fg.schema(fg.LOCATION_FIX))
        self.out.add(cid, self._fixes.encode(uav, lat, lon, alt, pt), t, pt)

    # -- the bus, events, the plan -------------------------------------------------------------
    def zenoh(self, key: str, payload: bytes, t: int) -> None:
        if self._picture_due:
            self._picture_if_time(t)
        out = self.out
        if payload[:1] == b"{":
            out.add(out.channel(key, "json", _BUS_JS), payload, t, self.clock.mission_ns(t))
        else:
            out.add(out.channel(key, "protobuf", BUS_BYTES, {"source": "zenoh"}), rawframe.encode_protobuf(payload),
                    t, self.clock.mission_ns(t))

    def event(self, kind: str, ev: dict[str, Any], t: int) -> None:
        out = self.out
        self.clock.anchor(t, float(ev.get("time", 0.0)))
        pt = self.clock.mission_ns(t)
        out.add(out.channel(f"/events/{kind}", "json",
                            lambda: _js(f"swarm.event.{kind}", record_events.json_schema(kind))), _dumps(ev), t, pt)
        level, line = record_events.log_line(ev)
        name = f"uav{ev['uav']}" if "uav" in ev else "swarm"
        out.add(out.channel("/log", "protobuf", lambda: fg.schema(fg.LOG)), fg.log_message(level, line, name, pt),
                t, pt)
        if self.view is not None and self.view.event(ev):
            self._picture_due = True
            self._picture_if_time(t, pt)
            if kind == "link":
                self.vehicle(ev["uav"], t, pt)
        elif self._picture_due:
            self._picture_if_time(t, pt)

    def _picture_if_time(self, t: int, pt: int | None = None) -> None:
        self._last_t = max(self._last_t, t)
        if self._last_picture is None or t - self._last_picture >= self._picture_gap:
            self.plan_picture(t, self.clock.mission_ns(t) if pt is None else pt)

    def finish(self) -> None:
        """The last input was given: the plan picture still due is drawn (at the last input's time)."""
        if self._picture_due and self.view is not None:
            self.plan_picture(self._last_t, self.clock.mission_ns(self._last_t))

    def plan_picture(self, t: int, pt: int) -> None:
        self._picture_due, self._last_picture = False, t
        self.pictures += 1
        v, out = self.view, self.out
        geo, scene = v.geojson_message(), v.scene_message(pt)
        out.add(out.channel("/plan/geojson", "protobuf", lambda: fg.schema(fg.GEOJSON)), geo, t, pt)
        out.add(out.channel("/plan/scene", "protobuf", lambda: fg.schema(fg.SCENE_UPDATE)), scene, t, pt)
        self._picture_gap = max(PICTURE_NS, (len(geo) + len(scene)) * 1_000_000_000 // PICTURE_RATE)

    def run_info(self, scenario_toml: str | None, rate: Any, world: Any = None) -> None:
        """The world for the plan picture (given, or from the scenario's text) and the clock's rate (`--speed`)."""
        try:
            self.clock.set_rate(float(rate) if rate is not None else None)
        except (TypeError, ValueError):
            pass
        if (world is not None or scenario_toml) and self.view is None:
            from swarmlink.record.view import SwarmView, World
            try:
                self.view = SwarmView(world if world is not None else World.from_toml(scenario_toml))
            except ValueError:
                self.view = None
