"""Recorder: every MAVLink frame, every bus sample and every run event into one MCAP file.

Why MCAP: Foxglove and the mcap tools open it as is; chunks with CRCs make a crash recoverable.
Crash safety: chunks of at most 1 MiB and a flush every `flush_interval` seconds close the chunk in
progress and push it to the OS, so a SIGKILL loses at most the last interval; the reader
(`swarmlink.record.reader.read`) recovers a file without footer up to its last complete chunk.
Why 1 MiB and not smaller: a recording has a channel per vehicle and message type, and every chunk
carries an index record per channel in it, written and read back; bigger chunks, fewer of them.
Threading: callers (link threads, Zenoh callbacks) only check and enqueue (~2 us); one writer
thread decodes, encodes and writes, so many producers never convoy on a lock and a slow disk never
stalls a link. `threaded=False` does the work in the caller instead (deterministic, single thread).

Channels and times: swarmlink.record.content (every channel opens in Foxglove and Lichtblick).
Metadata records: "run" (scenario, vehicles, targets, seed, versions, ...), "scenario" (toml), "plan" (json).
Sinks: `add_sink(live_server)` hands every record to a viewer too (swarmlink.record.live); `path=None`
records nothing to disk (a live view without a file).
Thread-safe: call from any thread.
"""
from __future__ import annotations

import json
import logging
import queue
import threading
import time
from pathlib import Path
from typing import Any, Callable

from mcap.writer import CompressionType

from swarmlink.record import events as record_events
from swarmlink.record.content import Content
from swarmlink.record.frames import SETUP_SIGNING, frame_header, strip_signature
from swarmlink.record.output import NullWriter, Output
from swarmlink.record.summary import RunTally
from swarmlink.record.writer import FastWriter

log = logging.getLogger("swarmlink.record.recorder")

LIBRARY = "swarm-bridge recorder"
_COMPRESSION = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD}


