"""Fleet runtime benchmark: time from `swarm run` to all vehicles flying, and the demo's wall time.

1. Start-up with 5, 50 and 250 vehicles (one target each, generous deadlines, real time x1): the
   whole `swarm run` path (plan, emulator, one agent per UAV, Zenoh hub, recorder, connect, parallel
   upload, verification by download, GUIDED + arm + take-off) until every vehicle is armed and off
   the ground ("flying"), then AUTO on all ("started"); the run is stopped right after. Phase times
   are wall seconds since the command started.
   Then, with --fly S, S more seconds of flight: the run loop's round lateness (how late each status
   round, due every 0.25 s, comes: p50 / p99 / max), the ground station process's CPU share (with its
   recorder and the live server; the emulator and agents are child processes), and --viewer runs every size
   twice, without and with a Foxglove viewer connected to `--foxglove` (a separate process that
   subscribes to every channel and reads all: the costliest viewer), side by side; --rounds N repeats
   that N times (the order alternating) and prints every round, then the medians and with / without.
2. `swarm run missions/demo.toml --speed 20`: its wall time and result (the CLI in a subprocess).

Usage: .venv/bin/python bench/fleet.py [--sizes 5,50,250] [--no-demo] [--no-agents] [--emulator auto|process|thread]
       [--agents auto|process|thread] [--fly S] [--viewer] [--rounds N]
Targets (issue 6): all flying in < 5 s for 250 vehicles; the demo at x20 in < 60 s. Issue 17: with a
viewer, start-up and round lateness within 10% of the run without one.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import socket
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def scenario(n: int, reach: float = 0.0):
    """n UAVs on a grid, one target each 10 m (+ `reach`) east of it: with --fly the targets are far
    enough that nobody finishes while the round lateness is measured."""
    from groundstation import scenario as sc
    side = math.ceil(math.sqrt(n))
    lines = ['[mission]', f'name = "bench{n}"', 'origin = { lat = 47.397742, lon = 8.545594, alt = 488.0 }', '',
             '[[uav_type]]', 'name = "quad"', 'cruise_speed = 10.0', 'max_accel = 2.5', 'detect = 3.0',
             'handle = 4.0', 'assess = 3.0']
    for i in range(n):
        x, y = (i % side) * 20.0, (i // side) * 20.0
        lines += ['', '[[uav]]', f'id = {i + 1}', 'type = "quad"', f'start = [{x}, {y}, 20.0]']
        lines += ['', '[[target]]', f'id = {i + 1}', f'position = [{x + 10.0 + reach}, {y + 5.0}, 25.0]',
                  'deadline = 600.0']
    return sc.loads("\n".join(lines) + "\n", f"bench{n}.toml")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def viewer_main(url: str) -> None:
    """A Foxglove viewer (foxglove.sdk.v1): subscribe to every channel as it is advertised, read all;
    print the messages received and its own CPU s when the server closes (it shares the machine's
    cores with the run: its CPU is taken from the emulator, the agents and the ground station)."""
    import websockets.sync.client as wsc
    end = time.monotonic() + 300
    while True:
        try:
            cm = wsc.connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=5, max_size=None)
            break
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.1)
    n, sid = 0, 0
    with cm as ws:
        try:
            while True:
                m = ws.recv()
                if isinstance(m, str):
                    d = json.loads(m)
                    if d.get("op") == "advertise":
                        subs = [{"id": sid + 1 + k, "channelId": c["id"]} for k, c in enumerate(d["channels"])]
                        sid += len(subs)
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                else:
                    n += 1
        except Exception:                   # the server closed: the run is over
            pass
    print(n, f"{cpu():.2f}", flush=True)


def cpu() -> float:
    """CPU s of this process: the ground station, its recorder and the live server (the emulator and
    the agents are child processes past 16 vehicles, the viewer is one)."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


def startup(n: int, agents: bool, emulator: str = "auto", agent_mode: str = "auto", fly_s: float = 0.0,
            viewer: bool = False) -> dict:
    from groundstation.fleet.run import RunInfo, RunOptions, fly
    s = scenario(n, reach=10.0 * (fly_s + 60.0) if fly_s > 0 else 0.0)
    info = RunInfo()
    marks, rounds = {}, []
    port = free_port() if viewer else 8765
    view = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--as-viewer", f"ws://localhost:{port}"],
                            stdout=subprocess.PIPE, text=True) if viewer else None
    t0 = time.monotonic()

    def on_fleet(f):
        marks["fleet"] = time.monotonic() - t0

    def on_status(f):
        now = time.monotonic()
        if f.state == "flying" and "started" in f.timeline:
            if "flight" not in marks:
                marks["flight"], marks["cpu"] = now, cpu()
            else:
                rounds.append(now - marks["last"])
            if now - marks["flight"] >= fly_s:
                marks["cpu"] = (cpu() - marks["cpu"]) / max(now - marks["flight"], 1e-9)
                f.stop_requested = True
        marks["last"] = now
    try:
        with tempfile.TemporaryDirectory() as d:
            fly(s, RunOptions(speed=1.0, record=os.path.join(d, "b.mcap"), live_file=False, plan_iterations=2000,
                              agents=agents, emulator=emulator, agent_mode=agent_mode, foxglove=viewer,
                              foxglove_port=port),
                info=info, on_fleet=on_fleet, on_status=on_status)
    except BaseException:
        if view is not None:                # the run did not start: its viewer goes with it
            view.kill()
            view.wait()
        raise
    f = info.fleet
    base = marks["fleet"]
    row = {"vehicles": n, "ready": base}
    row.update({k: base + v for k, v in f.timeline.items()})
    row["shutdown"] = time.monotonic() - t0
    from groundstation.fleet.options import FleetOptions
    period = FleetOptions().status_period
    late = [max(0.0, r - period) * 1000 for r in rounds]
    row.update(late_p50=pct(late, 0.5), late_p99=pct(late, 0.99), late_max=max(late, default=float("nan")),
               cpu_share=marks["cpu"] if fly_s > 0 and isinstance(marks.get("cpu"), float) else float("nan"))
    if view is not None:
        out, _ = view.communicate(timeout=60)
        got = (out.split() + ["0", "nan"])[:2]
        row["viewer_messages"], row["viewer_cpu"] = int(got[0]), float(got[1])    # its messages, its CPU s
    return row


