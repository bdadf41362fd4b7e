"""What a recording says about its run, computed from the MCAP file alone.

`load(path)` reads the file once (damaged files included: see `Replay.recording.error`) and keeps
the run tally (the same RunTally `swarm run` prints from), link statistics per MAVLink channel and,
if asked, the flown tracks. `run_json` is `swarm run --json`'s object; `report` the human summary
(the picture of tracks and Gantt is groundstation/replay_plot.py);
`serve_foxglove` plays the recording to Foxglove over its WebSocket protocol (`swarm replay FILE --foxglove`).
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from swarmlink.record import events as record_events
from swarmlink.record import rawframe
from swarmlink.record.foxglove import read_location
from swarmlink.record.reader import Recording, iter_messages
from swarmlink.record.summary import RunTally


@dataclass
class LinkStats:
    """One MAVLink channel (link, direction): frames, bytes, and frames lost by sequence gaps."""
    link: str
    direction: str
    frames: int = 0
    bytes: int = 0
    lost: int = 0
    first_ns: int = 0
    last_ns: int = 0
    sources: set[tuple[int, int]] = field(default_factory=set)    # (sysid, compid) seen
    _last_seq: dict[tuple[int, int], int] = field(default_factory=dict, repr=False)

    def add(self, data: bytes, t: int, off: int = 0) -> None:
        """One frame: data[off:] (off > 0: a frame inside a mavlink.Frame message, read in place)."""
        if not self.frames:
            self.first_ns = t
        self.frames += 1
        self.bytes += len(data) - off
        self.last_ns = max(self.last_ns, t)
        if len(data) - off < 8:
            return
        if data[off] == 0xFD:
            seq, src = data[off + 4], (data[off + 5], data[off + 6])
        elif data[off] == 0xFE:
            seq, src = data[off + 2], (data[off + 3], data[off + 4])
        else:
            return
        last = self._last_seq.get(src)
        if last is None:
            self.sources.add(src)
        else:
            self.lost += (seq - last - 1) & 0xFF
        self._last_seq[src] = seq

    @property
    def loss_fraction(self) -> float:
        return self.lost / (self.frames + self.lost) if self.frames + self.lost else 0.0


@dataclass
class Replay:
    recording: Recording
    tally: RunTally
    links: dict[tuple[str, str], LinkStats]
    tracks: dict[int, list[tuple[int, float, float, float]]]    # uav -> [(log_time ns, lat, lon, alt)]
    bad_events: int = 0
    bus_samples: int = 0


def load(path: str, tracks: bool = False) -> Replay:
    """Read a recording once. Raises RecordingError if it is not MCAP, OSError if unreadable."""
    rec = Recording(path)
    tally = RunTally()
    links: dict[tuple[str, str], LinkStats] = {}
    trk: dict[int, list[tuple[int, float, float, float]]] = {}
    handlers: dict[int, Any] = {}       # channel id -> handler, decided once per channel
    bad = 0
    bus = 0

    def handler_for(ch: Any) -> Any:
        topic = ch.topic
        if rawframe.is_raw(ch):            # mavlink.Frame, or the older `mavlink` encoding
            st = links.setdefault((ch.metadata.get("link", topic), ch.metadata.get("direction", "?")),
                                  LinkStats(ch.metadata.get("link", topic), ch.metadata.get("direction", "?")))
            if ch.message_encoding == rawframe.LEGACY_ENCODING:
                return lambda m: st.add(m.data, m.log_time)

            def frames(m: Any) -> None:
                d = m.data
                if len(d) > 2 and d[0] == 0x0A and d[1] + 2 == len(d) and d[2] in (0xFD, 0xFE):
                    st.add(d, m.log_time, 2)        # one short frame, as the recorder writes it: no copy
                    return
                for f in rawframe.frames_of(ch, d):
                    st.add(f, m.log_time)
            return frames
        if topic.startswith("/events/"):
            kind = topic[len("/events/"):]

            def ev(m: Any) -> None:
                nonlocal bad
                try:
                    d = json.loads(m.data)
                    d.pop("kind", None)
                    tally.add(record_events.validate(kind, d))
                except (ValueError, TypeError, AttributeError):
                    bad += 1
            return ev
        if tracks and topic.startswith("/uav/") and topic.endswith("/location"):
            try:
                uav = int(topic.split("/")[2])
            except ValueError:
                return None
            lst = trk.setdefault(uav, [])

            enc = ch.message_encoding

            def fix(m: Any) -> None:
                p = read_location(enc, m.data)
                if p is not None:
                    lst.append((m.log_time, *p))
            return fix
        if not topic.startswith("/"):
            def sample(m: Any) -> None:
                nonlocal bus
                bus += 1
            return sample
        return None

    for ch, m in iter_messages(path, rec):
        h = handlers.get(ch.id, 0)
        if h == 0:
            h = handlers[ch.id] = handler_for(ch)
        if h is not None:
            h(m)
    run = rec.run_info()
    tally.scenario = str(run.get("scenario", ""))
    tally.vehicles, tally.targets = _counts(rec, run)
    for lst in trk.values():
        lst.sort()
    return Replay(rec, tally, links, trk, bad, bus)


def _counts(rec: Recording, run: dict[str, Any]) -> tuple[int, int]:
    if isinstance(run.get("vehicles"), int) and isinstance(run.get("targets"), int):
        return run["vehicles"], run["targets"]
    sc = scenario_of(rec)
    return (len(sc.uavs), len(sc.targets)) if sc else (0, 0)


def scenario_of(rec: Recording) -> Any | None:
    """The recorded scenario as groundstation.scenario.Scenario, or None."""
    from groundstation.scenario import ScenarioError, loads

    toml = rec.metadata.get("scenario", {}).get("toml")
    if not toml:
        return None
    try:
        return loads(toml, source=f"{rec.path} (recorded scenario)")
    except ScenarioError:
        return None


def run_json(rp: Replay, path_arg: str) -> dict[str, Any]:
    """`swarm run --json`'s object. "mcap" is the recorded path if it is this file, else path_arg."""
    recorded = rp.recording.metadata.get("run", {}).get("mcap")
    mcap = path_arg
    if recorded:
        try:
            if os.path.samefile(recorded, path_arg):
                mcap = recorded
        except OSError:
            pass
    return rp.tally.summary(mcap, rp.recording.messages)


