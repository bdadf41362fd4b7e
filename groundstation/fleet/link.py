"""The fleet's MAVLink side: one connection per vehicle, all served by ONE selector loop.

Why one loop and not one Gcs (and thread) per vehicle: 250 busy threads polling sockets would eat
the two cores; here every socket sits in one selector and each vehicle's sans-IO machines (Link,
MissionClient, CommandClient from swarmlink.mavlink) are polled from the same loop, so uploads,
commands and telemetry of all vehicles progress in parallel with no locks.

    io = FleetIO({1: "udpout:127.0.0.1:14560", ...}, speed=20, recorder=rec)
    io.run_until(lambda: io.all_heard(), timeout=10)
    op = io[1].mission.upload(items); io.run_until(lambda: op.done, 30)
    io[1].sim_now()          # the vehicle's sim clock (time_boot_ms), extrapolated by `speed`

Telemetry kept per vehicle: position (ENU), mode, armed, MISSION_CURRENT, and its sim clock. Each link
carries its vehicle's autopilot family (swarmlink.mavlink.autopilots: the one mode table per family),
the one the scenario names for it; `heard_autopilot` is what its HEARTBEAT says.
Every frame in and out is handed to `recorder.mavlink(link, rx|tx, msg)` when a recorder is given.
"""
from __future__ import annotations

import selectors
import time
from typing import Callable

from groundstation.fleet import streams
from swarmlink.geo import geodetic_to_enu
from swarmlink.mavlink.autopilots import MISSION, ArduCopter, Autopilot, for_heartbeat
from swarmlink.mavlink.command_client import CommandClient
from swarmlink.mavlink.items import mavlink as M
from swarmlink.mavlink.link import Link
from swarmlink.mavlink.mission_client import MissionClient
from swarmlink.mavlink.transport import Connection, TransportError

GCS_SYSID, GCS_COMPID = 255, 190
Vec3 = tuple[float, float, float]
COMMAND_TIMEOUT = 0.5      # s before a command is re-sent (the floor: it follows the round trip)
# datagrams one link reads per loop turn: a link whose telemetry comes faster than the loop parses it
# must not keep the others, the protocol timers and the status waiting (the OS queue holds the rest)
READ_PER_TURN = 32


def open_connection(address: str, sysid: int, compid: int, signing_key: bytes | None = None) -> Connection:
    """A Connection whose udpout socket is bound to loopback when the peer is on loopback (never 0.0.0.0)."""
    conn = Connection(address, sysid, compid, signing_key=signing_key)
    sock = getattr(conn.conn, "port", None)
    if address.startswith("udpout:127.") and sock is not None:
        try:
            sock.bind(("127.0.0.1", 0))
        except OSError:
            pass                        # already bound by pymavlink: keep it
    return conn