def versions() -> dict[str, str]:
    """Versions of this project and of the libraries that shape the bytes in a recording."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for dist in ("swarm-bridge", "pymavlink", "eclipse-zenoh", "mcap", "foxglove-sdk"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = "unknown"
    return out


class Recorder:
    def __init__(self, path: str | Path | None, *, chunk_size: int = 1024 * 1024, flush_interval: float = 0.5,
                 compression: str = "lz4", decode: bool = True, locations: bool = True,
                 threaded: bool = True, max_backlog: int = 100_000, raw_encoding: str = "protobuf",
                 clock_ns: Callable[[], int] = time.time_ns):
        self.path = "" if path is None else str(path)
        self._file = None
        if path is None:
            self._w: Any = NullWriter()
        else:
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "wb")
            self._w = FastWriter(self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression])
            self._w.start(profile="", library=LIBRARY)
        self._lock = threading.RLock()      # guards the writer (held by the writer thread)
        self._clock = clock_ns
        self._out = Output(self._w)
        self._content = Content(self._out, decode=decode, locations=locations, raw_encoding=raw_encoding)
        self.signatures_stripped = 0
        self.frames_refused = 0         # SETUP_SIGNING and unsealable signed frames, never logged
        self.tally = RunTally()         # updated by event() in the caller's thread
        self._tally_lock = threading.Lock()
        self._closed = False            # no more input accepted
        self._finished = False          # file finished
        self._interval = flush_interval
        self._max_backlog = max_backlog
        self._last_flush = time.monotonic()
        self.held_s = 0.0               # wall s callers waited on a full backlog (back-pressure), all together
        self._q: queue.SimpleQueue | None = None
        self._thread: threading.Thread | None = None
        if threaded:
            self._q = queue.SimpleQueue()
            self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
            self._thread.start()

    @property
    def messages(self) -> int:
        """Message records written so far (the MCAP file's message count once closed)."""
        return self._out.messages

    # -- the writer side -------------------------------------------------------------------------
    def _submit(self, fn: Callable[..., None], *args: Any) -> None:
        q = self._q
        if q is not None:
            if q.qsize() > self._max_backlog:      # back-pressure, never loss: wait for the writer
                # only until it is back under the bound (a 1% margin): waiting for half of it made one
                # turn of the run loop last as long as the writer took for 50,000 inputs; this paces
                # the caller to the writer in short waits instead
                t0, resume = time.monotonic(), self._max_backlog - max(1, self._max_backlog // 100)
                while q.qsize() > resume and self._thread.is_alive():
                    time.sleep(0.001)
                held = time.monotonic() - t0
                self.held_s += held
                if held >= 1.0:     # the caller (the run loop, a bus callback) stood still that long: say so
                    log.warning("recorder: writer %d inputs behind, a caller waited %.1f s", self._max_backlog, held)
            q.put((fn, args))
        else:
            with self._lock:
                fn(*args)
                self._maybe_flush()

    def _run(self) -> None:
        q = self._q
        wait = self._interval if self._interval > 0 else None
        while True:
            try:
                item = q.get(timeout=wait)
            except queue.Empty:
                item = None
            with self._lock:
                while item is not None:
                    if item is _STOP:
                        return
                    fn, args = item
                    try:
                        fn(*args)
                    except Exception:   # one bad input must not kill the recording
                        log.exception("recorder: dropped one record")
                    if self._interval > 0 and time.monotonic() - self._last_flush >= self._interval:
                        break                   # flush now, then carry on with the queue
                    try:
                        item = q.get_nowait()
                    except queue.Empty:
                        item = None
                self._maybe_flush()

    def _maybe_flush(self) -> None:
        if self._out.dirty and self._interval > 0 and time.monotonic() - self._last_flush >= self._interval:
            self._flush_now()

    def _flush_now(self) -> None:
        if self._out.dirty and not self._finished:
            self._w.flush()
            self._out.dirty = False
        self._last_flush = time.monotonic()

    def flush(self) -> None:
        """Write everything submitted so far as complete chunks and hand them to the OS."""
        if self._q is not None and not self._closed:
            done = threading.Event()
            self._q.put((lambda: (self._flush_now(), done.set()), ()))
            done.wait(30)
        else:
            with self._lock:
                self._flush_now()

    def add_sink(self, sink: Any) -> None:
        """Hand every record to `sink` too (e.g. swarmlink.record.live.LiveServer), from now on; it is
        told the channels registered so far first."""
        def add() -> None:
            self._out.add_sink(sink)
        if self._q is not None and not self._closed:
            self._q.put((add, ()))
        else:
            with self._lock:
                add()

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
        h = frame_header(frame)
        raw: bytes | None = frame if isinstance(frame, bytes) else bytes(frame)
        if h is not None and (h.signed or h.msgid == SETUP_SIGNING):
            raw = strip_signature(frame)
            h = frame_header(raw) if raw is not None else None
            if raw is None:
                self.frames_refused += 1
                return False
            self.signatures_stripped += 1
        if self._closed:
            return False
        self._submit(self._content.mavlink, link, direction, raw, h, msg, t)
        return True

    def zenoh(self, key: str, payload: bytes, time_ns: int | None = None) -> None:
        """One bus sample; JSON payloads on a json channel, anything else kept as raw bytes."""
        if not self._closed:
            self._submit(self._content.zenoh, key, bytes(payload), self._clock() if time_ns is None else time_ns)

    def attach(self, bus: Any, key_expr: str) -> Any:
        """Tap every sample of key_expr on a `swarmlink.bus.Bus` (before loss injection)."""
        return bus.tap(key_expr, lambda key, payload: self.zenoh(key, payload))

    def location(self, uav: int, lat: float, lon: float, alt: float, time_ns: int | None = None) -> None:
        """A UAV position for the map (foxglove.LocationFix), for sources other than GLOBAL_POSITION_INT."""
        if not self._closed:
            self._submit(self._content.location, uav, lat, lon, alt, self._clock() if time_ns is None else time_ns)

    def event(self, kind: str, time_ns: int | None = None, **fields: Any) -> dict[str, Any]:
        """Record one run event (see record_events.EVENTS); raises EventError for a bad one."""
        ev = record_events.validate(kind, fields)
        if not self._closed:
            with self._tally_lock:      # at once, in the caller's thread: live status reads the tally
                self.tally.add(ev)
            self._submit(self._content.event, kind, ev, self._clock() if time_ns is None else time_ns)
        return ev

    def write_run_info(self, *, scenario: str, vehicles: int, targets: int, seed: int | None = None,
                       scenario_toml: str | None = None, plan: dict[str, Any] | None = None,
                       extra: dict[str, Any] | None = None, world: Any = None) -> None:
        """The MCAP metadata of a run. `scenario` is what `swarm run --json` prints as "scenario".
        `world` (swarmlink.record.view.World) spares parsing `scenario_toml` again for the plan picture."""
        run = {"scenario": scenario, "vehicles": str(vehicles), "targets": str(targets),
               "seed": "" if seed is None else str(seed), "versions": json.dumps(versions()),
               "started_at_ns": str(self._clock()), "mcap": self.path}
        run.update({k: v if isinstance(v, str) else json.dumps(v) for k, v in (extra or {}).items()})

        with self._tally_lock:
            self.tally.scenario, self.tally.vehicles, self.tally.targets = scenario, vehicles, targets

        def info() -> None:
            self._out.metadata("run", run)
            if scenario_toml is not None:
                self._out.metadata("scenario", {"name": scenario, "toml": scenario_toml})
            if plan is not None:
                self._out.metadata("plan", {"json": json.dumps(plan)})
            self._content.run_info(scenario_toml, (extra or {}).get("speed"), world)
        self._submit(info)
        if plan is not None:
            self.event("plan", time=0.0, plan=plan)

    def plan(self, routes: list[dict[str, Any]], time: float, reason: str = "replan",
             time_ns: int | None = None) -> dict[str, Any]:
        """Routes that changed while flying (`[{uav, targets, path?}]`, mission time `time`): a `replan`
        event, so the map and 3D view redraw them and a replay shows them at the same moment."""
        fields: dict[str, Any] = {"time": float(time), "routes": [dict(r) for r in routes]}
        if reason:
            fields["reason"] = reason
        return self.event("replan", time_ns=time_ns, **fields)

    @property
    def backlog(self) -> int:
        """Inputs submitted but not yet written (threaded mode)."""
        return self._q.qsize() if self._q is not None else 0

    # -- the end -------------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """The `swarm run --json` object as the recording shows it (exact once close() returned)."""
        with self._tally_lock:
            return self.tally.summary(self.path, self.messages)

    def finish(self, *, sim_time_s: float, wall_time_s: float) -> dict[str, Any]:
        """Write the run_summary event, close the file, return the `swarm run --json` object."""
        self.event("run_summary", time=float(sim_time_s), sim_time_s=float(sim_time_s),
                   wall_time_s=float(wall_time_s))
        self.close()
        return self.summary()

    def close(self) -> int:
        """Drain, finish the file (summary, indexes, footer); returns the number of messages. Idempotent."""
        if not self._closed:
            self._closed = True
            if self._thread is not None:
                self._q.put(_STOP)
                self._thread.join()
        with self._lock:
            if not self._finished:
                self._finished = True
                self._content.finish()
                self._w.finish()
                if self._file is not None:
                    self._file.close()
        return self.messages

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


_STOP = object()