def who(uav) -> str:
    """UAV 0 is the ground station, when it offered an added target to the swarm (fleet_offer.GCS)."""
    return "ground station" if uav == 0 else f"UAV {uav}"


def report(rp: Replay, path_arg: str) -> str:
    """The human summary: run, per UAV targets against deadlines and collaborations, links."""
    rec, t = rp.recording, rp.tally
    run = rec.run_info()
    s = run_json(rp, path_arg)
    state = "complete" if rec.complete else f"INCOMPLETE ({rec.error})"
    out = [f"Recording {path_arg}: {state}",
           f"  {rec.messages} messages on {len(rec.channels)} channels; scenario {s['scenario'] or '?'}, "
           f"{s['vehicles']} vehicles, {s['targets']} targets, seed {run.get('seed') or '-'}",
           f"  sim time {s['sim_time_s']:.1f} s, wall time {s['wall_time_s']:.1f} s, {rp.bus_samples} bus samples"]
    if rp.bad_events:
        out.append(f"  {rp.bad_events} unreadable event records skipped")
    pvf = s["planned_vs_flown"]
    vs = {r["target"]: r for r in pvf["targets"]}
    uavs = sorted(set(t.uavs) | set(range(1, s["vehicles"] + 1)) if s["vehicles"] else set(t.uavs))
    for u in uavs:
        ut = t.uavs.get(u)
        done = ut.done if ut else []
        late = sum(1 for e in done if e["late"])
        line = f"{who(u)}: {len(done)} targets done, {late} late"
        if ut and (ut.requested or ut.helped or ut.was_helped):
            line += f"; asked for help {ut.requested}x, was helped {ut.was_helped}x, helped others {ut.helped}x"
        out.append(line)
        for e in sorted(done, key=lambda e: e["time"]):
            margin = e["deadline"] - e["time"]
            owner = e.get("owner")
            whose = f" (for {who(owner)})" if owner not in (None, u) else ""
            out.append(f"  target {e['target']:>3}{whose}: done t={e['time']:.1f}s  deadline {e['deadline']:.1f}s  "
                       + ("LATE by %.1f s" % -margin if e["late"] else "ok, %.1f s to spare" % margin)
                       + _planned(vs.get(e["target"]) if vs.get(e["target"], {}).get("uav") == u else None))
    missing = s["targets"] - s["targets_completed"]
    if missing > 0:
        out.append(f"{missing} target(s) never completed")
    if pvf["max_relative_error"] is not None:
        out.append(f"Planned vs flown end ({len(pvf['targets'])} targets): max error "
                   f"{100 * pvf['max_relative_error']:.2f}% ({pvf['max_error_s']:.1f} s at most), "
                   f"median {100 * pvf['median_relative_error']:.2f}%")
    if t.requests:
        out.append(f"Collaboration: {len(t.requests)} requests, {len(t.granted)} granted, "
                   f"{len(t.failed)} without offer")
        for rid, g in t.granted.items():
            out.append(f"  {rid}: {who(g['uav'])} -> {who(g['helper'])}, target {g['target']} at t={g['time']:.1f}s")
    if rp.links:
        out.append("Links:")
        for (link, d), st in sorted(rp.links.items()):
            dur = (st.last_ns - st.first_ns) / 1e9
            rate = f"{(st.frames - 1) / dur:>7.1f}/s (wall)" if st.frames > 1 and dur > 0 else f"{'-':>16}"
            out.append(f"  {link:>10} {d}: {st.frames:>8} frames {st.bytes / 1024:>9.1f} KiB "
                       f"{rate}  lost {st.lost} ({100 * st.loss_fraction:.1f}%)")
    out.append(f"Result: {s['targets_completed']}/{s['targets']} targets completed, {s['late_targets']} late, "
               f"{s['collaborations_granted']}/{s['collaboration_requests']} collaborations granted")
    return "\n".join(out)