class VehicleLink:
    """One vehicle as the ground station sees it: its connection, its protocol machines, its telemetry."""

    def __init__(self, sysid: int, address: str, origin: tuple[float, float, float], *, speed: float = 1.0,
                 signing_key: bytes | None = None, wall: Callable[[], float] = time.monotonic,
                 recorder=None, compid: int = 1, item_timeout: float = 0.25, retries: int = 5,
                 request_heartbeat: bool = True, autopilot: Autopilot | None = None):
        self.sysid, self.address, self.origin, self.speed, self.wall = sysid, address, origin, speed, wall
        self.autopilot: Autopilot = autopilot if autopilot is not None else ArduCopter()
        self.heard_autopilot: int | None = None     # HEARTBEAT.autopilot
        self.target = (sysid, compid)
        self.conn = open_connection(address, GCS_SYSID, GCS_COMPID, signing_key)
        self.conn.read_limit = READ_PER_TURN
        self.link = Link(GCS_SYSID, GCS_COMPID)
        self.mission = MissionClient(self.target, GCS_SYSID, GCS_COMPID, item_timeout=item_timeout, retries=retries)
        self.mission.int_items = True           # both families we fly have MISSION_INT: exact positions
        self.commands = CommandClient(self.target, GCS_SYSID, GCS_COMPID, timeout=COMMAND_TIMEOUT, retries=5)
        self.machines = (self.link, self.mission, self.commands)
        self.recorder = recorder
        self.name = f"uav{sysid}"
        self.listeners: list[Callable] = []      # fn(link, msg) for every message from this vehicle
        # telemetry
        self.position: Vec3 | None = None
        self.home_amsl: float | None = None      # its home's altitude above sea level (m)
        self.climb = 0.0                          # its climb rate (m/s, up), GLOBAL_POSITION_INT's -vz
        self.custom_mode = -1
        self.base_mode = 0
        self.mode_name = "?"
        self.seq = -1
        self.total = -1
        self.heard = False
        self.last_hb_wall: float | None = None
        self.last_hb_sim: float | None = None
        self.boot_s: float | None = None
        self._boot_wall = 0.0
        self._report_s = 1.0                      # s of its clock between two position reports (measured)
        self.statustext: list[str] = []
        # ask for a HEARTBEAT with our first datagram (MAV_CMD_REQUEST_MESSAGE) instead of waiting up
        # to a second for the vehicle's own 1 Hz one; a vehicle that does not support it sends
        # its next one as usual
        self._ask_heartbeat = request_heartbeat
        # on an accelerated run, the streams at their real-time wall rate (groundstation.fleet.streams),
        # asked once the vehicle is heard
        self._ask_streams = streams.intervals(speed)
        self.stream_ops: list = []

    # -- clocks ----------------------------------------------------------------------------------
    def sim_now(self) -> float | None:
        """The vehicle's clock (s since boot), extrapolated a little between telemetry messages."""
        if self.boot_s is None:
            return None
        # never past its next report: a vehicle whose report is late has not advanced its clock (a stalled
        # emulator on a loaded machine, a delayed link), and a REACHED stamped then would be late by the gap
        cap = min(0.25 * max(1.0, self.speed / 5), max(self._report_s, 0.05))
        return self.boot_s + min((self.wall() - self._boot_wall) * self.speed, cap)

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def in_mission(self) -> bool:
        """Flying its mission (ArduCopter AUTO, PX4 AUTO.MISSION)."""
        return self.autopilot.modes.kind(self.custom_mode) == MISSION

    def family_mismatch(self) -> str:
        """'' unless the vehicle's HEARTBEAT names another autopilot family than the one it is flown as."""
        if self.heard_autopilot is None:
            return ""
        heard = for_heartbeat(self.heard_autopilot)
        if heard.name == "unknown" or heard.name == self.autopilot.name:
            return ""
        return (f"it is {heard.name} (HEARTBEAT autopilot {self.heard_autopilot}), the scenario says "
                f"{self.autopilot.name}")

    @property
    def altitude(self) -> float:
        return self.position[2] if self.position else 0.0

    # -- IO --------------------------------------------------------------------------------------
    def fileno(self) -> int:
        return self.conn.conn.fd

    def send(self, msgs) -> None:
        for m in msgs:
            self.conn.send(m)
            if self.recorder is not None:
                self.recorder.mavlink(self.name, "tx", m)

    def poll(self, now: float) -> None:
        if self._ask_heartbeat and not self.heard:
            self._ask_heartbeat = False         # sent by commands.poll below, after our heartbeat
            self.commands.send_long(M.MAV_CMD_REQUEST_MESSAGE, (M.MAVLINK_MSG_ID_HEARTBEAT,))
        if self._ask_streams and self.heard:
            self.stream_ops = [self.commands.send_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, (mid, us))
                               for mid, us in self._ask_streams.items()]
            self._ask_streams = {}
        # commands share the link: they wait as long as the mission client's measured round trip says
        # (at 250 vehicles a stalled loop let all six 0.5 s tries of a MISSION_START expire unread)
        self.commands.timeout = max(COMMAND_TIMEOUT, self.mission.rto)
        for mach in self.machines:
            out = mach.poll(now)
            if out:
                self.send(out)

    def receive(self) -> int:
        try:
            msgs = self.conn.receive(0.0)
        except TransportError:
            return 0
        for msg in msgs:
            if msg.get_srcSystem() != self.sysid:
                continue
            now = self.wall()
            if self.recorder is not None:
                self.recorder.mavlink(self.name, "rx", msg)
            self._telemetry(msg, now)
            for mach in self.machines:
                out = mach.handle(msg, now)
                if out:
                    self.send(out)
            for fn in self.listeners:
                fn(self, msg)
        return len(msgs)

    def _telemetry(self, msg, now: float) -> None:
        t = msg.get_type()
        if t == "HEARTBEAT":
            if msg.get_srcComponent() != self.target[1] or msg.type == M.MAV_TYPE_GCS:
                return
            self.heard = True
            self.base_mode, self.custom_mode = msg.base_mode, msg.custom_mode
            self.heard_autopilot = msg.autopilot
            self.mode_name = self.autopilot.mode_name(msg.custom_mode)
            self.last_hb_wall = now
            self.last_hb_sim = self.sim_now()
        elif t == "GLOBAL_POSITION_INT":
            boot = msg.time_boot_ms / 1000.0
            if self.boot_s is not None and boot > self.boot_s:
                self._report_s = min(boot - self.boot_s, 1.0)     # its report period, in its own seconds
            self.boot_s, self._boot_wall = boot, now
            e, n, _ = geodetic_to_enu(msg.lat / 1e7, msg.lon / 1e7, self.origin[2], *self.origin)
            self.position = (e, n, msg.relative_alt / 1000.0)
            self.climb = -msg.vz / 100.0
            self.home_amsl = (msg.alt - msg.relative_alt) / 1000.0
        elif t == "MISSION_CURRENT":
            self.seq, self.total = msg.seq, msg.total
        elif t == "STATUSTEXT":
            self.statustext.append(msg.text)
            del self.statustext[:-20]

    def close(self) -> None:
        self.conn.close()


