"""The bus: a thin wrapper over one Zenoh session that speaks validated messages.

Why a wrapper: every side needs the same three guarantees, so they live here once -
- bad input never reaches (or crashes) a caller: malformed or unknown payloads are decoded strictly
  (`bus_messages.decode`), counted and dropped; an exception in a subscriber callback is counted
  and logged, never propagated into Zenoh's thread;
- loss can be injected, seeded, on outgoing and/or incoming samples, so the collaboration tests can
  run "20% of bus messages dropped" over real sessions;
- a tap sees every raw sample (before loss injection) for the recorder.

Callbacks run on a Zenoh thread: keep them short, or use `inbox()` to get a queue to poll.
"""
from __future__ import annotations

import logging
import queue
import random
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable

from swarmlink.bus import keys as bus_keys
from swarmlink.bus import messages as bus_messages
from swarmlink.bus.config import BusConfig, open_session
from swarmlink.bus.messages import DecodeError

log = logging.getLogger("swarmlink.bus")

import zenoh as _zenoh  # noqa: E402  (after the docstring imports: the one Zenoh dependency here)

_BLOCK, _DROP = _zenoh.CongestionControl.BLOCK, _zenoh.CongestionControl.DROP
_REMOTE = _zenoh.Locality.REMOTE

# Sessions whose in-process subscribers take only other sessions' samples (vehicle_agent.pool.
# SharedInboxes: Zenoh hands a session's own puts to its subscribers on a Zenoh thread, ~0.3 ms later
# and once the GIL is free, per hop of a round between agents of one process). Every Bus on such a
# session hands its puts to them itself, in the sender's thread: id(session) -> fn(key, payload).
_LOCAL: dict[int, Callable[[str, bytes], None]] = {}


def deliver_locally(session: Any, fn: Callable[[str, bytes], None] | None) -> None:
    """Register (fn) or remove (None) the local delivery of `session`'s own puts."""
    if fn is None:
        _LOCAL.pop(id(session), None)
    else:
        _LOCAL[id(session)] = fn

MessageCallback = Callable[[str, Any], None]
RawCallback = Callable[[str, bytes], None]


@dataclass(frozen=True)
class Loss:
    """Drop this fraction of outgoing / incoming samples, from a seeded random stream."""
    outgoing: float = 0.0
    incoming: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("outgoing", "incoming"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"loss {name} must be in [0, 1], got {v}")


@dataclass(frozen=True)
class BusCounters:
    published: int = 0          # samples handed to Zenoh
    dropped_out: int = 0        # outgoing samples dropped by loss injection
    received: int = 0           # valid messages delivered to callbacks
    dropped_in: int = 0         # incoming samples dropped by loss injection
    malformed: int = 0          # incoming payloads that failed strict decoding (dropped)
    callback_errors: int = 0    # exceptions raised by subscriber callbacks (logged, swallowed)


class Inbox(queue.SimpleQueue):
    """What `Bus.inbox` returns: queue.Queue's non-blocking API (put_nowait raises queue.Full at
    maxsize; get_nowait, get(timeout=), empty, qsize) on the C SimpleQueue, ~20x cheaper per message
    than queue.Queue's condition variables (every agent's inboxes carry every peer's claims)."""

    def __init__(self, maxsize: int = 0):
        super().__init__()
        self.maxsize = maxsize

    def put_nowait(self, item: Any) -> None:
        if 0 < self.maxsize <= self.qsize():
            raise queue.Full
        super().put_nowait(item)


class Subscription:
    """Handle of one subscription (or queryable, Bus.serve); `close()` undeclares it (idempotent)."""

    def __init__(self, bus: "Bus", sub: Any, key_expr: str):
        self._bus, self._sub, self.key_expr = bus, sub, key_expr

    def close(self) -> None:
        sub, self._sub = self._sub, None
        if sub is not None:
            try:
                sub.undeclare()
            except Exception:   # session already closed: nothing left to undeclare
                pass
            self._bus._forget(self)


