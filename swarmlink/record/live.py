"""The live view: the recorder's channels served over the Foxglove WebSocket protocol.

    live = LiveServer(port=8765)              # 127.0.0.1 unless host says otherwise (like the bus)
    recorder.add_sink(live)                   # every record the file gets, the viewer gets too
    ...                                       # Foxglove: Open connection -> ws://localhost:8765
    live.close()

Why foxglove-sdk's server: it is the protocol's reference implementation (advertise, subscribe,
per-client queues), with a Rust core off the GIL. Why a queue of our own in front of it: the
recorder's writer thread must never wait for a viewer, so `message()` only appends to a bounded
queue (O(1), without a lock: deque appends and pops are atomic, and at 250 vehicles the writer
queues thousands a second); a pump thread hands the records to the SDK every PUMP_PERIOD. If the
pump falls behind, new messages are dropped and counted (`dropped`); channel announcements are never
dropped. Behind the SDK, a client that reads too slowly loses its own oldest messages (its
per-client buffer of `client_backlog` messages, the SDK's rule) without slowing anyone else.
Messages go out with their recorded log_time (the wall clock).

What a viewer is sent (`Limits`, in log time, per channel): the view itself whole - the plan, the log
and the events every time, each UAV's location, telemetry and 3D vehicle at most `view_hz` a second
(a map redrawn faster than that shows nothing more) - and the traffic behind it (raw and decoded
MAVLink, bus samples: most of the records) sampled at most `traffic_hz` a second per channel. Why:
at 250 vehicles a viewer subscribed to everything was sent 2.1 million messages in a run of about a
minute, which cost the ground station the pump's time and, on the same machine, the viewer's; a
person reads none of it at that rate, and the file keeps every record. Limits(0, 0) sends
everything. What the limits hold back is counted (`limited`), apart from what a slow pump drops
(`dropped`). Only channels someone is subscribed to are queued at all (the SDK would drop the rest
after the queue and the pump).

Not announced to viewers while the traffic is sampled (`Limits.shown`): the decoded mission-transfer
channels (`/uav/<id>/mavlink[_tx]/MISSION_COUNT`, `MISSION_ITEM_INT`, `MISSION_REQUEST_INT`,
`MISSION_ACK`, ...). Why: each upload opens about ten of them per UAV, each announced with its schema, so
at 250 vehicles a viewer was sent ~3,800 announcements (2.4 MB of schemas) in the start-up, on the
cores the upload needs; the plan, the events and the log already show each upload, the raw frames
carry its bytes, and the file keeps every channel. Limits(traffic_hz=0) (every traffic message) shows
them again.

Latched: the plan picture (/plan/geojson, /plan/scene) is only sent when it changes, so a viewer
that subscribes later would see no plan until the next re-plan; its latest message is sent again
whenever someone subscribes to it (the SDK cannot address one client: the others get a copy of a
picture they already have, which redraws the same).
"""
from __future__ import annotations

import collections
import dataclasses
import logging
import threading
from typing import Any

log = logging.getLogger("swarmlink.record.live")

DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765
LATCHED = ("/plan/geojson", "/plan/scene")
PUMP_PERIOD = 0.02      # s between the pump's batches: waking it per message cost a thread switch each
WHOLE, VIEW, TRAFFIC = 0, 1, 2
_VIEW_TAILS = ("/location", "/telemetry", "/scene")
# The mission-transfer protocol's messages (MAVLink mission microservice; MISSION_CURRENT and
# MISSION_ITEM_REACHED are progress, not transfer, and stay in the view)
MISSION_TRANSFER = frozenset({
    "MISSION_COUNT", "MISSION_REQUEST_LIST", "MISSION_REQUEST_PARTIAL_LIST", "MISSION_WRITE_PARTIAL_LIST",
    "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_ACK",
    "MISSION_CLEAR_ALL"})


