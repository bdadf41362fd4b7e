"""The emulation without sockets: all vehicles, one sim clock, datagrams in, datagrams out.

`Emulation` is sans-IO: `receive(i, data, wall)` feeds a datagram addressed to vehicle i,
`tick(wall)` advances sim time by one step (dynamics, timers, disturbances, telemetry), and
`take_output()` returns the datagrams to send as (vehicle index, bytes). Given the same config, seed
and inputs, it produces the same bytes: that is the lockstep repeatability guarantee.
"""
from __future__ import annotations

import heapq
import logging
import math

import numpy as np

from swarmlink.mavlink.items import mavlink as M
from swarmlink.mavlink.mission_server import State
from swarmlink.mavlink.datagram import parse_datagram
from swarmlink.mavlink.signing import protect

from .commands import Handlers
from .config import EmulatorConfig
from .dynamics import Fleet
from .personalities import personality
from .telemetry import KINDS, Packer, Telemetry
from .vehicle import Vehicle

log = logging.getLogger("emulator")
MAX_DATAGRAM = 1400
RATE_FIELDS = {name: name.lower() for name in KINDS}


class Emulation:
    def __init__(self, config: EmulatorConfig):
        self.config = cfg = config.validate()
        self.origin = cfg.origin
        self.tick_s = cfg.tick
        self.ticks = 0
        self.t = 0.0
        specs = cfg.vehicles
        self.n = len(specs)
        homes = np.array([s.home for s in specs], float)
        self.fleet = Fleet(homes, [s.cruise_speed for s in specs], [s.max_accel for s in specs],
                           [s.battery_mah for s in specs], [(b.min, b.max) for b in cfg.obstacles])
        self.vehicles: list[Vehicle] = []
        self.handlers: list[Handlers] = []
        self.parsers = []
        self.guards = []
        self.index = {}
        for i, s in enumerate(specs):
            v = Vehicle(i, s, personality(s.family), self.fleet, Packer(s.sysid, 1, cfg.signing_key), self)
            self.vehicles.append(v)
            self.index[(s.network, s.sysid)] = i
            p = M.MAVLink(None, srcSystem=s.sysid, srcComponent=1)
            p.robust_parsing = True
            # signing: accept only frames signed with the key, count and warn about the rest
            self.guards.append(None if cfg.signing_key is None else protect(p, cfg.signing_key, sign_outgoing=False))
            self.parsers.append(p)
        self.capacity = max(v.p.storage.capacity for v in self.vehicles)     # mission items a vehicle stores
        self.telemetry = Telemetry(self.fleet, self.vehicles, cfg.origin, homes)
        self.handlers = [Handlers(v, self) for v in self.vehicles]
        k = len(KINDS)
        self.default_interval = np.array([_interval(getattr(cfg.rates, RATE_FIELDS[name])) for name in KINDS])
        self.intervals = np.tile(self.default_interval, (self.n, 1))
        # stagger each vehicle's phase so a big fleet's messages spread over the second
        phase = (np.arange(self.n) * 0.618033988749895) % 1.0
        self.next_due = np.where(self.intervals > 0, phase[:, None] * self.intervals, np.inf)
        self.down_until = np.full(self.n, -np.inf)
        self.listening = np.ones(self.n, bool)         # the IO shell clears it for vehicles nobody hears
        self._frames: list[list[bytes]] = [[] for _ in range(self.n)]
        self._timers: list = []
        self._timer_seq = 0
        self._transfers: set[int] = set()
        self._dist = {}
        for d in cfg.disturbances:
            self._dist.setdefault(self.index[(d.network, d.sysid)], []).append(d)
        self._low_warned = np.zeros(self.n, bool)
        self.stats = {"rx": 0, "tx_frames": 0, "bad": 0, "dropped_silent": 0, "errors": 0}
        assert k == self.intervals.shape[1]

    # ---- the world interface the vehicles use ------------------------------------------------------
    def now(self) -> float:
        return self.t

    def schedule(self, t: float, fn) -> None:
        self._timer_seq += 1
        heapq.heappush(self._timers, (t, self._timer_seq, fn))

    def set_interval(self, i: int, kind: int, seconds: float | None) -> None:
        sec = self.default_interval[kind] if seconds is None else seconds
        self.intervals[i, kind] = sec
        self.next_due[i, kind] = self.t + sec if sec > 0 else np.inf

    def interval(self, i: int, kind: int) -> float:
        return float(self.intervals[i, kind])

    def one_shot(self, i: int, kind: int) -> bytes:
        return self.telemetry.encode(kind, [i], self.t)[0]

    def mission_started(self, v: Vehicle, t: float) -> None:
        for d in self._dist.get(v.i, ()):
            self.schedule(t + d.at, lambda now, d=d, i=v.i: self._disturb(i, d, now))

    def _disturb(self, i: int, d, t: float) -> None:
        v, f = self.vehicles[i], self.fleet
        if v.failed:
            return
        end = t + d.duration
        if d.kind == "hold":
            v.say(f"Disturbance: holding {d.duration:g} s", M.MAV_SEVERITY_WARNING)
            f.held[i] = True
            v.extend_wait(d.duration)
            self.schedule(end, lambda now: f.held.__setitem__(i, False))
        elif d.kind == "slow":
            v.say(f"Disturbance: speed x{d.factor:g} for {d.duration:g} s", M.MAV_SEVERITY_WARNING)
            f.factor[i] = d.factor
            self.schedule(end, lambda now: f.factor.__setitem__(i, 1.0))
        elif d.kind == "link_loss":
            v.events.append(f"link lost for {d.duration:g} s")
            self.down_until[i] = end
        elif d.kind == "failure":
            v.events.append("failure")
            v.failed = True
            f.frozen[i] = True
            f.vel[i] = 0.0
        self.flush_vehicle(i)

    # ---- inputs -----------------------------------------------------------------------------------
    def silent(self, i: int) -> bool:
        return self.vehicles[i].failed or self.t < self.down_until[i]

    def receive(self, i: int, data: bytes, wall: float) -> None:
        if self.silent(i):
            self.stats["dropped_silent"] += 1
            return
        # one datagram = whole frames: a cut-off tail is dropped, never left to swallow the next datagram
        msgs, bad = parse_datagram(self.parsers[i], data)
        self.stats["bad"] += bad
        h = self.handlers[i]
        for m in msgs:
            self.stats["rx"] += 1
            try:
                h.handle(m, wall)
            except Exception:  # a hostile or odd message must never stop the vehicle  # noqa: BLE001
                self.stats["errors"] += 1
                log.exception("vehicle %d: error handling %s", self.vehicles[i].sysid, m.get_type())
        g = self.guards[i]
        if g is not None and g.rejected:
            warning = g.warning(wall)
            if warning:
                self.vehicles[i].say(warning, M.MAV_SEVERITY_WARNING)
        if self.vehicles[i].mission.state is State.RECEIVING:
            self._transfers.add(i)
        self.flush_vehicle(i)

    def poll(self, wall: float) -> None:
        """Protocol timeouts (wall clock): mission transfers waiting on their GCS."""
        for i in list(self._transfers):
            v = self.vehicles[i]
            v.outbox.extend(v.mission.poll(wall))
            v.mission_events()            # a timed-out in-place upload leaves a partial mission
            if v.mission.state is not State.RECEIVING:
                self._transfers.discard(i)
            self.flush_vehicle(i)

    # ---- the step ---------------------------------------------------------------------------------
    def tick(self, wall: float = 0.0) -> None:
        self.ticks += 1
        self.t = t = self.ticks * self.tick_s
        arrived, blocked = self.fleet.step(self.tick_s)
        vs = self.vehicles
        for i in arrived.tolist():
            vs[i].on_arrive(t)
        for i in blocked.tolist():
            vs[i].on_blocked(t)
        timers = self._timers
        while timers and timers[0][0] <= t + 1e-9:
            _, _, fn = heapq.heappop(timers)
            fn(t)
        low = (self.fleet.battery_fraction() < 0.2) & ~self._low_warned
        if low.any():
            for i in np.nonzero(low)[0].tolist():
                self._low_warned[i] = True
                vs[i].say("Battery low", M.MAV_SEVERITY_WARNING)
        for i, v in enumerate(vs):
            if v.outbox:
                self.flush_vehicle(i)
        self._telemetry(t)

    def _telemetry(self, t: float) -> None:
        due = self.next_due <= t + 1e-9
        if not due.any():
            return
        step = self.intervals
        if self._transfers:               # receiving a mission: streams slowed down (not HEARTBEAT)
            step = step.copy()
            for i in self._transfers:
                step[i, 1:] *= self.vehicles[i].p.stream_slowdown
        self.next_due[due] += step[due]
        behind = self.next_due <= t
        if behind.any():
            self.next_due[behind] = t + step[behind]
        live = self.listening & ~self.fleet.frozen & (self.down_until <= t)
        due &= live[:, None]
        frames = self._frames
        enc = self.telemetry.encode
        for k in np.nonzero(due.any(axis=0))[0].tolist():
            idx = np.nonzero(due[:, k])[0].tolist()
            for i, b in zip(idx, enc(k, idx, t)):
                frames[i].append(b)

    # ---- outputs ----------------------------------------------------------------------------------
    def flush_vehicle(self, i: int) -> None:
        v = self.vehicles[i]
        if not v.outbox:
            return
        out, v.outbox = v.outbox, []
        if self.silent(i):
            self.stats["dropped_silent"] += len(out)
            return
        pk = v.packer
        fr = self._frames[i]
        # frames packed earlier (a REQUEST_MESSAGE's one-shot) go before the messages packed now:
        # with signing, a frame sent after one with a later timestamp is a replay to the receiver
        fr.extend(m for m in out if isinstance(m, (bytes, bytearray)))
        for m in out:
            if isinstance(m, (bytes, bytearray)):
                continue
            try:
                fr.append(pk.msg(m))
            except Exception:  # a field out of its wire range: drop that message, never the loop  # noqa: BLE001
                self.stats["errors"] += 1
                log.exception("vehicle %d: cannot pack %s", v.sysid, m.get_type())

    def take_output(self) -> list[tuple[int, bytes]]:
        """Datagrams to send, in vehicle order; a vehicle's frames are coalesced when batching."""
        out = []
        batch = self.config.batch
        for i, fr in enumerate(self._frames):
            if not fr:
                continue
            self.stats["tx_frames"] += len(fr)
            if not batch:
                out.extend((i, b) for b in fr)
            else:
                cur, size = [], 0
                for b in fr:
                    if size + len(b) > MAX_DATAGRAM and cur:
                        out.append((i, b"".join(cur)))
                        cur, size = [], 0
                    cur.append(b)
                    size += len(b)
                out.append((i, b"".join(cur)))
            self._frames[i] = []
        return out

    # ---- ground truth -----------------------------------------------------------------------------
    def state(self, i: int) -> dict:
        v, f = self.vehicles[i], self.fleet
        return {"sysid": v.sysid, "network": v.spec.network, "t": self.t,
                "position": tuple(float(x) for x in f.pos[i]), "velocity": tuple(float(x) for x in f.vel[i]),
                "mode": v.p.mode_name(v.mode), "armed": v.armed, "airborne": v.airborne, "family": v.p.family,
                "mission_seq": v.mission.current, "mission_count": len(v.mission.items()),
                "mission_state": v.mission_state, "battery": float(f.battery_fraction()[i]),
                "blocked": bool(f.blocked[i]), "failed": v.failed, "distance": float(f.distance[i]),
                "events": list(v.events),
                "signing": self.guards[i].counts() if self.guards[i] is not None else None}


def _interval(hz: float) -> float:
    return 1.0 / hz if hz and hz > 0 and math.isfinite(hz) else 0.0
