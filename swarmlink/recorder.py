"""Recorder: every MAVLink frame, every bus sample and every run event into one MCAP file.

Why MCAP: Foxglove and the mcap tools open it as is; chunks with CRCs make a crash recoverable.
Crash safety: small chunks (64 KiB) and a background flush every `flush_interval` seconds close the
chunk in progress and push it to the OS, so a SIGKILL loses at most the last interval; the reader
(`record_reader.read`) recovers a file without footer up to its last complete chunk.

Channels (topic -> message_encoding, schema):
  /mavlink/<link>/<rx|tx>     mavlink, schema id 0       raw frames (signatures stripped); channel
                                                         metadata: link, direction; log_time = receive time
  /mavlink_json/<MSGNAME>     json, mavlink.<MSGNAME>    decoded fields + _link _direction _sysid _compid _seq
  <zenoh key>                 json, swarm.bus            every sample of the tapped key space
  /uav/<id>/location          json, foxglove.LocationFix from GLOBAL_POSITION_INT (rx) or location()
  /events/<kind>              json, swarm.event.<kind>   see record_events.EVENTS
  /log                        json, foxglove.Log         one line per event
Metadata records: "run" (scenario, vehicles, targets, seed, versions, ...), "scenario" (toml), "plan" (json).
Thread-safe: one lock around the writer; call from any thread (Zenoh callbacks included).
"""
from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any, Callable

from mcap.writer import CompressionType, Writer

from swarmlink import record_events
from swarmlink.record_mavlink import GLOBAL_POSITION_INT, Decoder, frame_header, message_fields, \
    message_schema, strip_signature
from swarmlink.record_summary import RunTally

LIBRARY = "swarm-bridge recorder"
_COMPRESSION = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD}
BUS_SCHEMA = {"title": "swarm.bus", "type": "object",
              "properties": {"type": {"type": "string"}, "v": {"type": "integer"}}}


