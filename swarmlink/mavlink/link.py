"""Link: heartbeat emission, peer tracking and link health, sans-IO.

    link = Link(sysid=255, compid=190)                                   # a GCS; or for a vehicle:
    link = Link(1, 1, mav_type=MAV_TYPE_QUADROTOR, autopilot=MAV_AUTOPILOT_ARDUPILOTMEGA)
    out = link.poll(now)          # [HEARTBEAT] when one is due (every `heartbeat_interval`, 1 Hz default)
    link.handle(msg, now)         # every received message: peer table, sequence-gap loss estimate
    link.peers() -> list[Peer]    # frozen snapshots, keyed by (sysid, compid)
    link.peer(sysid, compid), link.alive(sysid, compid, now), link.loss(sysid, compid)
    link.pop_events() -> [PeerFound | PeerLost | PeerRegained]   (found on the first HEARTBEAT;
                                  lost after `lost_after` s, default 3, without any message; regained)
    link.set_status(base_mode=..., custom_mode=..., system_status=...)   # what our HEARTBEAT says

Loss estimate: MAVLink's per-sender 8-bit sequence number; a forward gap of d counts d-1 lost
packets (wrap-around at 256 handled); a backward jump of less than 128 is a late (reordered) packet
that was counted as lost and is now credited back; a repeat of the last seq is a duplicate.
"""
from __future__ import annotations

from dataclasses import MISSING, dataclass, fields, make_dataclass

from .items import mavlink


@dataclass(frozen=True)
class Peer:
    sysid: int
    compid: int
    mav_type: int | None = None
    autopilot: int | None = None
    base_mode: int = 0
    custom_mode: int = 0
    system_status: int = 0
    first_heard: float = 0.0
    last_heard: float = 0.0
    last_heartbeat: float | None = None
    received: int = 0
    lost: int = 0
    duplicates: int = 0
    last_seq: int | None = None
    is_lost: bool = False

    @property
    def loss(self) -> float:
        n = self.received + self.lost
        return self.lost / n if n else 0.0

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


@dataclass(frozen=True)
class PeerFound:
    peer: Peer


@dataclass(frozen=True)
class PeerLost:
    peer: Peer


@dataclass(frozen=True)
class PeerRegained:
    peer: Peer


class Link:
    def __init__(self, sysid: int, compid: int, *, mav_type: int = mavlink.MAV_TYPE_GCS,
                 autopilot: int = mavlink.MAV_AUTOPILOT_INVALID, heartbeat_interval: float = 1.0,
                 lost_after: float = 3.0):
        self.sysid, self.compid = sysid, compid
        self.mav_type, self.autopilot = mav_type, autopilot
        self.heartbeat_interval, self.lost_after = heartbeat_interval, lost_after
        self.base_mode = self.custom_mode = 0
        self.system_status = mavlink.MAV_STATE_ACTIVE
        self._next_hb: float | None = None
        self._peers: dict[tuple[int, int], _State] = {}
        self._events: list = []

    def set_status(self, *, base_mode: int | None = None, custom_mode: int | None = None,
                   system_status: int | None = None) -> None:
        if base_mode is not None:
            self.base_mode = base_mode
        if custom_mode is not None:
            self.custom_mode = custom_mode
        if system_status is not None:
            self.system_status = system_status

    def heartbeat(self):
        return mavlink.MAVLink_heartbeat_message(self.mav_type, self.autopilot, self.base_mode, self.custom_mode,
                                                 self.system_status, 3)

    def poll(self, now: float) -> list:
        for st in self._peers.values():
            if not st.is_lost and now - st.last_heard > self.lost_after:
                st.is_lost = True
                self._events.append(PeerLost(st.snapshot()))
        if self._next_hb is None or now >= self._next_hb:
            # keep a steady cadence; if we fell far behind (a stalled loop), restart from now
            base = self._next_hb if self._next_hb is not None and now - self._next_hb < self.heartbeat_interval else now
            self._next_hb = base + self.heartbeat_interval
            return [self.heartbeat()]
        return []

    def handle(self, msg, now: float) -> list:
        """Hot path (every message of every peer): mutate a private record, snapshot on request."""
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        if key == (self.sysid, self.compid):
            return []
        st = self._peers.get(key)
        if st is None:
            st = self._peers[key] = _State(key[0], key[1], first_heard=now)
        st.count_seq(msg.get_seq())
        st.last_heard = now
        if msg.get_type() == "HEARTBEAT":
            first = st.last_heartbeat is None
            st.mav_type, st.autopilot, st.base_mode = msg.type, msg.autopilot, msg.base_mode
            st.custom_mode, st.system_status, st.last_heartbeat = msg.custom_mode, msg.system_status, now
            if first:
                self._events.append(PeerFound(st.snapshot()))
        if st.is_lost:
            st.is_lost = False
            self._events.append(PeerRegained(st.snapshot()))
        return []

    def peers(self) -> list[Peer]:
        return [st.snapshot() for st in self._peers.values()]

    def peer(self, sysid: int, compid: int) -> Peer | None:
        st = self._peers.get((sysid, compid))
        return st.snapshot() if st else None

    def alive(self, sysid: int, compid: int, now: float) -> bool:
        st = self._peers.get((sysid, compid))
        return st is not None and now - st.last_heard <= self.lost_after

    def loss(self, sysid: int, compid: int) -> float:
        st = self._peers.get((sysid, compid))
        return st.snapshot().loss if st else 0.0

    def pop_events(self) -> list:
        ev, self._events = self._events, []
        return ev


class _StateOps:
    """Behaviour of the mutable record behind a Peer snapshot; its fields are Peer's (see _State)."""
    __slots__ = ()

    def snapshot(self) -> Peer:
        return Peer(*(getattr(self, f) for f in _FIELDS))

    def count_seq(self, seq: int) -> None:
        if self.last_seq is None:
            self.last_seq, self.received = seq, self.received + 1
            return
        d = (seq - self.last_seq) & 0xFF
        if d == 0:
            self.duplicates += 1
        elif d < 128:
            self.last_seq, self.received, self.lost = seq, self.received + 1, self.lost + d - 1
        else:  # a late packet (reordered): it was counted lost when the gap opened
            self.received += 1
            self.lost = max(0, self.lost - 1)


_FIELDS = tuple(f.name for f in fields(Peer))
# The mutable record: exactly Peer's fields (so a snapshot is a field-by-field copy), with slots for the
# receive hot path. Derived from Peer so the two can never drift apart.
_State = make_dataclass("_State", [(f.name, f.type) if f.default is MISSING else (f.name, f.type, f.default)
                                   for f in fields(Peer)], bases=(_StateOps,), slots=True)