@dataclasses.dataclass(frozen=True)
class Limits:
    """Messages per second of log time per channel sent to viewers (0 = all): each UAV's view channels
    (location, telemetry, 3D vehicle), and the traffic channels (raw and decoded MAVLink, bus samples)."""
    view_hz: float = 10.0
    traffic_hz: float = 1.0

    @staticmethod
    def kind(topic: str) -> int:
        """WHOLE (plan, log, events), VIEW (/uav/<id>/location|telemetry|scene) or TRAFFIC (the rest)."""
        if topic in LATCHED or topic == "/log" or topic.startswith("/events/"):
            return WHOLE
        if topic.startswith("/uav/") and topic.endswith(_VIEW_TAILS) and topic.count("/") == 3:
            return VIEW
        return TRAFFIC

    def interval_ns(self, topic: str) -> int:
        """The least log time between two messages of `topic` a viewer is sent (0: every one)."""
        hz = (0.0, self.view_hz, self.traffic_hz)[self.kind(topic)]
        return int(1e9 / hz) if hz > 0 else 0

    def shown(self, topic: str) -> bool:
        """Whether viewers are told of `topic` at all: not a decoded mission-transfer channel
        (/uav/<id>/mavlink[_tx]/MISSION_...) unless every traffic message goes (traffic_hz 0)."""
        if self.traffic_hz <= 0 or not topic.startswith("/uav/"):
            return True
        parts = topic.split("/")
        return not (len(parts) == 5 and parts[3] in ("mavlink", "mavlink_tx") and parts[4] in MISSION_TRANSFER)


EVERYTHING = Limits(0.0, 0.0)


class _Listener:
    """The SDK's ServerListener: subscriptions counted, latched channels re-sent (called from its threads)."""

    def __init__(self, live: "LiveServer"):
        self._live = live

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._live.subscribed(channel.topic, +1, channel.id)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self._live.subscribed(channel.topic, -1, channel.id)

    def on_client_advertise(self, client: Any, channel: Any) -> None:
        return None

    def on_client_unadvertise(self, client: Any, client_channel_id: int) -> None:
        return None

    def on_message_data(self, client: Any, client_channel_id: int, data: bytes) -> None:
        return None


