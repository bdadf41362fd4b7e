"""A UDP relay between one ground station and one vehicle that keeps every datagram the GCS sent (the
capture an eavesdropper on the radio link would make)."""
from __future__ import annotations

import selectors
import socket
import threading


class Tap:
    def __init__(self, vehicle: tuple[str, int]):
        self.vehicle = vehicle
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.port = self.front.getsockname()[1]
        self.gcs: tuple[str, int] | None = None
        self.captured: list[bytes] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="udp-tap", daemon=True)

    def start(self) -> "Tap":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.front.close()
        self.back.close()

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.front, selectors.EVENT_READ)
        sel.register(self.back, selectors.EVENT_READ)
        try:
            while not self._stop.is_set():
                for key, _ in sel.select(0.05):
                    try:
                        data, addr = key.fileobj.recvfrom(65536)
                    except OSError:
                        continue
                    if key.fileobj is self.front:
                        self.gcs = addr
                        self.captured.append(data)
                        self.back.sendto(data, self.vehicle)
                    elif self.gcs is not None:
                        self.front.sendto(data, self.gcs)
        finally:
            sel.close()
