"""The agents of bench/bus.py's collaboration round: where each flies, its own mission and quote,
and `Group`, the agents one process hosts (each with the real CollabFSM, tapped as agents record
it, woken by its bus inboxes as an AgentPool runs agents). Kept apart so bench/bus.py stays short."""
from __future__ import annotations

import os
import queue
import threading
import time

from swarmlink import bus_keys as K
from swarmlink.bus import Bus
from swarmlink.bus_config import BusConfig

MISSION = "bench"
PROBE = f"{K.mission_prefix(MISSION)}/probe"

AREA = 6000.0          # m: the side of the square the agents fly over (missions/stress.toml: 50 UAVs, 6 km)
SPEED, ACCEL, DETECT, HANDLE, ASSESS, HANDOVER = 12.0, 3.0, 5.0, 10.0, 8.0, 2.0


def base(uav: int) -> tuple[float, float]:
    """Where agent `uav`'s part of the area is: the requester in the middle, the others seeded-uniform."""
    if uav == 1:
        return AREA / 2, AREA / 2
    import random
    rng = random.Random(1000 + uav)
    return rng.uniform(0, AREA), rng.uniform(0, AREA)


def _world(uav: int):
    """An agent's UAV where it flies now, its profile and its own 6-target mission among 5 obstacles
    (generous deadlines of its own, so only the requested work's deadline decides), around base(uav)."""
    import random

    from swarmlink.slackmeta import MissionSchedule, MissionVisit, TargetMeta, decode, encode
    from vehicle_agent.predict import UavProfile

    origin = (47.397742, 8.545594, 488.0)
    rng = random.Random(uav)
    bx, by = base(uav)
    boxes = tuple(((bx + x, by + y, 0.0), (bx + x + 20.0, by + y + 20.0, 80.0))
                  for x, y in ((60, 60), (300, 50), (200, 300), (400, 400), (50, 250)))
    prof = UavProfile(uav=uav, cruise_speed=SPEED, max_accel=ACCEL, detect=DETECT, handle=HANDLE, assess=ASSESS,
                      origin=origin, obstacles=boxes, handover_time=HANDOVER)
    visits = []
    for k in range(6):
        pos = (bx + rng.uniform(120, 480), by + rng.uniform(120, 480), 30.0)
        while any(lo[0] - 8 < pos[0] < hi[0] + 8 and lo[1] - 8 < pos[1] < hi[1] + 8 for lo, hi in boxes):
            pos = (bx + rng.uniform(120, 480), by + rng.uniform(120, 480), 30.0)
        meta = TargetMeta(target=uav * 100 + k, deadline=1e6, slack=0, latest_start=0, start=0, arrival=0)
        visits.append(MissionVisit(meta=meta, position=pos, hold=23.0, path=(pos,)))
    sched = decode(encode(MissionSchedule(start=(bx, by, 30.0), visits=tuple(visits)), origin), origin)
    here = (bx + rng.uniform(0, 50), by + rng.uniform(0, 50), 30.0)          # clear of the boxes
    return here, prof, sched


def reach(uav: int) -> tuple:
    """What the agent puts in its claims (VehicleAgent._publish_state does the same from telemetry)."""
    return (*_world(uav)[0], SPEED, ACCEL, DETECT, HANDLE, ASSESS, HANDOVER)


def _estimator(uav: int):
    """What a helper's agent does for a quote: predict.quote on its mission and progress (legs cached),
    the request's deadline taken as time left from now (the helper's mission clock starts at 0)."""
    from dataclasses import replace

    from vehicle_agent.collab_fsm import Quote
    from vehicle_agent.predict import Progress, quote

    if os.environ.get("BUS_BENCH_QUOTE") == "fixed":      # --quote fixed: no flight model (earlier sessions' bench)
        return lambda req, now: Quote(finish=now + 5.0, detour=1.0)
    here, prof, sched = _world(uav)

    def estimator(req, now):
        q = quote(prof, sched, Progress(now=0.0, position=here, seq=2), replace(req, deadline=req.deadline - now), -5.0)
        return None if q is None else Quote(finish=now + q[0], detour=q[1])
    return estimator