# ArduCopter's numbers by name, from the seam's one table (kept for callers that name Copter modes)
MODE = {m.name: m.custom_mode for m in ArduCopter.modes}


class FleetIO:
    """Every vehicle's link in one selector loop; `step()` serves them all once."""

    def __init__(self, addresses: dict[int, str], origin: tuple[float, float, float], *, speed: float = 1.0,
                 recorder=None, signing_key: bytes | None = None, wall: Callable[[], float] = time.monotonic,
                 autopilots: dict[int, Autopilot] | None = None):
        """autopilots: {sysid: its family} (default ArduCopter)."""
        self.wall = wall
        self.links: dict[int, VehicleLink] = {}
        self.sel = selectors.DefaultSelector()
        try:
            big = len(addresses) > 20        # one loop serves them all: more retries (short timeouts recover faster)
            for sysid, addr in sorted(addresses.items()):
                vl = VehicleLink(sysid, addr, origin, speed=speed, signing_key=signing_key, wall=wall,
                                 recorder=recorder, item_timeout=0.25, retries=8 if big else 5,
                                 autopilot=(autopilots or {}).get(sysid))
                self.links[sysid] = vl
                self.sel.register(vl.fileno(), selectors.EVENT_READ, vl)
        except BaseException:
            self.close()
            raise
        self._last_poll = 0.0
        # protocol timers (0.25 s item, 0.5 s command timeouts) need no finer polling than this
        self.poll_period = 0.005 if len(self.links) <= 20 else 0.02

    def __getitem__(self, sysid: int) -> VehicleLink:
        return self.links[sysid]

    def __iter__(self):
        return iter(self.links.values())

    def __len__(self) -> int:
        return len(self.links)

    def step(self, timeout: float = 0.01) -> None:
        """What arrived first, then the timers: a loop that ran late must not re-send what an answer
        already waiting in a socket has made unnecessary. Every ready link is read each turn (its
        share bounded by READ_PER_TURN): the lost-link watch counts a turn as served time for all."""
        for key, _ in self.sel.select(timeout):
            key.data.receive()
        now = self.wall()
        if now - self._last_poll >= self.poll_period:
            self._last_poll = now
            for vl in self.links.values():
                vl.poll(now)

    def run_until(self, pred: Callable[[], bool], timeout: float, idle: Callable[[], None] | None = None) -> bool:
        end = self.wall() + timeout
        while not pred():
            if self.wall() >= end:
                return False
            self.step(0.005)
            if idle is not None:
                idle()
        return True

    def sim_now(self) -> float | None:
        """The latest vehicle clock (an emulator shares one clock between all its vehicles)."""
        ts = [t for t in (vl.sim_now() for vl in self.links.values()) if t is not None]
        return max(ts) if ts else None

    def close(self) -> None:
        for vl in self.links.values():
            try:
                self.sel.unregister(vl.fileno())
            except (KeyError, ValueError, OSError):
                pass
            vl.close()
        self.sel.close()