def median(xs: list[float]) -> float:
    xs = sorted(x for x in xs if x == x)
    if not xs:
        return float("nan")
    m = len(xs) // 2
    return xs[m] if len(xs) % 2 else (xs[m - 1] + xs[m]) / 2


def summary(n: int, rows: dict[bool, list[dict]], keys: list[str]) -> None:
    """The medians of every round without and with a viewer, and with / without (issue 17: within 10%)."""
    print(f"{n} vehicles, medians of {len(rows[False])} rounds without / {len(rows[True])} with a viewer:")
    for k in keys:
        a, b = (median([r.get(k, float("nan")) for r in rows[v]]) for v in (False, True))
        ratio = f"{100 * (b / a - 1):+.1f}%" if rows[True] and a == a and a > 0 else ""
        print(f"  {k:>10}: {a:10.2f} {b:10.2f}  {ratio}")


def demo() -> dict:
    with tempfile.TemporaryDirectory() as d:
        t = time.monotonic()
        p = subprocess.run([os.path.join(ROOT, ".venv", "bin", "swarm"), "run",
                            os.path.join(ROOT, "missions", "demo.toml"),
                            "--speed", "20", "--json", "--record", os.path.join(d, "demo.mcap")],
                           capture_output=True, text=True, cwd=d, timeout=300)
        wall = time.monotonic() - t
    if p.returncode != 0:
        raise SystemExit(f"swarm run failed: {p.stderr[-2000:]}")
    r = json.loads(p.stdout.strip().splitlines()[-1])
    return {"wall_s": wall, **r}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="5,50,250")
    ap.add_argument("--no-demo", action="store_true")
    ap.add_argument("--no-agents", action="store_true", help="start-up without the per-UAV agents")
    ap.add_argument("--emulator", choices=("auto", "process", "thread"), default="auto",
                    help="where the emulator runs (default auto: a child process past 16 vehicles)")
    ap.add_argument("--agents", choices=("auto", "process", "thread"), default="auto", dest="agent_mode",
                    help="where the agents run (default auto: a child process past 16 vehicles)")
    ap.add_argument("--fly", type=float, default=0.0, metavar="S",
                    help="fly S s after all started: the run loop's round lateness and CPU share")
    ap.add_argument("--viewer", action="store_true",
                    help="each size twice: without and with a Foxglove viewer on `--foxglove`")
    ap.add_argument("--rounds", type=int, default=1, metavar="N",
                    help="N rounds of each size (with --viewer: without and with, the order alternating), "
                         "every round printed, then the medians")
    ap.add_argument("--as-viewer", metavar="URL", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.as_viewer:
        viewer_main(a.as_viewer)
        return
    cols = ["ready", "connected", "uploaded", "verified", "take_off_accepted", "flying", "started"]
    print("Start-up, wall seconds since `swarm run` began (ready = plan + emulator + agents + hub + recorder):")
    extra = ["late_p50", "late_p99", "late_max", "cpu_share"] if a.fly > 0 else []
    print(f"{'vehicles':>8} {'round':>5} {'viewer':>7} " + " ".join(f"{c:>17}" for c in cols)
          + "".join(f"{c + (' ms' if c.startswith('late') else ''):>14}" for c in extra)
          + (f"{'viewer msgs':>13}{'viewer CPU s':>13}" if a.viewer else ""))
    for n in [int(x) for x in a.sizes.split(",") if x]:
        rows: dict[bool, list[dict]] = {False: [], True: []}
        for k in range(a.rounds):
            order = (False, True) if k % 2 == 0 else (True, False)    # ABBA: neither goes first every round
            for viewer in (order if a.viewer else (False,)):
                try:
                    r = startup(n, not a.no_agents, a.emulator, a.agent_mode, a.fly, viewer)
                except Exception as e:          # a run that did not start (e.g. a timed-out phase under load)
                    print(f"{n:>8} {k + 1:>5} {'yes' if viewer else 'no':>7} failed: {e}", flush=True)
                    continue
                rows[viewer].append(r)
                print(f"{n:>8} {k + 1:>5} {'yes' if viewer else 'no':>7} "
                      + " ".join(f"{r.get(c, float('nan')):>17.2f}" for c in cols)
                      + "".join(f"{r[c]:>14.1f}" if c != "cpu_share" else f"{100 * r[c]:>13.0f}%" for c in extra)
                      + (f"{r.get('viewer_messages', 0):>13}{r.get('viewer_cpu', float('nan')):>13.1f}" if viewer
                         else (" " * 26 if a.viewer else "")),
                      flush=True)
        if a.rounds > 1 or a.viewer:
            summary(n, rows, ["flying", "started"] + extra[:3])
    if not a.no_demo:
        d = demo()
        print(f"\n`swarm run missions/demo.toml --speed 20`: {d['wall_s']:.1f} s wall (process), run wall_time_s "
              f"{d['wall_time_s']:.1f}, sim {d['sim_time_s']:.1f} s, {d['targets_completed']}/{d['targets']} done, "
              f"{d['late_targets']} late, {d['collaborations_granted']} collaborations, "
              f"{d['messages_recorded']} messages recorded")


if __name__ == "__main__":
    main()
