"""How many emulated autopilots one core serves, and how fast time can run.

Real time at the default rates (HEARTBEAT 1 Hz, GLOBAL_POSITION_INT 5 Hz, SYS_STATUS, MISSION_CURRENT,
ATTITUDE 1 Hz) for 250 vehicles (one MAVLink network) and 1000 (four networks, base ports 250 apart):
the emulator's CPU share of one core (process CPU time over wall time; the receiver runs in another
process), messages and datagrams per second actually sent, and how far sim time lagged. Then the best
time acceleration for 10 and 100 vehicles (clock unpaced). Every vehicle has a live peer: a receiver
subprocess that sends one HEARTBEAT to each vehicle port and counts what comes back.

    .venv/bin/python bench/emulator_scale.py [--seconds 10] [--quick]

Targets (issue #4): 250 real time < 15% of a core; 1000 < 50%; >= 100x real time for 10 vehicles.
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import textwrap
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from emulator import Emulator, EmulatorConfig, RealClock, grid  # noqa: E402

RECEIVER = textwrap.dedent("""
    import socket, sys, time, os
    os.environ["MAVLINK20"] = "1"
    from pymavlink.dialects.v20 import common as M
    ports = [int(p) for p in sys.argv[1].split(",")]
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    s.bind(("127.0.0.1", 0))
    mav = M.MAVLink(None, 255, 190)
    hb = M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav)
    for p in ports:
        s.sendto(hb, ("127.0.0.1", p))
    print("ready", flush=True)
    s.settimeout(0.5)
    n = nbytes = 0
    last_hb = time.monotonic()
    end = time.monotonic() + float(sys.argv[2])
    while time.monotonic() < end:
        try:
            d = s.recv(65536)
            n += 1; nbytes += len(d)
        except socket.timeout:
            pass
        if time.monotonic() - last_hb > 5:          # stay a live peer, as a GCS would
            last_hb = time.monotonic()
            for p in ports:
                s.sendto(hb, ("127.0.0.1", p))
    print(n, nbytes, flush=True)
""")


def run(n: int, speed: float, seconds: float, batch: bool = True) -> dict:
    nets = math.ceil(n / 250)
    cfg = EmulatorConfig(vehicles=grid(n), base_ports=(0,) * nets, batch=batch)
    emu = Emulator(cfg, clock=RealClock(speed))
    emu.start()
    try:
        ports = ",".join(str(emu.address(v.sysid, v.network)[1]) for v in cfg.vehicles)
        rx = subprocess.Popen([sys.executable, "-c", RECEIVER, ports, str(seconds + 6)], stdout=subprocess.PIPE,
                              text=True)
        assert rx.stdout.readline().strip() == "ready"
        time.sleep(1.5)                                   # every vehicle has seen its peer
        frames0 = emu.call(lambda e: e.stats["tx_frames"])
        dg0, sim0 = emu.net.tx_datagrams, emu.sim_time
        w0, c0 = time.monotonic(), time.process_time()
        time.sleep(seconds)
        w1, c1 = time.monotonic(), time.process_time()
        frames1 = emu.call(lambda e: e.stats["tx_frames"])
        dg1, sim1 = emu.net.tx_datagrams, emu.sim_time
    finally:
        emu.stop()
    rx.wait(30)
    wall = w1 - w0
    return {"n": n, "networks": nets, "cpu": (c1 - c0) / wall, "msgs": (frames1 - frames0) / wall,
            "datagrams": (dg1 - dg0) / wall, "accel": (sim1 - sim0) / wall, "error": emu.error}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0, help="measurement window per row (default 10)")
    ap.add_argument("--quick", action="store_true", help="3 s windows")
    a = ap.parse_args()
    secs = 3.0 if a.quick else a.seconds
    print(f"emulator scale, {secs:g} s windows, {os.cpu_count()} cores (shared), Python {sys.version.split()[0]}")
    print()
    print("real time, default rates          vehicles  networks  CPU % of 1 core  msgs/s   datagrams/s  sim/wall")
    rows = [(250, True, 15.0), (1000, True, 50.0), (250, False, None), (1000, False, None)]
    ok = True
    for n, batch, target in rows:
        r = run(n, 1.0, secs, batch)
        label = "batched (one datagram per tick)" if batch else "one datagram per message"
        verdict = "" if target is None else ("  target < %g%%: %s" % (target, "met" if r["cpu"] * 100 < target
                                                                         else "MISSED"))
        ok &= target is None or r["cpu"] * 100 < target
        print(f"  {label:33s}{r['n']:8d}{r['networks']:10d}{r['cpu'] * 100:14.1f}{r['msgs']:11.0f}"
              f"{r['datagrams']:13.0f}{r['accel']:10.3f}{verdict}")
    print()
    print("best time acceleration (unpaced)   vehicles  sim s per wall s  msgs/s   CPU % of 1 core")
    for n, target in ((10, 100.0), (100, None)):
        r = run(n, math.inf, secs)
        verdict = "" if target is None else ("  target >= %gx: %s" % (target, "met" if r["accel"] >= target
                                                                      else "MISSED"))
        ok &= target is None or r["accel"] >= target
        print(f"  {'':33s}{r['n']:8d}{r['accel']:16.1f}x{r['msgs']:10.0f}{r['cpu'] * 100:14.1f}{verdict}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