class LiveServer:
    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *, name: str = "swarm-bridge",
                 backlog: int = 20_000, client_backlog: int = 4096, pump: bool = True, limits: Limits = Limits()):
        import foxglove

        self._fg = foxglove
        self._ctx = foxglove.Context()
        self._server = foxglove.start_server(name=name, host=host, port=port, context=self._ctx,
                                             message_backlog_size=client_backlog, server_listener=_Listener(self))
        self.host = host
        self._channels: dict[int, Any] = {}
        self._q: collections.deque = collections.deque()      # messages (only they count for the backlog)
        self._ann: collections.deque = collections.deque()    # channel announcements: taken before messages
        self._backlog = backlog              # messages queued past which new ones drop
        self._cv = threading.Condition()
        self._closed = False
        self.limits = limits
        self.dropped = 0                     # messages refused because the pump was behind
        self.limited = 0                     # messages held back by the limits (the file has them)
        self.hidden = 0                      # channels not announced (Limits.shown; the file has them)
        self._interval: dict[int, int] = {}  # channel id -> least log time between two sent (writer thread)
        self._next: dict[int, int] = {}      # channel id -> log time from which the next may go (writer thread)
        self._sdk_cid: dict[int, int] = {}   # the SDK's channel id -> ours
        self._topic_cid: dict[str, int] = {}  # topic -> our channel id (the latest of that topic)
        self._subs: dict[int, int] = {}      # our channel id -> open subscriptions
        self._wanted: set[int] = set()       # channels someone is subscribed to: changed under the lock, read
        #                                      without it (one membership test, atomic in CPython)
        self.sent = 0                        # messages handed to the SDK
        self.subscriptions = 0               # (client, channel) subscriptions open now
        self._latched: dict[str, int] = {}   # topic -> channel id, for LATCHED topics
        self._latched_ids: set[int] = set()
        self._latest: dict[int, tuple[bytes, int]] = {}
        self._viewer = threading.Event()     # someone subscribed once
        self._thread: threading.Thread | None = None
        if pump:
            self.start()

    @property
    def port(self) -> int:
        return self._server.port

    @property
    def url(self) -> str:
        return f"ws://{'localhost' if self.host in ('127.0.0.1', 'localhost') else self.host}:{self.port}"

    def start(self) -> None:
        """Start the pump (the constructor does unless pump=False, which tests use to hold it)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="foxglove-live", daemon=True)
            self._thread.start()

    # -- the recorder's sink protocol (swarmlink.record.output) ----------------------------------
    def channel(self, cid: int, topic: str, encoding: str, schema: tuple[str, str, bytes] | None,
                metadata: dict[str, str]) -> None:
        if not self.limits.shown(topic):
            self.hidden += 1                # never announced, so never subscribed: its messages stop at _wanted
            return
        iv = self.limits.interval_ns(topic)
        if iv:
            self._interval[cid] = iv
        with self._cv:
            self._topic_cid[topic] = cid
            if topic in LATCHED:
                self._latched[topic] = cid
                self._latched_ids.add(cid)
            self._ann.append((0, cid, topic, encoding, schema, metadata))   # no notify: with the next batch

    def message(self, cid: int, data: bytes, log_time: int, publish_time: int) -> None:
        if cid in self._latched_ids:
            self._latest[cid] = (data, log_time)          # one dict store: atomic, read under the lock
        if cid not in self._wanted:
            return                          # nobody watches it: not even queued
        iv = self._interval.get(cid)
        if iv is not None:
            if log_time < self._next.get(cid, 0):
                self.limited += 1
                return
            self._next[cid] = log_time + iv
        if len(self._q) >= self._backlog or self._closed:
            self.dropped += 1
            return
        self._q.append((1, cid, data, log_time))          # no lock, no notify: the pump takes batches

    def subscribed(self, topic: str, change: int, sdk_id: int | None = None) -> None:
        """A viewer (un)subscribed to `topic` (the SDK's channel `sdk_id`): counted; a latched topic's
        latest message goes out again."""
        with self._cv:
            self.subscriptions = max(0, self.subscriptions + change)
            cid = self._sdk_cid.get(sdk_id) if sdk_id is not None else None
            if cid is None:                 # not one of ours by id (or no id given): by topic
                cid = self._topic_cid.get(topic)
            if cid is not None:
                n = self._subs[cid] = max(0, self._subs.get(cid, 0) + change)
                if n > 0:
                    self._wanted.add(cid)
                else:
                    self._wanted.discard(cid)
            lid = self._latched.get(topic)
            if change > 0 and lid is not None and lid in self._latest and not self._closed:
                self._q.append((1, lid, *self._latest[lid]))
                self._cv.notify()
        if change > 0:
            self._viewer.set()

    def wait_for_viewer(self, timeout: float | None = None) -> bool:
        """Block until some viewer has subscribed to a channel or the server closed (True), or `timeout` s
        passed (False)."""
        return self._viewer.wait(timeout)

    # -- the pump --------------------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            with self._cv:
                if not self._closed:
                    self._cv.wait(PUMP_PERIOD)    # woken early only by close and latched re-sends
                closed = self._closed
            q, ann = self._q, self._ann
            if not q and not ann:
                if closed:
                    return
                continue
            # announcements first, then the messages there now: a message is queued after its channel's
            # announcement, so that is in this batch or an earlier one; later appends wait for the next
            batch = [ann.popleft() for _ in range(len(ann))]
            batch += [q.popleft() for _ in range(len(q))]
            for item in batch:
                try:
                    if item[0] == 0:
                        self._advertise(*item[1:])
                    else:
                        ch = self._channels.get(item[1])
                        if ch is not None:
                            ch.log(item[2], log_time=item[3])
                            self.sent += 1
                except Exception:          # a viewer's trouble never costs the run
                    log.exception("live view: dropped one record")

    def _advertise(self, cid: int, topic: str, encoding: str, schema: tuple[str, str, bytes] | None,
                   metadata: dict[str, str]) -> None:
        fg = self._fg
        s = fg.Schema(name=schema[0], encoding=schema[1], data=schema[2]) if schema is not None else None
        ch = fg.Channel(topic, schema=s, message_encoding=encoding, context=self._ctx, metadata=dict(metadata))
        with self._cv:
            self._channels[cid] = ch
            self._sdk_cid[ch.id()] = cid

    def close(self) -> None:
        """Send what is queued, then stop the server. Idempotent."""
        with self._cv:
            if self._closed:
                return
            self._closed = True
            self._cv.notify()
        self._viewer.set()                   # nobody waits for a viewer of a closed server
        if self._thread is not None:
            self._thread.join(10)
        for ch in self._channels.values():
            try:
                ch.close()
            except Exception:
                pass
        self._server.stop()

    def __enter__(self) -> "LiveServer":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
