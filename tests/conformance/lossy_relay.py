"""A UDP relay on loopback that drops, duplicates and reorders datagrams in both directions (seeded).

    relay = LossyRelay(vehicle_port, loss=0.3, dup=0.05, jitter=0.004, seed=1).start()
    relay.address -> "udpout:127.0.0.1:PORT" for the ground station; relay.stop()

Datagrams from the ground station go to 127.0.0.1:vehicle_port, answers go back to whoever last sent.
Reordering comes from a random per-datagram delay in [0, jitter) seconds. `tap(data, to_vehicle)` sees
every datagram before the draw (a test cuts the link at a chosen message by setting `loss` there).
"""
from __future__ import annotations

import heapq
import random
import select
import socket
import threading
import time


class LossyRelay:
    def __init__(self, vehicle_port: int, *, loss: float = 0.3, dup: float = 0.05, jitter: float = 0.004,
                 seed: int = 0, tap=None):
        self.vehicle = ("127.0.0.1", vehicle_port)
        self.loss, self.dup, self.jitter, self.tap = loss, dup, jitter, tap
        self.rng = random.Random(seed)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.port = self.front.getsockname()[1]
        self.address = f"udpout:127.0.0.1:{self.port}"
        self.gcs = None
        self.stats = {"forwarded": 0, "dropped": 0, "duplicated": 0}
        self._q: list = []
        self._n = 0
        self._stop = threading.Event()
        self._thread = None

    def start(self) -> "LossyRelay":
        self._thread = threading.Thread(target=self._run, name="lossy-relay", daemon=True)
        self._thread.start()
        return self

    def _schedule(self, sock, data, dest, now):
        if self.tap is not None:
            self.tap(data, dest == self.vehicle)
        if self.rng.random() < self.loss:
            self.stats["dropped"] += 1
            return
        copies = 2 if self.rng.random() < self.dup else 1
        self.stats["duplicated"] += copies - 1
        for _ in range(copies):
            self._n += 1
            heapq.heappush(self._q, (now + self.rng.random() * self.jitter, self._n, sock, data, dest))

    def _run(self):
        while not self._stop.is_set():
            now = time.monotonic()
            while self._q and self._q[0][0] <= now:
                _, _, sock, data, dest = heapq.heappop(self._q)
                try:
                    sock.sendto(data, dest)
                    self.stats["forwarded"] += 1
                except OSError:
                    pass
            wait = max(0.0, min(0.01, self._q[0][0] - now)) if self._q else 0.01
            ready, _, _ = select.select([self.front, self.back], [], [], wait)
            now = time.monotonic()
            for s in ready:
                try:
                    data, addr = s.recvfrom(65536)
                except OSError:
                    continue
                if s is self.front:
                    self.gcs = addr
                    self._schedule(self.back, data, self.vehicle, now)
                elif self.gcs is not None:
                    self._schedule(self.front, data, self.gcs, now)

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(5)
        self.front.close()
        self.back.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


if __name__ == "__main__":  # pragma: no cover  (the bench runs one as its own process)
    import argparse
    ap = argparse.ArgumentParser(description="lossy UDP relay to 127.0.0.1:VEHICLE_PORT; prints its own port")
    ap.add_argument("vehicle_port", type=int)
    ap.add_argument("--loss", type=float, default=0.3)
    ap.add_argument("--dup", type=float, default=0.0)
    ap.add_argument("--jitter", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    r = LossyRelay(a.vehicle_port, loss=a.loss, dup=a.dup, jitter=a.jitter, seed=a.seed)
    print(r.port, flush=True)
    try:
        r._run()
    except KeyboardInterrupt:
        pass