class Bus:
    def __init__(self, session: Any, *, loss: Loss | None = None, owns_session: bool = True, name: str = ""):
        self.session = session
        self.name = name
        self._owns = owns_session
        self._loss = loss or Loss()
        self._rng = random.Random(self._loss.seed)
        self._lock = threading.Lock()
        self._c = {f: 0 for f in BusCounters.__dataclass_fields__}
        self._subs: list[Subscription] = []
        self._closed = False
        self.malformed_reasons: deque[tuple[str, str]] = deque(maxlen=32)   # (key, reason), newest last
        self.on_mail: Callable[["Bus"], None] | None = None   # fn(bus) after a message reached an inbox()

    @classmethod
    def open(cls, config: BusConfig, *, loss: Loss | None = None, name: str = "") -> "Bus":
        return cls(open_session(config), loss=loss, owns_session=True, name=name)

    # -- counters and loss ---------------------------------------------------------------------
    def _count(self, field: str, n: int = 1) -> None:
        with self._lock:
            self._c[field] += n

    def _drop(self, fraction: float) -> bool:
        if fraction <= 0.0:
            return False
        with self._lock:
            return self._rng.random() < fraction

    @property
    def counters(self) -> BusCounters:
        with self._lock:
            return BusCounters(**self._c)

    def set_loss(self, loss: Loss) -> None:
        """Change loss injection at run time (re-seeds the random stream)."""
        with self._lock:
            self._loss, self._rng = loss, random.Random(loss.seed)

    # -- publishing ----------------------------------------------------------------------------
    def publish(self, key: str, msg: Any, *, droppable: bool = False, express: bool = True) -> bool:
        """Encode and put a registered message; False if loss injection dropped it.

        droppable=True lets Zenoh drop the sample under congestion instead of blocking the caller
        (right for periodic state, where the next sample supersedes it); the default blocks, so a
        collaboration message is never lost to a full queue. express=False lets Zenoh batch the
        sample (a put then costs ~2 us instead of ~15 us here): for what nobody waits on."""
        return self.publish_raw(key, bus_messages.encode(msg), droppable=droppable, express=express)

    def publish_raw(self, key: str, payload: bytes, *, lossy: bool = True, droppable: bool = False,
                    express: bool = True) -> bool:
        if lossy and self._drop(self._loss.outgoing):
            self._count("dropped_out")
            return False
        self._put(key, payload, express, _DROP if droppable else _BLOCK)
        self._count("published")
        return True

    def _put(self, key: str, payload: bytes, express: bool, congestion: Any) -> None:
        self.session.put(key, payload, express=express, congestion_control=congestion)
        local = _LOCAL.get(id(self.session))
        if local is not None:
            local(key, payload)

    def publish_mavlink(self, frame: bytes, msgname: str | None = None, *, droppable: bool = False) -> bool:
        """Bridge one raw MAVLink 2 frame to mavlink/<sysid>/<compid>/<MSGNAME> (unsigned frames only:
        strip signatures first, see `swarmlink.record.frames.strip_signature`)."""
        from swarmlink.record.frames import frame_header

        h = frame_header(frame)
        if h is None:
            raise ValueError("not a MAVLink frame")
        return self.publish_raw(bus_keys.mavlink(h.sysid, h.compid, msgname or h.name), bytes(frame),
                                droppable=droppable)

    # -- subscribing ---------------------------------------------------------------------------
    def _declare(self, key_expr: str, handler: Callable[[Any], None], origin: Any = None,
                 queryable: bool = False) -> Subscription:
        if self._closed:
            raise RuntimeError("bus is closed")
        sub = Subscription(self, None, key_expr)
        if queryable:
            sub._sub = self.session.declare_queryable(key_expr, handler)
        else:
            sub._sub = self.session.declare_subscriber(key_expr, handler) if origin is None else \
                self.session.declare_subscriber(key_expr, handler, allowed_origin=origin)
        with self._lock:
            self._subs.append(sub)
        return sub

    def _forget(self, sub: Subscription) -> None:
        with self._lock:
            if sub in self._subs:
                self._subs.remove(sub)

    def _call(self, cb: Callable[..., None], *args: Any) -> None:
        try:
            cb(*args)
        except Exception:
            self._count("callback_errors")
            log.exception("bus %s: subscriber callback failed", self.name)

    def _decode(self, key: str, payload: bytes, types: tuple[type, ...] | None, key_expr: str) -> Any:
        """The valid message in payload (of `types`, if given), counted as received; None (counted and
        its reason kept) for one that fails strict decoding."""
        try:
            msg = bus_messages.decode(payload)
            if types is not None and not isinstance(msg, types):
                raise DecodeError(f"unexpected type {type(msg).__name__} on {key_expr}")
        except DecodeError as e:
            self._count("malformed")
            with self._lock:
                self.malformed_reasons.append((key, str(e)))
            log.debug("bus %s: dropped malformed sample on %s: %s", self.name, key, e)
            return None
        self._count("received")
        return msg

    def subscribe(self, key_expr: str, callback: MessageCallback,
                  types: tuple[type, ...] | None = None) -> Subscription:
        """callback(key, message) for every valid message on key_expr (of `types`, if given).

        A payload that fails strict decoding, or is of another type than `types`, is counted as
        malformed and dropped."""

        def handler(sample: Any) -> None:
            if self._drop(self._loss.incoming):
                self._count("dropped_in")
                return
            key = str(sample.key_expr)
            msg = self._decode(key, sample.payload.to_bytes(), types, key_expr)
            if msg is not None:
                self._call(callback, key, msg)

        return self._declare(key_expr, handler)

    def subscribe_raw(self, key_expr: str, callback: RawCallback, *, lossy: bool = True,
                      remote_only: bool = False) -> Subscription:
        """callback(key, payload bytes) for every sample; no decoding (e.g. mavlink/** frames).
        remote_only: only samples from other sessions (this one's: see `deliver_locally`)."""

        def handler(sample: Any) -> None:
            if lossy and self._drop(self._loss.incoming):
                self._count("dropped_in")
                return
            self._call(callback, str(sample.key_expr), sample.payload.to_bytes())

        return self._declare(key_expr, handler, _REMOTE if remote_only else None)

    def tap(self, key_expr: str, callback: RawCallback) -> Subscription:
        """Every raw sample on key_expr, never subject to loss injection: what the recorder uses."""
        return self.subscribe_raw(key_expr, callback, lossy=False)

    def inbox(self, key_expr: str, types: tuple[type, ...] | None = None,
              maxsize: int = 10000, *, wake: bool = True) -> tuple[Inbox, Subscription]:
        """A queue of (key, message) to poll from the caller's own thread; full queue -> dropped.
        `bus.on_mail(bus)`, if set, is called (on Zenoh's thread) after each message, so the caller
        can sleep until mail comes instead of polling; wake=False: not for this inbox (periodic
        state such as peers' claims, read at the caller's next step, need not wake it)."""
        q = Inbox(maxsize)

        def put(key: str, msg: Any) -> None:
            try:
                q.put_nowait((key, msg))
            except queue.Full:
                self._count("dropped_in")
                return
            if wake and self.on_mail is not None:
                self.on_mail(self)

        return q, self.subscribe(key_expr, put, types)

    # -- queries -------------------------------------------------------------------------------
    def serve(self, key_expr: str, answer: Callable[[], tuple[bytes, bytes] | None]) -> Subscription:
        """Answer every get on key_expr, on Zenoh's own thread, with answer() -> (payload, attachment)
        (None: no reply). Why on Zenoh's thread: the answer then does not wait for the caller's loop,
        so answer() must be quick and lock-free (hand it what the loop made last, e.g. encoded bytes)."""

        def handler(query: Any) -> None:
            try:
                got = answer()
                if got is not None:
                    query.reply(key_expr, got[0], attachment=got[1])
            except Exception:
                self._count("callback_errors")
                log.exception("bus %s: queryable on %s failed", self.name, key_expr)

        return self._declare(key_expr, handler, queryable=True)

    def ask(self, key_expr: str, callback: Callable[[str, Any, bytes], None], *, timeout: float,
            types: tuple[type, ...] | None = None) -> None:
        """Send one get on key_expr; callback(key, message, attachment bytes) for each valid reply (on
        Zenoh's thread; none after `timeout` s). A malformed reply is counted and dropped, as a sample is."""

        def handler(reply: Any) -> None:
            sample = reply.ok
            if sample is None:
                return
            key = str(sample.key_expr)
            msg = self._decode(key, sample.payload.to_bytes(), types, key_expr)
            if msg is None:
                return
            att = sample.attachment
            self._call(callback, key, msg, att.to_bytes() if att is not None else b"")

        if self._closed:
            raise RuntimeError("bus is closed")
        self.session.get(key_expr, handler, timeout=timeout)

    # -- lifetime ------------------------------------------------------------------------------
    def close(self) -> None:
        """Undeclare every subscription and close the session if this bus opened it (idempotent)."""
        if self._closed:
            return
        self._closed = True
        with self._lock:
            subs = list(self._subs)
        for s in subs:
            s.close()
        if self._owns:
            try:
                self.session.close()
            except Exception:   # closing twice or after the runtime went away is harmless
                pass

    def __enter__(self) -> "Bus":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
