"""Bus benchmark: one-way latency of state messages, and the collaboration round time with N agents.

1. Latency: a child process runs 250 agent sessions (Zenoh clients of the ground station's hub)
   each publishing UavState at 5 Hz, each at its own phase (as separate processes would; a
   synchronised burst of 250 puts from one Python thread mostly measures that thread); the parent
   holds the hub. One-way latency = receive time -
   send time, both CLOCK_MONOTONIC (system-wide on Linux, so comparable across processes), seen by
   the ground station (subscriber on the hub session itself) and by a peer agent (another client).
2. Collaboration round: N agents, each its own Zenoh client session and the real collaboration FSM
   (vehicle_agent.collab_fsm) driven by bus callbacks; agent 1 is at risk, every other agent's
   estimator says the work fits. As real agents do, every agent publishes its Claims every 0.5 s
   (on uav/<id>/claims and uav/<id>/event) and hears every peer's claims, so the requester knows who is
   live and awards as soon as every live peer has answered (offer or decline); the offer window
   (--window) is only the upper bound. The mission upload a helper does before acknowledging is
   not emulated here (WorkInserted is fed at once). Times: request -> award received by the chosen
   helper, and request -> acknowledgement received by the requester.
   Subscriptions: "inbox" = what the agents do (broadcast requests/awards/done + their own inbox
   for offers, declines and acks), "collab/**" = every agent hears every offer (N^2 decodes per
   round). All N agents share one Python process (one GIL) and 2 cores here.

Usage: .venv/bin/python bench/bus.py [--seconds 5] [--rounds 30] [--agents 5,50,250] [--window 1.0]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from swarmlink import bus_keys as K, bus_messages as M  # noqa: E402
from swarmlink.bus import Bus  # noqa: E402
from swarmlink.bus_config import BusConfig, open_hub  # noqa: E402

MISSION = "bench"


def pct(xs: list[float], p: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(p / 100 * (len(xs) - 1))))] if xs else float("nan")


# ------------------------------------------------------------------------------------------------
# 1. latency

PUBLISHER = r"""
import sys, time
from swarmlink import bus_keys as K, bus_messages as M
from swarmlink.bus import Bus
from swarmlink.bus_config import BusConfig
ep, n, hz, seconds = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
buses = [Bus.open(BusConfig.client(ep)) for _ in range(n)]
print("ready", flush=True)
sys.stdin.readline()
period, k, t0 = 1.0 / hz, 0, time.monotonic()
step = period / n                      # agents publish at their own phase, not in one burst
j = 0
while time.monotonic() - t0 < seconds:
    i = j % n
    buses[i].publish(K.uav_state("bench", i + 1), M.UavState(uav=i + 1, time=time.monotonic(),
                     position=(1.0 * i, 2.0, 30.0), mode="normal", seq=j // n), droppable=True)
    j += 1
    time.sleep(max(0.0, t0 + j * step - time.monotonic()))
k = j // n
for b in buses:
    b.close()
print("done", j, flush=True)
"""


def bench_latency(agents: int, hz: float, seconds: float) -> list[tuple[str, int, float, float, float]]:
    session, cfg = open_hub()
    gcs = Bus(session, name="gcs")
    peer = Bus.open(BusConfig.client(cfg.endpoint), name="peer")
    lat_gcs: list[float] = []
    lat_peer: list[float] = []
    gcs.subscribe(K.all_states(MISSION), lambda k, m: lat_gcs.append(time.monotonic() - m.time))
    peer.subscribe(K.all_states(MISSION), lambda k, m: lat_peer.append(time.monotonic() - m.time))
    p = subprocess.Popen([sys.executable, "-c", PUBLISHER, cfg.endpoint, str(agents), str(hz), str(seconds)],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        time.sleep(0.5)               # let the subscriptions reach the new sessions
        p.stdin.write("go\n")
        p.stdin.flush()
        out = p.stdout.readline().split()
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    time.sleep(0.2)
    sent = int(out[1]) if len(out) == 2 else 0
    peer.close()
    gcs.close()
    rows = []
    for name, lat in (("agent -> ground station (hub)", lat_gcs), ("agent -> agent (via hub)", lat_peer)):
        rows.append((name, len(lat), sent, 1e3 * pct(lat, 50), 1e3 * pct(lat, 99), 1e3 * max(lat or [0])))
    return rows


# ------------------------------------------------------------------------------------------------
# 2. collaboration round with the real FSM

def bench_rounds(n_agents: int, rounds: int, window: float, addressed: bool) -> dict[str, float]:
    """addressed=False: every agent subscribes collab/** (offers reach everyone); True: offers and
    acks go to the requester's inbox (bus_keys.collab_to), everyone else hears only broadcasts."""
    from swarmlink.collab_messages import COLLAB_TYPES, HelpAck, HelpAward, HelpDecline, HelpOffer, topic, topics
    from vehicle_agent.collab_fsm import (CollabFSM, Config, Forecast, InsertWork, Owned, Quote,
                                          Transition, WorkInserted)

    cfg = Config(offer_window=window)
    session, hubcfg = open_hub()
    hub = Bus(session, name="hub")
    buses = [Bus.open(BusConfig.client(hubcfg.endpoint), name=f"a{i + 1}") for i in range(n_agents)]
    locks = [threading.Lock() for _ in range(n_agents)]
    marks: dict[str, float] = {}
    current = {"target": None}          # marks count only for this round's target (not stale retries)
    done = threading.Event()

    def estimator(req, now):
        return Quote(finish=now + 5.0, detour=1.0)

    targets = [Owned(1000 + r, 1, (100.0, 100.0, 30.0), deadline=1e9) for r in range(rounds)]
    fsms = [CollabFSM(1, targets, estimator, cfg, boot="b")] + \
        [CollabFSM(i + 1, [], estimator, cfg) for i in range(1, n_agents)]

    def run_out(i: int, out: list) -> None:
        for a in out:
            if isinstance(a, Transition) and a.uav == 1 and a.event == "handed_over" \
                    and a.target == current["target"]:
                marks["ack"] = time.monotonic()
                done.set()
            if isinstance(a, InsertWork):      # mission upload not emulated: done at once
                with locks[i]:
                    more = fsms[i].handle(WorkInserted(a.req_id, True), time.monotonic())
                run_out(i, more)
                continue
            try:
                if not addressed or not isinstance(a, (HelpOffer, HelpDecline, HelpAck)):
                    key = topic(a, MISSION)    # every message is published, transitions included
                else:                          # addressed to the requester's inbox
                    key = topic(a, MISSION)
            except TypeError:
                continue                       # a local action (RemoveWork): nothing to send
            buses[i].publish(key, a)

    def on_msg(i: int):
        def cb(key, msg):
            now = time.monotonic()
            if isinstance(msg, HelpAward) and msg.helper == i + 1 and i != 0 and msg.target == current["target"]:
                marks.setdefault("award", now)
            with locks[i]:
                try:
                    out = fsms[i].handle(msg, now)
                except Exception:
                    return
            run_out(i, out)
        return cb

    for i, b in enumerate(buses):
        if addressed:
            for kx in K.collab_broadcast(MISSION) + (K.collab_inbox(MISSION, i + 1),):
                b.subscribe(kx, on_msg(i), types=COLLAB_TYPES)
        else:
            b.subscribe(K.collab_all(MISSION), on_msg(i), types=COLLAB_TYPES)
        b.subscribe(K.all_claims(MISSION), on_msg(i), types=COLLAB_TYPES)   # as agents do
    # barrier: every agent's subscriptions are live at the hub (250 sessions take a while here)
    ready: set[int] = set()
    for i, b in enumerate(buses):
        b.subscribe_raw(f"{K.mission_prefix(MISSION)}/probe", lambda k, p, i=i: ready.add(i))
    end = time.monotonic() + 60
    while len(ready) < n_agents and time.monotonic() < end:
        hub.publish_raw(f"{K.mission_prefix(MISSION)}/probe", b"?")
        time.sleep(0.05)
    time.sleep(0.2)
    stop = threading.Event()

    def poller():
        while not stop.is_set():
            now = time.monotonic()
            with locks[0]:
                out = fsms[0].poll(now)
            run_out(0, out)
            time.sleep(0.0005)

    def claimer():                       # each agent's periodic claims, at its own phase
        period, j = 0.5, 0
        t0 = time.monotonic()
        while not stop.is_set():
            i = j % n_agents
            with locks[i]:
                c = fsms[i].claims(time.monotonic())
            for key in topics(c, MISSION):
                buses[i].publish(key, c, droppable=True)
            j += 1
            stop.wait(max(0.0, t0 + j * period / n_agents - time.monotonic()))

    ct = threading.Thread(target=claimer, daemon=True)
    ct.start()
    time.sleep(1.0)                      # one claims period: the requester knows its live peers

    th = threading.Thread(target=poller, daemon=True)
    th.start()
    to_award, to_ack, offers = [], [], []
    failed = 0
    started = time.monotonic()
    try:
        for r in range(rounds):
            target = 1000 + r
            marks.clear()
            done.clear()
            current["target"] = target
            t0 = time.monotonic()
            with locks[0]:
                out = fsms[0].handle(Forecast(((target, 2e9, 0),)), t0)
            run_out(0, out)
            if not done.wait(10.0):
                failed += 1
                if failed >= 3 or time.monotonic() - started > 90:   # cannot finish rounds: say so
                    break
                time.sleep(2.0)          # let the failed round's retries die out
                continue
            to_award.append(marks.get("award", marks["ack"]) - t0)
            to_ack.append(marks["ack"] - t0)
            offers.append(len(fsms[0]._offers) if fsms[0]._offers else 0)
            while fsms[0].state.value != "normal" and time.monotonic() - t0 < 10:   # the round's last message
                time.sleep(0.001)
            time.sleep(0.05)
    finally:
        stop.set()
        th.join(timeout=2)
        ct.join(timeout=2)
        for b in buses:
            b.close()
        hub.close()
    return {"agents": n_agents, "addressed": addressed, "rounds": len(to_ack), "failed": failed, "offers": statistics.mean(offers or [0]), "award_p50": pct(to_award, 50), "award_p99": pct(to_award, 99),
            "ack_p50": pct(to_ack, 50), "ack_p99": pct(to_ack, 99), "window": window}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--rate", type=float, default=5.0, help="state messages per agent per second")
    ap.add_argument("--latency-agents", type=int, default=250)
    ap.add_argument("--rounds", type=int, default=30)
    ap.add_argument("--agents", default="5,50,250")
    ap.add_argument("--window", type=float, default=1.0,
                    help="the FSM's offer window, an upper bound: rounds end when every live peer answered (s)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--one", help=argparse.SUPPRESS)     # internal: N,addressed,rounds,window -> JSON
    a = ap.parse_args()
    if a.one:
        n, addressed, rounds, window = a.one.split(",")
        print(json.dumps(bench_rounds(int(n), int(rounds), float(window), addressed == "1")))
        return 0
    res: dict = {}
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores (shared machine: figures vary)")
    print(f"One-way latency of UavState, {a.latency_agents} agents x {a.rate:g} Hz for {a.seconds:g} s, loopback")
    print(f"{'path':<32}{'received':>10}{'sent':>8}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}")
    rows = bench_latency(a.latency_agents, a.rate, a.seconds)
    for name, n, sent, p50, p99, mx in rows:
        print(f"{name:<32}{n:>10}{sent:>8}{p50:>9.3f}{p99:>9.3f}{mx:>9.3f}")
    res["latency"] = rows
    print()
    print("Collaboration round (real CollabFSM, all agents in one Python process, upload not emulated)")
    print(f"{'subscriptions':<15}{'agents':>7}{'window':>7}{'rounds':>7}{'offers':>7}{'req->award p50':>16}{'p99':>8}"
          f"{'req->ack p50':>14}{'p99':>8}   (ms)")
    res["rounds"] = []
    sizes = [int(x) for x in a.agents.split(",")]
    configs = [(True, n, a.window) for n in sizes] + [(False, n, a.window) for n in sizes if n <= 50]
    for addressed, n, window in configs:
        if True:
            rounds = a.rounds if n <= 50 else max(10, a.rounds // 2)
            # each configuration in a fresh process: a saturated one must not slow the next
            out = subprocess.run([sys.executable, __file__, "--one", f"{n},{int(addressed)},{rounds},{window}"],
                                 capture_output=True, text=True, timeout=600)
            try:
                r = json.loads(out.stdout.strip().splitlines()[-1])
            except (ValueError, IndexError):
                print(f"  {n} agents: the round benchmark failed: {out.stderr[-500:]}", file=sys.stderr)
                continue
            res["rounds"].append(r)
            if r["failed"] and not r["rounds"]:
                print(f"{'inbox' if addressed else 'collab/**':<15}{n:>7}{1e3 * window:>7.0f}      0   no round completed",
                      flush=True)
                continue
            print(f"{'inbox' if addressed else 'collab/**':<15}{n:>7}{1e3 * window:>7.0f}"
                  f"{str(r['rounds']) + '/' + str(r['rounds'] + r['failed']):>7}{r['offers']:>7.0f}"
                  f"{1e3 * r['award_p50']:>16.2f}{1e3 * r['award_p99']:>8.2f}"
                  f"{1e3 * r['ack_p50']:>14.2f}{1e3 * r['ack_p99']:>8.2f}",
                  flush=True)
    if a.json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