class Group:
    """The agents `ids` hosted by this process, each with the real CollabFSM, run by one thread woken
    by their bus inboxes (Bus.on_mail, as an AgentPool runs agents), claims every 0.5 s. shared=False:
    each agent its own Zenoh client session (as separate vehicles have); True: one session for all,
    their inboxes through vehicle_agent.pool.SharedInboxes (as `swarm run` hosts its agents).
    Agent 1 is the requester (owns one target per round, 100 m from it, due `left` s after the
    request); every other agent's estimator is the agent's own (vehicle_agent.predict.quote on a
    6-target mission among 5 obstacles around its place, see _world); each FSM is tapped by
    swarmlink.record_fsm as the agents' are; the helper's mission upload is not emulated
    (WorkInserted at once)."""

    def __init__(self, endpoint: str, ids: list[int], rounds: int, window: float, addressed: bool,
                 on_award=None, on_ack=None, helper_claims: bool = True, shared: bool = False):
        from swarmlink.collab_messages import COLLAB_TYPES, HelpAward, HelpRequest, publish, topics
        from swarmlink.record_fsm import tap
        from vehicle_agent.collab_fsm import CollabFSM, Config, InsertWork, Owned, RemoveWork, Transition, WorkInserted
        from vehicle_agent.quiet_gc import settle

        cfg = Config(offer_window=window, **({"max_asked": int(os.environ["BUS_BENCH_ASKED"])}
                                             if os.environ.get("BUS_BENCH_ASKED") else {}))
        self.ids, self.stop = ids, threading.Event()
        self.shared = None
        if shared:
            from swarmlink.bus_config import open_session
            from vehicle_agent.pool import SharedInboxes
            self.shared = SharedInboxes(open_session(BusConfig.client(endpoint)))
            self.buses = {u: self.shared.bus(f"a{u}") for u in ids}
        else:
            self.buses = {u: Bus.open(BusConfig.client(endpoint), name=f"a{u}") for u in ids}
        self.locks = {u: threading.Lock() for u in ids}

        where = (AREA / 2 + 100.0, AREA / 2 + 100.0, 30.0)
        targets = [Owned(1000 + r, 1, where, deadline=1e9) for r in range(rounds)]
        self.fsms = {u: CollabFSM(u, targets if u == 1 else [], _estimator(u), cfg, boot="b") for u in ids}
        self.reach = {u: reach(u) for u in ids}
        warm = HelpRequest("0.w.0", 0, 1, 7, (*base(1), 30.0), 1e9, 0)
        self.taps = {}
        for u in ids:          # each helper has quoted once before (its own route's legs are cached)
            self.fsms[u].estimator(warm, 0.0)
            self.taps[u] = tap(self.fsms[u], self.buses[u], MISSION, deferred=True)   # as an agent's

        def run_out(u: int, out: list) -> None:
            for a in sorted(out, key=lambda m: isinstance(m, Transition)):   # as the agent: peers' first
                if isinstance(a, Transition) and a.uav == 1 and a.event == "handed_over" and on_ack:
                    on_ack(a.target, time.monotonic())
                if isinstance(a, InsertWork):      # mission upload not emulated: done at once
                    if a.reason == "award":        # (a reclaim's upload answers nobody)
                        with self.locks[u]:
                            more = self.fsms[u].handle(WorkInserted(a.req_id, True), time.monotonic())
                        run_out(u, more)
                    continue
                if isinstance(a, RemoveWork):      # a local action: nothing to send
                    continue
                publish(self.buses[u], a, MISSION)   # as the agent: every message, transitions included
        self.run_out = run_out

        # as vehicle_agent.agent under an AgentPool (swarm run beyond 16 agents): the agents' inboxes
        # wake the one thread that runs every agent of this process
        mail: queue.SimpleQueue = queue.SimpleQueue()
        self.queues: dict[int, list] = {}

        def worker():
            while not self.stop.is_set():
                try:
                    u = mail.get(timeout=0.1)
                except queue.Empty:
                    continue
                for q in self.queues[u]:
                    while not q.empty():
                        _, msg = q.get_nowait()
                        now = time.monotonic()
                        if isinstance(msg, HelpAward) and msg.helper == u and on_award:
                            on_award(msg.target, now)
                        with self.locks[u]:
                            try:
                                out = self.fsms[u].handle(msg, now)
                            except Exception:
                                continue
                        run_out(u, out)
                with self.locks[u]:            # as VehicleAgent.step: the step's FSM inputs, after its messages
                    self.taps[u].flush_due()

        for u, b in self.buses.items():
            keys = K.collab_agent(MISSION, u) if addressed else (K.collab_all(MISSION),)
            if u == 1 or helper_claims:                                     # claims: as agents do
                keys += (K.all_claims(MISSION),)
            self.queues[u] = [b.inbox(kx, COLLAB_TYPES)[0] for kx in keys]
            b.on_mail = lambda bus, u=u: mail.put(u)
        # subscriptions propagate to the hub asynchronously: a probe heard by every agent, declared
        # after its other subscriptions, says the hub routes requests to it (see wait_probed)
        self.probed: set[int] = set()
        self._probes = [b.subscribe_raw(PROBE, lambda k, p, u=u: self.probed.add(u)) for u, b in self.buses.items()]

        def claimer():
            period, j, t0 = 0.5, 0, time.monotonic()
            while not self.stop.is_set():
                u = ids[j % len(ids)]
                with self.locks[u]:
                    c = self.fsms[u].claims(time.monotonic(), reach=self.reach[u])
                for key in topics(c, MISSION):
                    self.buses[u].publish(key, c, droppable=True)
                j += 1
                self.stop.wait(max(0.0, t0 + j * period / len(ids) - time.monotonic()))

        def poller():          # every agent's timers, every AgentPool.period (0.05 s) as the pool sweeps them
            while not self.stop.wait(0.05):
                for u in ids:
                    with self.locks[u]:
                        out = self.fsms[u].poll(time.monotonic())
                    run_out(u, out)
                    with self.locks[u]:
                        self.taps[u].flush_due()

        settle()               # as vehicle_agent.pool_process does once its agents are built
        self.threads = [threading.Thread(target=f, daemon=True) for f in (claimer, worker, poller)]
        for t in self.threads:
            t.start()

    def wait_probed(self, timeout: float = 120.0) -> bool:
        end = time.monotonic() + timeout
        while len(self.probed) < len(self.ids) and time.monotonic() < end:
            time.sleep(0.05)
        for sub in self._probes:           # local subscribers cost every put in the session a scan
            sub.close()
        return len(self.probed) == len(self.ids)

    def close(self) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=2)
        for b in self.buses.values():
            b.close()
        if self.shared is not None:
            self.shared.close()
            self.shared.session.close()
