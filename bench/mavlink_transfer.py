"""Mission upload throughput: 500 items to one vehicle over UDP loopback, clean and through a lossy relay
(10/20/30% of datagrams dropped each way), our MissionClient beside MAVSDK 4.x's own client, same vehicle.

The vehicle is tests/conformance/vehicle_shell.py (our MissionServer) in its own process, re-requesting a
missing item after 10 ms (up to 100 times) so that the vehicle is the same for every client; the relay
is its own process too.  Our client runs twice: with the spec defaults (1.5 s / 0.25 s per item, 5
retries) and tuned for loopback (60 ms / 10 ms, 25 retries).  MAVSDK runs with its defaults.
Prints a table; target: 500 items in < 0.1 s on clean loopback.

    .venv/bin/python bench/mavlink_transfer.py [--items 500] [--runs 3]
"""
from __future__ import annotations

import argparse
import asyncio
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from swarmlink.mavlink.gcs import Gcs  # noqa: E402
from swarmlink.mavlink.items import MissionItem, mavlink as M  # noqa: E402

SHELL = ROOT / "tests" / "conformance" / "vehicle_shell.py"
RELAY = ROOT / "tests" / "conformance" / "lossy_relay.py"


def spawn(script: Path, *args) -> tuple[subprocess.Popen, int]:
    env = {**os.environ, "PYTHONPATH": f"{ROOT}:{script.parent}"}
    p = subprocess.Popen([sys.executable, str(script), *map(str, args)], stdout=subprocess.PIPE, text=True, env=env)
    return p, int(p.stdout.readline())


def items(n):
    return [MissionItem(seq=k, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=16, current=int(k == 0),
                        x=473977420 + 50 * k, y=85455940, z=30.0) for k in range(n)]


def ours(port: int, n: int, runs: int, tuned: bool):
    kw = dict(timeout=0.06, item_timeout=0.01, retries=25) if tuned else {}
    out = []
    with Gcs(f"udpout:127.0.0.1:{port}", **kw) as g:
        g.connect(10)
        for _ in range(runs):
            t = time.perf_counter()
            r = g.upload(items(n), limit=120)
            out.append((time.perf_counter() - t, r.ok, r.message))
    return out


def mavsdk(port: int, n: int, runs: int):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionItem as SdkItem, MissionRawAsync

    async def main():
        res = []
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
            await sdk.add_any_connection(f"udpout://127.0.0.1:{port}")
            system = await sdk.first_autopilot(timeout_s=15)
            mr = MissionRawAsync(system)
            its = [SdkItem(i.seq, i.frame, i.command, i.current, 1, 0.0, 0.0, 0.0, 0.0, i.x, i.y, i.z, 0)
                   for i in items(n)]
            for _ in range(runs):
                t = time.perf_counter()
                try:
                    await asyncio.wait_for(mr.upload_mission(its), 120)
                    res.append((time.perf_counter() - t, True, ""))
                except Exception as e:  # a failed transfer is a table entry, not a crash
                    res.append((time.perf_counter() - t, False, str(e).split(";")[0]))
        return res
    return asyncio.run(main())


def cell(results, n):
    ok = [t for t, good, _ in results if good]
    fails = len(results) - len(ok)
    if not ok:
        return f"failed ({results[0][2][:28]})"
    t = statistics.median(ok)
    return f"{t:7.3f} s {n / t:8.0f}/s" + (f" ({fails} failed)" if fails else "")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--items", type=int, default=500)
    ap.add_argument("--runs", type=int, default=3, help="uploads per cell on clean loopback (1 under loss)")
    ap.add_argument("--losses", default="0,0.1,0.2,0.3")
    ap.add_argument("--no-mavsdk", action="store_true")
    a = ap.parse_args()
    try:
        import mavsdk as _  # noqa: F401
        have_mavsdk = not a.no_mavsdk
    except ImportError:
        have_mavsdk = False
    shell, vport = spawn(SHELL, 0, "--item-timeout", 0.01, "--retries", 100)
    rows = []
    try:
        for loss in (float(x) for x in a.losses.split(",")):
            relay, port = (None, vport) if loss == 0 else spawn(RELAY, vport, "--loss", loss, "--seed", 1)
            runs = a.runs if loss == 0 else 1
            try:
                row = [f"{loss:4.0%}", cell(ours(port, a.items, runs, False), a.items),
                       cell(ours(port, a.items, runs, True), a.items)]
                row.append(cell(mavsdk(port, a.items, runs), a.items) if have_mavsdk else "n/a")
            finally:
                if relay:
                    relay.terminate()
                    relay.wait(5)
            rows.append(row)
            print(f"  loss {row[0]} done", file=sys.stderr)
    finally:
        shell.terminate()
        shell.wait(5)
    heads = ["loss each way", "swarm (spec defaults)", "swarm (loopback-tuned)", "MAVSDK 4.x (defaults)"]
    w = [max(len(h), *(len(r[k]) for r in rows)) for k, h in enumerate(heads)]
    print(f"Mission upload, {a.items} items, UDP loopback, vehicle = our MissionServer (own process)")
    print("  ".join(h.ljust(w[k]) for k, h in enumerate(heads)))
    for r in rows:
        print("  ".join(c.ljust(w[k]) for k, c in enumerate(r)))
    clean = [r for r in rows if r[0].strip() == "0%"]
    if clean:
        print(f"target: {a.items} items < 0.1 s on clean loopback -> swarm {clean[0][1].split(' s')[0].strip()} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