def _planned(row: dict | None) -> str:
    """", planned t=... (error)" for a target's line of the report."""
    if row is None:
        return ""
    rel = row["relative_error"]
    return (f"; planned t={row['planned_end']:.1f}s ({row['error_s']:+.1f} s"
            + ("" if rel is None else f", {100 * rel:.2f}%") + ")")


def recorded_inputs(path: str) -> tuple[Recording, list[tuple]]:
    """What the recorder was given, in log_time order: ("mavlink", link, direction, frame, t),
    ("zenoh", key, payload, t), ("event", kind, fields, t). Channels the recorder derives from them
    (decoded MAVLink, locations, telemetry, the plan picture, /log) are left out: feeding these to a
    recorder makes them again - from recordings of either raw-frame form."""
    rec = Recording(path)
    items: list[tuple] = []
    for ch, m in iter_messages(path, rec):
        t = m.log_time
        if rawframe.is_raw(ch):
            link, d = ch.metadata.get("link", ch.topic), ch.metadata.get("direction")
            if d in ("rx", "tx"):
                items.extend((t, len(items), ("mavlink", link, d, f)) for f in rawframe.frames_of(ch, m.data))
        elif not ch.topic.startswith("/"):
            data = m.data if ch.message_encoding != "protobuf" else rawframe.payload("protobuf", m.data)
            if data is not None:
                items.append((t, len(items), ("zenoh", ch.topic, data)))
        elif ch.topic.startswith("/events/"):
            try:
                d = json.loads(m.data)
                d.pop("kind", None)
            except ValueError:
                continue
            if isinstance(d, dict):
                items.append((t, len(items), ("event", ch.topic[len("/events/"):], d)))
    items.sort(key=lambda x: (x[0], x[1]))
    return rec, [(*it[2], it[0]) for it in items]


def serve_foxglove(path: str, host: str = "127.0.0.1", port: int = 8765, speed: float = 1.0, *,
                   server: Any = None, on_ready: Callable[[Any], None] | None = None, wait_viewer: float | None = 0.0,
                   clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep) -> dict:
    """Serve the recording over the Foxglove WebSocket protocol, paced by its log times / `speed`
    (<= 0: as fast as possible), through a file-less Recorder: the same channels a live run serves.
    `wait_viewer`: seconds to wait, once the channels are announced, for a viewer to subscribe before
    playing (None: until one does; 0: play at once), so someone who opens the connection after
    starting the command sees the run from its start.
    `server` (a LiveServer) is closed at the end; returns {"messages", "inputs", "bad_events", "dropped"}."""
    from swarmlink.record.events import EventError
    from swarmlink.record.live import LiveServer
    from swarmlink.record.recorder import Recorder

    rec, items = recorded_inputs(path)
    live = server if server is not None else LiveServer(host, port)
    t0 = items[0][-1] if items else 0
    out = Recorder(None, threaded=False, flush_interval=0, clock_ns=lambda: t0)
    out.add_sink(live)
    run = rec.run_info()
    extra = {k: run[k] for k in ("speed", "collab", "source") if k in run}
    out.write_run_info(scenario=str(run.get("scenario", "")), vehicles=int(run.get("vehicles") or 0),
                       targets=int(run.get("targets") or 0), seed=None,
                       scenario_toml=rec.metadata.get("scenario", {}).get("toml"), extra=extra)
    bad = 0

    def feed(it: tuple) -> None:
        nonlocal bad
        t = it[-1]
        if it[0] == "mavlink":
            out.mavlink(it[1], it[2], it[3], time_ns=t)
        elif it[0] == "zenoh":
            out.zenoh(it[1], it[2], time_ns=t)
        else:
            try:
                out.event(it[1], time_ns=t, **it[2])
            except (EventError, TypeError):
                bad += 1
    # the start, up to the first plan event: the channels a viewer subscribes to before playing, the plan drawn
    first = next((k for k, it in enumerate(items) if it[0] == "event" and it[1] == "plan"), 0)
    try:
        for it in items[:first + 1]:
            feed(it)
        if on_ready is not None:
            on_ready(live)
        if wait_viewer is None or wait_viewer > 0:
            live.wait_for_viewer(wait_viewer)
        rest = items[first + 1:]
        t_play = rest[0][-1] if rest else t0
        start = clock()
        for it in rest:
            if speed > 0:
                delay = start + (it[-1] - t_play) / 1e9 / speed - clock()
                if delay > 0:
                    sleep(delay)
            feed(it)
    finally:
        out.close()
        live.close()
    return {"messages": out.messages, "inputs": len(items), "bad_events": bad, "dropped": live.dropped}
