"""Transports: thin adapters over pymavlink connection strings, and a driver that pumps sans-IO machines.

    conn = Connection("udpout:127.0.0.1:14561", sysid=255, compid=190)   # udpin:, udpout:, tcp:, tcpin:,
    conn.send(msg); conn.receive(wait=0.01) -> list[msg]; conn.bad_data; conn.close()   # serial device
    drv = Driver(conn, [link, mission_client, command_client])           # anything with handle/poll
    drv.run_until(lambda: op.done, timeout=30)  # poll machines, send what they return, feed replies

Why so thin: pymavlink's mavutil mixes transport, parsing and state; we use it only to open the
connection string and for its codec (every byte goes through pymavlink), and keep protocol state in the
sans-IO machines.  Malformed frames (BAD_DATA: bad CRC, bad or missing signature, garbage) are counted
in `bad_data` and dropped; unknown message ids likewise.  The clock is injectable (`clock=`).
"""
from __future__ import annotations

import os
import time
from typing import Callable, Iterable

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from .items import mavlink as dialect  # noqa: E402


class TransportError(Exception):
    """The connection string could not be opened (bad syntax, port in use, device missing)."""


class Connection:
    def __init__(self, address: str, sysid: int = 255, compid: int = 190, *, signing_key: bytes | None = None):
        self.address = address
        try:
            self.conn = mavutil.mavlink_connection(address, source_system=sysid, source_component=compid,
                                                   autoreconnect=True, dialect="ardupilotmega")
        except (OSError, ValueError, IndexError) as e:
            raise TransportError(f"cannot open {address!r}: {e}") from e
        self.conn.mav.robust_parsing = True
        self._datagrams = isinstance(self.conn, mavutil.mavudp)
        self.signing = None                 # swarmlink.mavlink.signing.Guard: what it rejected, and why
        if signing_key is not None:
            from swarmlink.mavlink.signing import protect
            self.signing = protect(self.conn.mav, signing_key)
        self.bad_data = 0
        self.sent = 0
        self.received = 0
        self.read_limit = 10000             # datagrams one receive() reads at most (the rest stays queued)

    def send(self, msg) -> None:
        self.conn.mav.send(msg)
        self.sent += 1

    def receive(self, wait: float = 0.0) -> list:
        """Every message already buffered; if none, wait up to `wait` seconds for one datagram's worth."""
        out = self._drain()
        if not out and wait > 0:
            self.conn.select(wait)
            out = self._drain()
        return out

    def _drain(self) -> list:
        """Read what the OS has (mavutil's recv keeps udpin's reply-to bookkeeping) and parse it with the
        connection's pymavlink codec (which checks signatures when a key is set)."""
        out = []
        mav = self.conn.mav
        for _ in range(self.read_limit):
            try:
                data = self.conn.recv(4096)
            except OSError as e:
                raise TransportError(f"{self.address}: {e}") from e
            if not data:
                break
            try:
                msgs = mav.parse_buffer(data) or ()
            except Exception:  # noqa: BLE001  pymavlink raises assorted errors on garbage
                self.bad_data += 1
                continue
            if self._datagrams and mav.buf_len() > 0:
                # a truncated frame must not swallow the next datagram: UDP keeps frame boundaries
                mav.buf, mav.buf_index, mav.expected_length = bytearray(), 0, dialect.HEADER_LEN_V1 + 2
                self.bad_data += 1
            for m in msgs:
                if m.get_msgId() < 0 or m.get_type() == "BAD_DATA" or m.get_type().startswith("UNKNOWN"):
                    self.bad_data += 1
                else:
                    out.append(m)
        self.received += len(out)
        return out

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass


class Driver:
    """Pumps sans-IO machines (objects with handle(msg, now) and poll(now) returning messages to send)."""

    def __init__(self, conn: Connection, machines: Iterable, clock: Callable[[], float] = time.monotonic,
                 on_message: Callable | None = None):
        self.conn, self.machines, self.clock, self.on_message = conn, list(machines), clock, on_message

    def add(self, machine) -> None:
        self.machines.append(machine)

    def _send(self, msgs) -> None:
        for m in msgs:
            self.conn.send(m)

    def step(self, wait: float = 0.005) -> None:
        now = self.clock()
        for mach in self.machines:
            self._send(mach.poll(now))
        for msg in self.conn.receive(wait):
            now = self.clock()
            if self.on_message:
                self.on_message(msg)
            for mach in self.machines:
                self._send(mach.handle(msg, now))

    def run_until(self, done: Callable[[], bool], timeout: float, wait: float = 0.005) -> bool:
        end = self.clock() + timeout
        while not done():
            if self.clock() >= end:
                return False
            self.step(wait)
        return True
