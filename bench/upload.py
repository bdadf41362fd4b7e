"""Mission upload through bad links, against the emulator's faithful ArduCopter pacing: median and worst
time per loss rate, the client's defaults (swarmlink.mavlink.mission_client), beside MAVSDK 4.x's own.

The vehicle is `swarm emulate`'s ArduCopter personality in its own process (it re-requests a missing
item after 1 s and cancels its side after 8 s without one, as ArduPilot's MissionItemProtocol does);
the emulator's seeded impairment drops each datagram with probability LOSS each way and duplicates /
reorders 5% of them. Each vehicle has its own seeded random stream, so one emulator of `--parallel`
vehicles gives that many independent seeds; `--seeds` of them per loss rate, uploaded in parallel.

    .venv/bin/python bench/upload.py [--items 100] [--seeds 20] [--losses 0,0.1,0.2,0.3] [--no-mavsdk]
"""
from __future__ import annotations

import argparse
import asyncio
import statistics
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from emulator.config import EmulatorConfig, Impairment, grid  # noqa: E402
from emulator.process import EmulatorProcess  # noqa: E402
from swarmlink.mavlink.gcs import Gcs  # noqa: E402
from swarmlink.mavlink.items import MissionItem, mavlink as M  # noqa: E402

LIMIT = 600.0          # s: a hung upload is a failure in the table, not a hung bench


def mission(n: int) -> list[MissionItem]:
    """Home, a take-off, then waypoints: what an ArduCopter accepts."""
    out = [MissionItem(seq=0, frame=M.MAV_FRAME_GLOBAL, command=16, current=1, x=473977420, y=85455940, z=488.0),
           MissionItem(seq=1, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=22, z=30.0)]
    out += [MissionItem(seq=k, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=16, x=473977420 + 50 * k,
                        y=85455940, z=30.0) for k in range(2, n)]
    return out


def ours(address: str, sysid: int, n: int, out: list) -> None:
    t0 = time.perf_counter()
    try:
        with Gcs(address, target=(sysid, 1)) as g:
            g.connect(30)
            t0 = time.perf_counter()
            r = g.upload(mission(n), limit=LIMIT)
            took, ok, msg = time.perf_counter() - t0, r.ok, r.message
            # the vehicle holds exactly what was sent (not timed); a failure after the last item was sent
            # (ArduPilot answers a re-sent last item ERROR when only the final ACK was lost) is decided by it,
            # as `swarm mission upload` and `swarm run` decide it
            if ok or r.after_last:
                rd, got = g.download(limit=LIMIT)
                ok = rd.ok and [i.command for i in got] == [i.command for i in mission(n)]
                msg = (msg if r.ok else f"confirmed by the read-back ({msg})") if ok else \
                    f"read-back differs: {rd.message} ({msg})"
    except Exception as e:  # noqa: BLE001  a failed run is a table entry
        took, ok, msg = time.perf_counter() - t0, False, str(e)
    out.append((took, ok, msg))


def mavsdk(address: str, n: int, out: list) -> None:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionItem as SdkItem, MissionRawAsync

    async def main():
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
            await sdk.add_any_connection(address.replace("udpout:", "udpout://"))
            system = await sdk.first_autopilot(timeout_s=30)
            its = [SdkItem(i.seq, i.frame, i.command, i.current, 1, 0.0, 0.0, 0.0, 0.0, i.x, i.y, i.z, 0)
                   for i in mission(n)]
            t0 = time.perf_counter()
            try:
                await asyncio.wait_for(MissionRawAsync(system).upload_mission(its), LIMIT)
                out.append((time.perf_counter() - t0, True, ""))
            except Exception as e:  # noqa: BLE001
                out.append((time.perf_counter() - t0, False, str(e).split(";")[0]))
    asyncio.run(main())


def batch(loss: float, seed: int, k: int, n: int, client: str, dup: float, reorder: float) -> list:
    imp = Impairment(loss=loss, duplicate=dup, reorder=reorder)
    cfg = EmulatorConfig(vehicles=grid(k, family="ardupilot"), base_ports=(0,), impairment=imp, seed=seed)
    out: list = []
    with EmulatorProcess(cfg).start() as emu:
        threads = []
        for sysid in range(1, k + 1):
            host, port = emu.address(sysid)
            addr = f"udpout:{host}:{port}"
            fn = (lambda a=addr, s=sysid: ours(a, s, n, out)) if client == "ours" else \
                (lambda a=addr: mavsdk(a, n, out))
            threads.append(threading.Thread(target=fn, daemon=True))
        for t in threads:
            t.start()
        for t in threads:
            t.join(LIMIT + 60)
    return out


def cell(results) -> str:
    ok = [t for t, good, _ in results if good]
    if not results:
        return "-"
    if not ok:
        return f"0/{len(results)} ({results[0][2][:40]})"
    return f"{len(ok)}/{len(results)} median {statistics.median(ok):5.1f} s worst {max(ok):5.1f} s"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--items", type=int, default=100)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--parallel", type=int, default=10, help="vehicles (seeds) per emulator, uploaded at once")
    ap.add_argument("--losses", default="0,0.1,0.2,0.3")
    ap.add_argument("--duplicate", type=float, default=0.05)
    ap.add_argument("--reorder", type=float, default=0.05)
    ap.add_argument("--mavsdk-seeds", type=int, default=5)
    ap.add_argument("--no-mavsdk", action="store_true")
    a = ap.parse_args()
    import importlib.util
    have_mavsdk = not a.no_mavsdk and importlib.util.find_spec("mavsdk") is not None
    rows, failed = [], 0
    for li, loss in enumerate(float(x) for x in a.losses.split(",")):
        res: dict[str, list] = {"ours": [], "mavsdk": []}
        for client, seeds in (("ours", a.seeds), ("mavsdk", a.mavsdk_seeds if have_mavsdk else 0)):
            done = 0
            while done < seeds:
                k = min(a.parallel, seeds - done)
                res[client] += batch(loss, 1000 * li + done + (500 if client == "mavsdk" else 0), k, a.items,
                                     client, a.duplicate if loss else 0.0, a.reorder if loss else 0.0)
                done += k
        failed += sum(1 for _, ok, _ in res["ours"] if not ok)
        confirmed = sum(1 for _, ok, msg in res["ours"] if ok and msg.startswith("confirmed by the read-back"))
        if confirmed:
            print(f"  loss {loss:.0%}: {confirmed} upload(s) confirmed by the read-back (final ACK lost)",
                  file=sys.stderr)
        for _, ok, msg in res["ours"]:
            if not ok:
                print(f"  loss {loss:.0%}: failed: {msg}", file=sys.stderr)
        rows.append([f"{loss:4.0%}", cell(res["ours"]), cell(res["mavsdk"]) if have_mavsdk else "n/a"])
        print(f"  loss {loss:.0%} done", file=sys.stderr)
    heads = ["loss each way", "swarm (defaults)", "MAVSDK 4.x (defaults)"]
    w = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(heads)]
    print(f"Mission upload, {a.items} items, emulated ArduCopter (1 s re-request, 8 s cancel), "
          f"+{a.duplicate:.0%} duplicated, +{a.reorder:.0%} reordered under loss")
    print("  ".join(h.ljust(w[i]) for i, h in enumerate(heads)))
    for r in rows:
        print("  ".join(c.ljust(w[i]) for i, c in enumerate(r)))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
