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
   that N times (the order alternating) and prints every round, then the medians and with / without;
   --viewer-nice adds a run with the viewer process at `nice 19` (labelled so: a viewer on its own
   machine takes none of the run's CPU; both are reported). --threads prints, per round, each phase's
   CPU seconds by thread group of the ground-station process (from /proc, so foxglove-sdk's and
   Zenoh's Rust threads count too) and the viewer process's.
2. `swarm run missions/demo.toml --speed 20`: its wall time and result (the CLI in a subprocess).

Usage: .venv/bin/python bench/fleet.py [--sizes 5,50,250] [--no-demo] [--no-agents] [--emulator auto|process|thread]
       [--agents auto|process|thread] [--fly S] [--viewer [--viewer-nice]] [--rounds N] [--threads]
       [--switch-interval S]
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


PHASES = (("ready", None, "ready"), ("connect", "ready", "connected"), ("upload", "connected", "uploaded"),
          ("verify", "uploaded", "verified"), ("start", "verified", "started"), ("fly", "started", "shutdown"))
TICK = os.sysconf("SC_CLK_TCK")


def _proc_cpu(path: str) -> float:
    """utime + stime of /proc/.../stat, in s (the fields after the parenthesised name)."""
    with open(path) as f:
        s = f.read()
    f = s[s.rindex(")") + 2:].split()
    return (int(f[11]) + int(f[12])) / TICK


def _group(name: str) -> str:
    """Thread groups of the ground-station process: Python threads by their threading name, native ones
    (foxglove-sdk's and Zenoh's Rust threads) by their kernel name; SDK callbacks run on `Dummy-N`."""
    for g, prefixes in (("main", ("MainThread",)), ("recorder", ("recorder",)), ("live-pump", ("foxglove-live",)),
                        ("fg-sdk", ("tokio", "Dummy-")), ("zenoh", ("rx-", "tx-", "net-", "acc-", "app-"))):
        if name.startswith(prefixes):
            return g
    return "other"


class ThreadSampler:
    """--threads: every 0.1 s, the CPU s of each thread of this process (/proc/self/task/*/stat) and of
    the viewer process, so each start-up phase gets its CPU by thread group (py-spy cannot see the SDK's
    Rust threads; this counts them)."""

    def __init__(self, viewer_pid: int | None):
        import threading
        self.viewer_pid, self.samples, self._stop = viewer_pid, [], threading.Event()
        self._t = threading.Thread(target=self._run, name="bench-sampler", daemon=True)
        self._t.start()

    def _sample(self) -> tuple[float, dict[int, tuple[str, float]], float]:
        import threading
        names = {t.native_id: t.name for t in threading.enumerate()}
        d = {}
        for tid in os.listdir("/proc/self/task"):
            try:
                with open(f"/proc/self/task/{tid}/comm") as f:
                    comm = f.read().strip()
                d[int(tid)] = (names.get(int(tid), comm), _proc_cpu(f"/proc/self/task/{tid}/stat"))
            except OSError:                 # the thread ended meanwhile
                pass
        v = float("nan")
        if self.viewer_pid is not None:
            try:
                v = _proc_cpu(f"/proc/{self.viewer_pid}/stat")
            except OSError:
                pass
        return time.monotonic(), d, v

    def _run(self) -> None:
        while not self._stop.wait(0.1):
            self.samples.append(self._sample())

    def stop(self) -> None:
        self._stop.set()
        self._t.join()
        self.samples.append(self._sample())

    def phases(self, t0: float, row: dict) -> list[tuple[str, float, dict[str, float], float]]:
        """(phase, wall s, CPU s by thread group, viewer CPU s) for each phase of `row`."""
        def at(t: float):
            return min(self.samples, key=lambda s: abs(s[0] - t))
        out = []
        for name, a, b in PHASES:
            ta, tb = row.get(a, 0.0) if a else 0.0, row.get(b)
            if tb is None or not self.samples:
                continue
            sa, sb = at(t0 + ta), at(t0 + tb)
            groups: dict[str, float] = {}
            for tid, (tname, c) in sb[1].items():
                if tname == "bench-sampler":
                    continue
                g = _group(tname)
                groups[g] = groups.get(g, 0.0) + c - sa[1].get(tid, (tname, 0.0))[1]
            out.append((name, tb - ta, groups, sb[2] - sa[2]))
        return out


def print_phases(phases: list) -> None:
    groups = ("main", "recorder", "live-pump", "fg-sdk", "zenoh", "other")
    print(f"{'':>14}{'phase':>8}{'wall s':>8}{'GS CPU s':>9}" + "".join(f"{g:>10}" for g in groups)
          + f"{'viewer':>8}")
    for name, wall, g, v in phases:
        print(f"{'':>14}{name:>8}{wall:>8.2f}{sum(g.values()):>9.2f}" + "".join(f"{g.get(k, 0.0):>10.2f}"
                                                                              for k in groups) + f"{v:>8.2f}")


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


def startup(n: int, agents: bool, emulator: str = "auto", agent_mode: str = "auto", fly_s: float = 0.0,
            viewer: bool = False, threads: bool = False, nice: int = 0) -> dict:
    from groundstation.fleet.run import RunInfo, RunOptions, fly
    s = scenario(n, reach=10.0 * (fly_s + 60.0) if fly_s > 0 else 0.0)
    info = RunInfo()
    marks, rounds = {}, []
    port = free_port() if viewer else 8765
    view = subprocess.Popen((["nice", "-n", str(nice)] if nice else [])
                            + [sys.executable, os.path.abspath(__file__), "--as-viewer", f"ws://localhost:{port}"],
                            stdout=subprocess.PIPE, text=True) if viewer else None
    sampler = ThreadSampler(view.pid if view is not None else None) if threads else None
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
        if sampler is not None:
            sampler.stop()
        if view is not None:                # the run did not start: its viewer goes with it
            view.kill()
            view.wait()
        raise
    f = info.fleet
    base = marks["fleet"]
    row = {"vehicles": n, "ready": base}
    row.update({k: base + v for k, v in f.timeline.items()})
    row["shutdown"] = time.monotonic() - t0
    if sampler is not None:
        sampler.stop()
        row["phases"] = sampler.phases(t0, row)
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


def summary(n: int, rows: dict[str, list[dict]], keys: list[str]) -> None:
    """The medians of every round of each variant, and each against no viewer (issue 17: within 10%)."""
    variants = [v for v in rows if rows[v]]
    print(f"{n} vehicles, medians of " + " / ".join(f"{len(rows[v])} rounds {LABELS[v]}" for v in variants) + ":")
    print(f"  {'':>10}" + "".join(f"{LABELS[v]:>24}" for v in variants))
    for k in keys:
        base = median([r.get(k, float("nan")) for r in rows["no"]])
        cells = []
        for v in variants:
            m = median([r.get(k, float("nan")) for r in rows[v]])
            ratio = f" ({100 * (m / base - 1):+.1f}%)" if v != "no" and base == base and base > 0 else ""
            cells.append(f"{m:.2f}{ratio}")
        print(f"  {k:>10}" + "".join(f"{c:>24}" for c in cells))


LABELS = {"no": "no viewer", "yes": "viewer", "nice": "viewer at nice 19"}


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
    ap.add_argument("--viewer-nice", action="store_true",
                    help="with --viewer, a third run per round: the viewer process at `nice 19` (it then takes "
                         "only CPU the run leaves idle, as a viewer on another machine would take none)")
    ap.add_argument("--threads", action="store_true",
                    help="per round, each phase's CPU s by thread group of the ground station, and the viewer's")
    ap.add_argument("--switch-interval", type=float, default=0.0, metavar="S",
                    help="sys.setswitchinterval(S) for the runs (the GIL hand-over period; Python's default 0.005)")
    ap.add_argument("--as-viewer", metavar="URL", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.as_viewer:
        viewer_main(a.as_viewer)
        return
    if a.switch_interval > 0:
        sys.setswitchinterval(a.switch_interval)
    cols = ["ready", "connected", "uploaded", "verified", "take_off_accepted", "flying", "started"]
    print("Start-up, wall seconds since `swarm run` began (ready = plan + emulator + agents + hub + recorder):")
    extra = ["late_p50", "late_p99", "late_max", "cpu_share"] if a.fly > 0 else []
    print(f"{'vehicles':>8} {'round':>5} {'viewer':>7} " + " ".join(f"{c:>17}" for c in cols)
          + "".join(f"{c + (' ms' if c.startswith('late') else ''):>14}" for c in extra)
          + (f"{'viewer msgs':>13}{'viewer CPU s':>13}" if a.viewer else ""))
    for n in [int(x) for x in a.sizes.split(",") if x]:
        rows: dict[str, list[dict]] = {"no": [], "yes": [], "nice": []}
        variants = ["no"] + (["yes"] if a.viewer else []) + (["nice"] if a.viewer and a.viewer_nice else [])
        for k in range(a.rounds):
            order = variants if k % 2 == 0 else variants[::-1]    # ABBA: none goes first every round
            for v in order:
                try:
                    r = startup(n, not a.no_agents, a.emulator, a.agent_mode, a.fly, v != "no", a.threads,
                                19 if v == "nice" else 0)
                except Exception as e:          # a run that did not start (e.g. a timed-out phase under load)
                    print(f"{n:>8} {k + 1:>5} {v:>7} failed: {e}", flush=True)
                    continue
                rows[v].append(r)
                print(f"{n:>8} {k + 1:>5} {v:>7} "
                      + " ".join(f"{r.get(c, float('nan')):>17.2f}" for c in cols)
                      + "".join(f"{r[c]:>14.1f}" if c != "cpu_share" else f"{100 * r[c]:>13.0f}%" for c in extra)
                      + (f"{r.get('viewer_messages', 0):>13}{r.get('viewer_cpu', float('nan')):>13.1f}" if v != "no"
                         else (" " * 26 if a.viewer else "")),
                      flush=True)
                if a.threads:
                    print_phases(r["phases"])
        if a.rounds > 1 or a.viewer:
            summary(n, rows, ["uploaded", "flying", "started"] + extra[:3])
    if not a.no_demo:
        d = demo()
        print(f"\n`swarm run missions/demo.toml --speed 20`: {d['wall_s']:.1f} s wall (process), run wall_time_s "
              f"{d['wall_time_s']:.1f}, sim {d['sim_time_s']:.1f} s, {d['targets_completed']}/{d['targets']} done, "
              f"{d['late_targets']} late, {d['collaborations_granted']} collaborations, "
              f"{d['messages_recorded']} messages recorded")


if __name__ == "__main__":
    main()