def versions() -> dict[str, str]:
    """Versions of this project and of the libraries that shape the bytes in a recording."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for dist in ("swarm-bridge", "pymavlink", "eclipse-zenoh", "mcap"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = "unknown"
    return out


def _dumps(d: Any) -> bytes:
    return json.dumps(d, separators=(",", ":"), allow_nan=False).encode()


class Recorder:
    def __init__(self, path: str | Path, *, chunk_size: int = 64 * 1024, flush_interval: float = 0.5,
                 compression: str = "lz4", decode: bool = True, locations: bool = True,
                 clock_ns: Callable[[], int] = time.time_ns):
        self.path = str(path)
        Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._w = Writer(self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression])
        self._w.start(profile="", library=LIBRARY)
        self._lock = threading.RLock()
        self._clock = clock_ns
        self._decode, self._locations = decode, locations
        self._decoder = Decoder()
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._seq: dict[int, int] = {}
        self._last_fix: dict[int, int] = {}
        self.messages = 0               # message records written so far
        self.signatures_stripped = 0
        self.frames_refused = 0         # SETUP_SIGNING and unsealable signed frames, never logged
        self.tally = RunTally()
        self._closed = False
        self._dirty = False
        self._stop = threading.Event()
        self._flusher: threading.Thread | None = None
        if flush_interval > 0:
            self._flusher = threading.Thread(target=self._flush_loop, args=(flush_interval,),
                                             name="recorder-flush", daemon=True)
            self._flusher.start()

    # -- low level -----------------------------------------------------------------------------
    def _schema(self, name: str, schema: dict[str, Any]) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._schemas[name] = self._w.register_schema(name, "jsonschema", _dumps(schema))
        return sid

    def _channel(self, topic: str, encoding: str, schema_id: int, metadata: dict[str, str] | None = None) -> int:
        cid = self._channels.get((topic, encoding))
        if cid is None:
            cid = self._w.register_channel(topic, encoding, schema_id, metadata or {})
            self._channels[(topic, encoding)] = cid
        return cid

    def _add(self, cid: int, data: bytes, t: int) -> None:
        seq = self._seq.get(cid, 0)
        self._seq[cid] = seq + 1
        self._w.add_message(cid, log_time=t, data=data, publish_time=t, sequence=seq)
        self.messages += 1
        self._dirty = True

    def _json_channel(self, topic: str, schema_name: str, schema: dict[str, Any] | Callable[[], dict]) -> int:
        cid = self._channels.get((topic, "json"))
        if cid is None:
            sid = self._schemas.get(schema_name)
            if sid is None:
                sid = self._schema(schema_name, schema() if callable(schema) else schema)
            cid = self._channel(topic, "json", sid)
        return cid

    def _flush_loop(self, interval: float) -> None:
        while not self._stop.wait(interval):
            self.flush()

    def flush(self) -> None:
        """Close the chunk in progress and hand it to the OS (what makes a SIGKILL survivable)."""
        with self._lock:
            if self._closed or not self._dirty:
                return
            self._w.flush()
            self._dirty = False

    # -- what callers record -------------------------------------------------------------------
    def mavlink(self, link: str, direction: str, frame: Any, time_ns: int | None = None) -> bool:
        """One MAVLink frame (bytes, or a pymavlink message) seen on `link` going `direction` (rx|tx).

        Returns False when the frame must not be logged (SETUP_SIGNING, or signed and unknown)."""
        if direction not in ("rx", "tx"):
            raise ValueError(f"direction must be 'rx' or 'tx', got {direction!r}")
        msg = None
        if not isinstance(frame, (bytes, bytearray, memoryview)):
            msg, frame = frame, frame.get_msgbuf()
        t = self._clock() if time_ns is None else time_ns
        raw = strip_signature(frame)
        with self._lock:
            if self._closed:
                return False
            if raw is None:
                self.frames_refused += 1
                return False
            if len(raw) != len(frame):
                self.signatures_stripped += 1
            cid = self._channel(f"/mavlink/{link}/{direction}", "mavlink", 0,
                                {"link": link, "direction": direction, "source": "mavlink"})
            self._add(cid, raw, t)
        h = frame_header(raw)
        if h is None or not (self._decode or (self._locations and h.msgid == GLOBAL_POSITION_INT)):
            return True
        if msg is None or getattr(msg, "_header", None) is None:
            msg = self._decoder.decode(raw)
        if msg is None:
            return True
        if self._decode:
            d = message_fields(msg)
            d.update(_link=link, _direction=direction, _sysid=h.sysid, _compid=h.compid, _seq=h.seq)
            name = h.name
            with self._lock:
                if not self._closed:
                    self._add(self._json_channel(f"/mavlink_json/{name}", f"mavlink.{name}",
                                                 lambda: message_schema(name)), _dumps(d), t)
        if self._locations and h.msgid == GLOBAL_POSITION_INT and direction == "rx":
            if self._last_fix.get(h.sysid) != msg.time_boot_ms:
                self._last_fix[h.sysid] = msg.time_boot_ms
                self.location(h.sysid, msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0, time_ns=t)
        return True

    def zenoh(self, key: str, payload: bytes, time_ns: int | None = None) -> None:
        """One bus sample; JSON payloads on a json channel, anything else kept as raw bytes."""
        t = self._clock() if time_ns is None else time_ns
        with self._lock:
            if self._closed:
                return
            if payload[:1] == b"{":
                cid = self._json_channel(key, "swarm.bus", BUS_SCHEMA)
            else:
                cid = self._channel(key, "application/octet-stream", 0, {"source": "zenoh"})
            self._add(cid, bytes(payload), t)

    def attach(self, bus: Any, key_expr: str) -> Any:
        """Tap every sample of key_expr on a `swarmlink.bus.Bus` (before loss injection)."""
        return bus.tap(key_expr, lambda key, payload: self.zenoh(key, payload))

    def location(self, uav: int, lat: float, lon: float, alt: float, time_ns: int | None = None) -> None:
        t = self._clock() if time_ns is None else time_ns
        d = {"timestamp": record_events.foxglove_time(t), "frame_id": f"uav{uav}", "latitude": lat,
             "longitude": lon, "altitude": alt, "position_covariance": [0.0] * 9, "position_covariance_type": 0}
        with self._lock:
            if not self._closed:
                self._add(self._json_channel(f"/uav/{uav}/location", "foxglove.LocationFix",
                                             record_events.FOXGLOVE_LOCATION_FIX), _dumps(d), t)

    def event(self, kind: str, time_ns: int | None = None, **fields: Any) -> dict[str, Any]:
        """Record one run event (see record_events.EVENTS); raises EventError for a bad one."""
        ev = record_events.validate(kind, fields)
        t = self._clock() if time_ns is None else time_ns
        level, line = record_events.log_line(ev)
        log = {"timestamp": record_events.foxglove_time(t), "level": level, "message": line,
               "name": f"uav{ev['uav']}" if "uav" in ev else "swarm", "file": "", "line": 0}
        with self._lock:
            if self._closed:
                return ev
            self._add(self._json_channel(f"/events/{kind}", f"swarm.event.{kind}",
                                         lambda: record_events.json_schema(kind)), _dumps(ev), t)
            self._add(self._json_channel("/log", "foxglove.Log", record_events.FOXGLOVE_LOG), _dumps(log), t)
            self.tally.add(ev)
        return ev

    def write_run_info(self, *, scenario: str, vehicles: int, targets: int, seed: int | None = None,
                       scenario_toml: str | None = None, plan: dict[str, Any] | None = None,
                       extra: dict[str, Any] | None = None) -> None:
        """The MCAP metadata of a run. `scenario` is what `swarm run --json` prints as "scenario"."""
        run = {"scenario": scenario, "vehicles": str(vehicles), "targets": str(targets),
               "seed": "" if seed is None else str(seed), "versions": json.dumps(versions()),
               "started_at_ns": str(self._clock()), "mcap": self.path}
        run.update({k: v if isinstance(v, str) else json.dumps(v) for k, v in (extra or {}).items()})
        with self._lock:
            self.tally.scenario, self.tally.vehicles, self.tally.targets = scenario, vehicles, targets
            self._w.add_metadata("run", run)
            if scenario_toml is not None:
                self._w.add_metadata("scenario", {"name": scenario, "toml": scenario_toml})
            if plan is not None:
                self._w.add_metadata("plan", {"json": json.dumps(plan)})
        if plan is not None:
            self.event("plan", time=0.0, plan=plan)

    # -- the end -------------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """The `swarm run --json` object as the recording will show it (exact after close())."""
        with self._lock:
            return self.tally.summary(self.path, self.messages)

    def finish(self, *, sim_time_s: float, wall_time_s: float) -> dict[str, Any]:
        """Write the run_summary event, close the file, return the `swarm run --json` object."""
        self.event("run_summary", time=float(sim_time_s), sim_time_s=float(sim_time_s),
                   wall_time_s=float(wall_time_s))
        self.close()
        return self.summary()

    def close(self) -> int:
        """Finish the file (summary, indexes, footer); returns the number of messages. Idempotent."""
        self._stop.set()
        if self._flusher is not None and self._flusher is not threading.current_thread():
            self._flusher.join(timeout=5)
        with self._lock:
            if not self._closed:
                self._closed = True
                self._w.finish()
                self._file.close()
        return self.messages

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
