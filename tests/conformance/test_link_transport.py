"""Transport adapters: TCP as well as UDP, malformed frames counted and dropped, signing rejects strangers."""
import socket
import time

from swarmlink.mavlink.gcs import Gcs
from swarmlink.mavlink.items import MissionItem, mavlink as M
from swarmlink.mavlink.transport import Connection, TransportError
from vehicle_shell import VehicleShell

import pytest


def test_tcp_round_trip():
    shell = VehicleShell(heartbeat_interval=0.2, tcp=True).start()
    try:
        with Gcs(shell.address) as g:
            g.connect(5)
            its = [MissionItem(k, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, x=470000000 + k, y=80000000, z=10.0)
                   for k in range(50)]
            assert g.upload(its).ok
            r, got = g.download()
            assert r.ok and got == tuple(its)
    finally:
        shell.stop()


def _udp_pair():
    rx = Connection("udpin:127.0.0.1:0", 1, 1)
    port = rx.conn.port.getsockname()[1]
    return rx, port


def _recv_all(conn, n, timeout=3.0):
    got, end = [], time.monotonic() + timeout
    while len(got) < n and time.monotonic() < end:
        got += conn.receive(0.02)
    return got


def test_bad_data_counted_and_dropped():
    rx, port = _udp_pair()
    tx = Connection(f"udpout:127.0.0.1:{port}", 255, 190)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        good = M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
        frame = bytearray(good.pack(M.MAVLink(None, 255, 190)))
        frame[-1] ^= 0xFF                                  # broken CRC
        raw.sendto(bytes(frame), ("127.0.0.1", port))
        raw.sendto(b"\xfd\x09garbage-not-mavlink", ("127.0.0.1", port))
        tx.send(good)
        got = _recv_all(rx, 1)
        assert [m.get_type() for m in got] == ["HEARTBEAT"] and rx.bad_data >= 1
    finally:
        raw.close()
        tx.close()
        rx.close()


def test_signing_rejects_unsigned_and_wrong_key():
    key = bytes(range(32))
    rx = Connection("udpin:127.0.0.1:0", 1, 1, signing_key=key)
    port = rx.conn.port.getsockname()[1]
    plain = Connection(f"udpout:127.0.0.1:{port}", 255, 190)
    wrong = Connection(f"udpout:127.0.0.1:{port}", 254, 190, signing_key=bytes(32))
    right = Connection(f"udpout:127.0.0.1:{port}", 253, 190, signing_key=key)
    try:
        for c in (plain, wrong, right):
            c.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        got = _recv_all(rx, 1)
        time.sleep(0.1)
        got += rx.receive(0.05)
        assert [m.get_srcSystem() for m in got] == [253] and rx.bad_data == 2
    finally:
        for c in (plain, wrong, right, rx):
            c.close()


def test_bad_address_is_a_clear_error():
    with pytest.raises(TransportError, match="cannot open"):
        Connection("udpout:127.0.0.1:notaport")
    with pytest.raises(TransportError, match="cannot open"):
        Connection("/dev/does-not-exist-serial")
