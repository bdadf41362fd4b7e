"""Watch a live run's status from outside: the longest gap between two FleetStatus publications, the
run's answer to a status question, and any UAV reported lost, until the run ends.

It joins the run's bus as `swarm status` does (through the live-run file in the user's runtime
directory, groundstation.liverun, or --zenoh-connect). Every --ask s it asks the run's status queryable
(what `swarm status` asks first) and times the reply, keeping the age the reply gives its table; every
--every s it also times one `swarm status --json` as a user would run it (`python -m groundstation` of
this interpreter and this tree: process start, imports, joining the bus included).

Usage: .venv/bin/python bench/status_probe.py [--zenoh-connect ENDPOINT --mission NAME] [--every 10] [--ask 1]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--zenoh-connect")
    ap.add_argument("--mission")
    ap.add_argument("--every", type=float, default=10.0, help="wall s between timed `swarm status` runs")
    ap.add_argument("--ask", type=float, default=1.0, help="wall s between two questions to the run's queryable")
    ap.add_argument("--wait", type=float, default=600.0, help="wall s to wait for the run to start")
    a = ap.parse_args()
    from groundstation import liverun
    from groundstation.fleet.messages import FleetStatus, status_key
    from swarmlink.bus import Bus
    from swarmlink.bus.config import BusConfig
    end = time.monotonic() + a.wait
    live = None
    while a.zenoh_connect is None and live is None:
        try:
            live = liverun.find(a.mission)
        except liverun.LiveRunError:
            if time.monotonic() > end:
                sys.exit("no live run")
            time.sleep(0.5)
    endpoint = a.zenoh_connect or live["endpoint"]
    mission = a.mission or live["mission"]
    bus = Bus.open(BusConfig.client(endpoint), name="probe")
    lock = threading.Lock()
    st = {"last": None, "gap": 0.0, "gap_at": 0.0, "n": 0, "lost": {}, "time": 0.0, "done": 0, "state": ""}

    def on(key, m):
        now = time.monotonic()
        with lock:
            if st["last"] is not None and st["state"] != "finished" and now - st["last"] > st["gap"]:
                st["gap"], st["gap_at"] = now - st["last"], m.time
            st["last"], st["n"], st["time"], st["done"], st["state"] = now, st["n"] + 1, m.time, \
                m.targets_completed, m.state
            for r in m.rows:
                link, uav = (r["link"], r["uav"]) if isinstance(r, dict) else (r.link, r.uav)
                if link == "lost" and uav not in st["lost"]:
                    st["lost"][uav] = m.time
    sub = bus.subscribe(status_key(mission), on, types=(FleetStatus,))
    cli, next_cli = [], time.monotonic() + 5.0
    asked = []                 # (reply s or None when none came within 5 s, age s of the table)
    next_ask = time.monotonic()
    swarm = [sys.executable, "-m", "groundstation"]
    try:
        while True:
            time.sleep(0.1)
            with lock:
                fin = st["state"] == "finished" or (st["last"] is not None and time.monotonic() - st["last"] > 30)
            if fin:
                break
            if time.monotonic() >= next_ask:
                asked.append(ask(bus, status_key(mission), FleetStatus))
                next_ask = time.monotonic() + a.ask
            if time.monotonic() >= next_cli:
                t0 = time.monotonic()
                r = subprocess.run(swarm + ["status", "--json", "--zenoh-connect", endpoint, "--mission", mission],
                                   capture_output=True, text=True, timeout=30)
                age = _age_of(r.stdout)
                cli.append((time.monotonic() - t0, r.returncode))
                next_cli = time.monotonic() + a.every
                replies = [x[0] for x in asked if x[0] is not None]
                with lock:
                    print(f"t={st['time']:7.1f} done {st['done']:4d}  status gap max {st['gap']:.2f} s  "
                          f"queryable reply max {max(replies, default=0):.3f} s ({len(asked) - len(replies)} "
                          f"unanswered)  swarm status {cli[-1][0]:.2f} s rc {cli[-1][1]} age {age}  "
                          f"lost {st['lost']}", flush=True)
    finally:
        sub.close()
        bus.close()
    replies = sorted(x[0] for x in asked if x[0] is not None)
    ages = sorted(x[1] for x in asked if x[1] is not None)
    print(f"\nstatus messages {st['n']}, longest gap between two {st['gap']:.2f} s (at mission t={st['gap_at']:.1f}); "
          f"queryable asked {len(asked)} times: unanswered {len(asked) - len(replies)}, reply median "
          f"{_q(replies, 0.5):.3f} s, max {_q(replies, 1.0):.3f} s, table age median {_q(ages, 0.5):.2f} s, "
          f"max {_q(ages, 1.0):.2f} s; `swarm status` runs: {len(cli)}, median {_q(sorted(c[0] for c in cli), 0.5):.2f}"
          f" s, slowest {max([c[0] for c in cli], default=0):.2f} s, failed {sum(1 for c in cli if c[1] != 0)}; "
          f"UAVs reported lost: {st['lost'] or 'none'}")


def ask(bus, key: str, kind) -> tuple[float | None, float | None]:
    """One get to the run's status queryable: (wall s to the reply, the age it gives its table)."""
    import queue
    got: queue.SimpleQueue = queue.SimpleQueue()
    t0 = time.monotonic()
    bus.ask(key, lambda _k, _m, att: got.put((time.monotonic() - t0, att)), timeout=5.0, types=(kind,))
    try:
        s, att = got.get(timeout=5.0)
    except queue.Empty:
        return None, None
    try:
        return s, float(att.decode())
    except ValueError:
        return s, None


def _age_of(stdout: str):
    try:
        return json.loads(stdout.strip().splitlines()[-1]).get("age_s")
    except (ValueError, IndexError):
        return None


def _q(xs: list[float], q: float) -> float:
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else 0.0


if __name__ == "__main__":
    main()
