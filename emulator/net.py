"""The IO shell: one non-blocking UDP socket per vehicle, one selector loop, peers and impairment.

Vehicle k of network n listens on 127.0.0.1:(base_ports[n] + k - 1) (or an ephemeral port when the
base port is 0) and sends its traffic to every address that sent it a datagram within
`peer_timeout` wall seconds, like ArduPilot SITL's udpin; `gcs` is also always sent to, like PX4.
Link impairment (loss, duplication, delay, reordering) is applied per datagram in both directions.
"""
from __future__ import annotations

import heapq
import resource
import selectors
import socket
import time

from .config import Impairment
from .impair import Impairer

LOOPBACK = "127.0.0.1"


def raise_fd_limit(need: int) -> None:
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft < need:
        resource.setrlimit(resource.RLIMIT_NOFILE, (min(hard, max(need, soft)), hard))


class Network:
    def __init__(self, emulation, wall=time.monotonic):
        self.emu = emulation
        cfg = emulation.config
        self.wall = wall
        self.sel = selectors.DefaultSelector()
        self.socks: list[socket.socket] = []
        self.peers: list[dict] = [dict() for _ in range(emulation.n)]
        self.gcs = cfg.gcs
        self.peer_timeout = cfg.peer_timeout
        self._delayed: list = []
        self._dseq = 0
        imps = dict(cfg.impairment_per_vehicle)
        self.imp_out, self.imp_in = [], []
        for i, v in enumerate(emulation.vehicles):
            imp = imps.get(i, cfg.impairment)
            active = isinstance(imp, Impairment) and imp.active
            self.imp_out.append(Impairer(imp, cfg.seed, v.spec.network, v.sysid, 0) if active else None)
            self.imp_in.append(Impairer(imp, cfg.seed, v.spec.network, v.sysid, 1) if active else None)
        self.rx_datagrams = self.tx_datagrams = 0

    # ---- sockets ----------------------------------------------------------------------------------
    def open(self) -> None:
        raise_fd_limit(self.emu.n + 64)
        base_ports = self.emu.config.base_ports
        try:
            for i, v in enumerate(self.emu.vehicles):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 18)
                base = base_ports[v.spec.network]
                port = base + v.sysid - 1 if base else 0
                try:
                    s.bind((LOOPBACK, port))
                except OSError as e:
                    s.close()
                    raise OSError(f"vehicle {v.sysid} (network {v.spec.network}): cannot bind "
                                  f"{LOOPBACK}:{port}: {e.strerror}") from None
                s.setblocking(False)
                self.sel.register(s, selectors.EVENT_READ, i)
                self.socks.append(s)
        except Exception:
            self.close()
            raise
        self._update_listening()

    def close(self) -> None:
        for s in self.socks:
            try:
                self.sel.unregister(s)
            except (KeyError, ValueError):
                pass
            s.close()
        self.socks = []
        self.sel.close()

    def address(self, i: int) -> tuple[str, int]:
        return self.socks[i].getsockname()

    # ---- receiving --------------------------------------------------------------------------------
    def serve(self, timeout: float) -> None:
        """Wait up to `timeout` s for datagrams and hand them to the emulation."""
        events = self.sel.select(timeout)
        if not events:
            self._deliver_delayed()
            return
        wall = self.wall()
        emu = self.emu
        for key, _ in events:
            s, i = key.fileobj, key.data
            if not isinstance(i, int):
                key.data()
                continue
            for _ in range(64):
                try:
                    data, addr = s.recvfrom(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                self.rx_datagrams += 1
                peers = self.peers[i]
                if addr not in peers:
                    peers[addr] = wall
                    emu.listening[i] = True
                else:
                    peers[addr] = wall
                imp = self.imp_in[i]
                if imp is None:
                    emu.receive(i, data, wall)
                else:
                    for delay in imp.fate():
                        if delay <= 0:
                            emu.receive(i, data, wall)
                        else:
                            self._delay(wall + delay, ("in", i, data))
        self._deliver_delayed()

    def add_reader(self, sock, callback) -> None:
        self.sel.register(sock, selectors.EVENT_READ, callback)

    # ---- sending ----------------------------------------------------------------------------------
    def send(self, outputs) -> None:
        wall = self.wall()
        gcs, timeout = self.gcs, self.peer_timeout
        for i, data in outputs:
            s = self.socks[i]
            peers = self.peers[i]
            imp = self.imp_out[i]
            stale = None
            for addr, seen in peers.items():
                if wall - seen > timeout:
                    stale = (stale or []) + [addr]
                    continue
                self._send1(s, imp, data, addr, wall)
            if gcs is not None:
                self._send1(s, imp, data, gcs, wall)
            if stale:
                for a in stale:
                    del peers[a]
                if not peers and gcs is None:
                    self.emu.listening[i] = False

    def _send1(self, s, imp, data, addr, wall) -> None:
        if imp is None:
            self._sendto(s, data, addr)
            return
        for delay in imp.fate():
            if delay <= 0:
                self._sendto(s, data, addr)
            else:
                self._delay(wall + delay, ("out", s, data, addr))

    def _sendto(self, s, data, addr) -> None:
        try:
            s.sendto(data, addr)
            self.tx_datagrams += 1
        except (BlockingIOError, InterruptedError):
            pass                       # a full socket buffer drops, as a radio would
        except OSError:
            pass                       # e.g. ICMP port unreachable from a peer that went away

    # ---- delayed datagrams ------------------------------------------------------------------------
    def _delay(self, due: float, item) -> None:
        self._dseq += 1
        heapq.heappush(self._delayed, (due, self._dseq, item))

    def next_delayed(self) -> float | None:
        return self._delayed[0][0] if self._delayed else None

    def _deliver_delayed(self) -> None:
        if not self._delayed:
            return
        wall = self.wall()
        while self._delayed and self._delayed[0][0] <= wall:
            _, _, item = heapq.heappop(self._delayed)
            if item[0] == "in":
                self.emu.receive(item[1], item[2], wall)
            else:
                self._sendto(item[1], item[2], item[3])

    def _update_listening(self) -> None:
        always = self.gcs is not None
        for i in range(self.emu.n):
            self.emu.listening[i] = always or bool(self.peers[i])
