"""A realistic synthetic run, recorded: real pymavlink frames, real bus messages, real events.

Why: the recorder, replay and their benchmarks must be exercised before (and independently of) the
fleet runtime. The generator knows what it did, so it returns the `swarm run --json` object it
expects replay to compute - counted here, not with RunTally, so the test is not circular.
Deterministic for a seed; time comes from a fake clock (wall = t0 + sim time).
"""
from __future__ import annotations

import math
import os
import random
from dataclasses import dataclass
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from swarmlink import bus_keys, bus_messages as M  # noqa: E402
from swarmlink.geo import enu_to_geodetic  # noqa: E402
from swarmlink.recorder import Recorder  # noqa: E402

ORIGIN = (47.397742, 8.545594, 488.0)
T0_NS = 1_765_000_000_000_000_000
SIGNING_KEY = bytes(range(32))


@dataclass(frozen=True)
class SynthSpec:
    vehicles: int = 3
    targets: int = 6
    speed: float = 10.0         # m/s
    work: float = 15.0          # detect + handle + assess, s
    rate_hz: float = 5.0        # GLOBAL_POSITION_INT rate per vehicle
    seed: int = 0
    signed: bool = True         # sign vehicle 1's frames (the recorder must strip them)
    collab: bool = True         # hand vehicle 1's last target to vehicle 2
    loss: float = 0.02          # fraction of rx frames "lost" on the link (sequence gaps)


def _scenario_toml(spec: SynthSpec, targets: list[tuple[int, tuple[float, float, float], float]]) -> str:
    lines = ["[mission]", 'name = "synth"', f"origin = {{ lat = {ORIGIN[0]}, lon = {ORIGIN[1]}, alt = {ORIGIN[2]} }}", "",
             "[[uav_type]]", 'name = "std"', f"cruise_speed = {spec.speed}", "max_accel = 3.0",
             f"detect = {spec.work / 3}", f"handle = {spec.work / 3}", f"assess = {spec.work / 3}"]
    for u in range(1, spec.vehicles + 1):
        lines += ["", "[[uav]]", f"id = {u}", 'type = "std"', f"start = [{10.0 * u}, 0.0, 30.0]"]
    for tid, p, dl in targets:
        lines += ["", "[[target]]", f"id = {tid}", f"position = [{p[0]}, {p[1]}, {p[2]}]", f"deadline = {dl}"]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class SynthResult:
    expected: dict[str, Any]    # the run JSON, counted by the generator
    live: dict[str, Any]        # what Recorder.finish() returned (the runtime's view)
    refused: int                # frames the recorder refused (SETUP_SIGNING)
    stripped: int               # signed frames whose signature it stripped


def synth_run(path: str, spec: SynthSpec = SynthSpec(), **recorder_kw: Any) -> SynthResult:
    """Write a recording of a synthetic run to `path`; `.expected` is what replay must reproduce."""
    rng = random.Random(spec.seed)
    targets = []
    for tid in range(1, spec.targets + 1):
        p = (rng.uniform(50, 400), rng.uniform(50, 400), 30.0)
        targets.append((tid, p, 0.0))
    # round-robin allocation; schedule = fly straight, work, next
    routes: dict[int, list[int]] = {u: [] for u in range(1, spec.vehicles + 1)}
    for i, (tid, _, _) in enumerate(targets):
        routes[1 + i % spec.vehicles].append(tid)
    pos = {tid: p for tid, p, _ in targets}
    handover = routes[1][-1] if spec.collab and len(routes[1]) >= 2 and spec.vehicles >= 2 else None
    legs: dict[int, list[tuple[float, float, tuple, tuple, int | None]]] = {}   # (t0, t1, p0, p1, target)
    sched: dict[int, list[dict[str, float]]] = {}
    deadlines: dict[int, float] = {}
    actual: dict[int, tuple[int, float, float]] = {}     # target -> (uav, start, end)

    def fly(u: int, order: list[int], start_t: float = 0.0, start_p: tuple | None = None) -> None:
        t, p = start_t, start_p or (10.0 * u, 0.0, 30.0)
        for tid in order:
            d = math.dist(p, pos[tid])
            legs[u].append((t, t + d / spec.speed, p, pos[tid], None))
            t += d / spec.speed
            legs[u].append((t, t + spec.work, pos[tid], pos[tid], tid))
            actual[tid] = (u, t, t + spec.work)
            t += spec.work
            p = pos[tid]

    for u, order in routes.items():
        legs[u] = []
        own = [x for x in order if x != handover]
        fly(u, own)
        t_plan = 0.0
        p = (10.0 * u, 0.0, 30.0)
        sched[u] = []
        for tid in order:
            t_plan += math.dist(p, pos[tid]) / spec.speed
            sched[u].append({"target": tid, "start": round(t_plan, 3), "end": round(t_plan + spec.work, 3),
                             "slack": 20.0})
            t_plan += spec.work
            p = pos[tid]
    if handover is not None:   # vehicle 2 does it after its own route
        t_end2, p_end2 = legs[2][-1][1], legs[2][-1][3]
        fly(2, [handover], t_end2, p_end2)
    # deadlines: generous, except the last target of vehicle 3 (if any) which will be late
    late_target = routes[3][-1] if spec.vehicles >= 3 and routes[3] else None
    for tid, (_, _, end) in actual.items():
        deadlines[tid] = round(end - 10.0 if tid == late_target else end + 30.0, 3)
    targets = [(tid, p, deadlines[tid]) for tid, p, _ in targets]
    end_time = max(leg[1] for ls in legs.values() for leg in ls) + 2.0

    plan = {"feasible": True, "objective": "time", "solver": "synth", "makespan": end_time,
            "routes": [{"uav": u, "targets": routes[u], "schedule": sched[u]} for u in routes]}
    rec = Recorder(path, clock_ns=lambda: T0_NS, **recorder_kw)
    rec.write_run_info(scenario="synth", vehicles=spec.vehicles, targets=spec.targets, seed=spec.seed,
                       scenario_toml=_scenario_toml(spec, targets), plan=plan,
                       extra={"origin": list(ORIGIN)})

    mavs = {}
    for u in routes:
        m = mavlink.MAVLink(None, srcSystem=u, srcComponent=1)
        if spec.signed and u == 1:
            m.signing.secret_key, m.signing.sign_outgoing, m.signing.link_id, m.signing.timestamp = \
                SIGNING_KEY, True, 1, 1
        mavs[u] = m
    gcs_links = {u: mavlink.MAVLink(None, srcSystem=255, srcComponent=190) for u in routes}   # one per link

    def ns(t: float) -> int:
        return T0_NS + int(round(t * 1e9))

    def send(m: Any, msg: Any, link: str, direction: str, t: float, drop: bool = False) -> None:
        frame = msg.pack(m)
        m.seq = (m.seq + 1) % 256
        if not drop:
            rec.mavlink(link, direction, frame, time_ns=ns(t))

    def where(u: int, t: float) -> tuple[tuple, int | None]:
        for t0, t1, p0, p1, tid in legs[u]:
            if t0 <= t <= t1:
                f = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
                return tuple(a + f * (b - a) for a, b in zip(p0, p1)), tid
        last = legs[u][-1] if legs[u] else (0, 0, (10.0 * u, 0, 30), (10.0 * u, 0, 30), None)
        return last[3], None

    # events at their times, interleaved with telemetry below
    events: list[tuple[float, str, dict[str, Any]]] = []
    for tid, (u, start, end) in actual.items():
        events.append((start, "target_start", {"uav": u, "target": tid}))
        events.append((end, "target_done", {"uav": u, "target": tid, "deadline": deadlines[tid],
                                             "late": end > deadlines[tid],
                                             **({"owner": 1} if tid == handover else {})}))
    requests = granted = 0
    if handover is not None:
        t_req = 5.0
        rid = f"1-{handover}"
        events += [(t_req, "collab_request", {"request_id": rid, "uav": 1, "target": handover,
                                              "deadline": deadlines[handover], "predicted_end": deadlines[handover] + 40,
                                              "activities": ["detect", "handle", "assess"]}),
                   (t_req + 0.05, "collab_offer", {"request_id": rid, "uav": 2, "target": handover, "finish": 100.0}),
                   (t_req + 0.3, "collab_granted", {"request_id": rid, "uav": 1, "helper": 2, "target": handover}),
                   (t_req, "fsm", {"uav": 1, "state_from": "normal", "state_to": "requesting",
                                   "trigger": "at_risk"})]
        requests, granted = 1, 1
    events.sort(key=lambda e: e[0])
    ei = 0
    dt = 1.0 / spec.rate_hz
    steps = int(end_time / dt) + 1
    for k in range(steps):
        t = k * dt
        while ei < len(events) and events[ei][0] <= t:
            te, kind, fields = events[ei]
            rec.event(kind, time_ns=ns(te), time=round(te, 6), **fields)
            ei += 1
        for u in routes:
            p, _ = where(u, t)
            lat, lon, alt = enu_to_geodetic(p[0], p[1], p[2], *ORIGIN)
            link = f"uav{u}"
            drop = rng.random() < spec.loss
            send(mavs[u], mavs[u].global_position_int_encode(int(t * 1000), int(lat * 1e7), int(lon * 1e7),
                                                             int(alt * 1000), int(p[2] * 1000), 0, 0, 0, 0),
                 link, "rx", t, drop)
            if k % int(spec.rate_hz) == 0:
                send(mavs[u], mavs[u].heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                       mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3,
                                                       mavlink.MAV_STATE_ACTIVE), link, "rx", t + 0.001)
                gcs = gcs_links[u]
                send(gcs, gcs.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0),
                     link, "tx", t + 0.002)
                st = M.UavState(uav=u, time=t, position=tuple(round(c, 3) for c in p), mode="normal", seq=k)
                rec.zenoh(bus_keys.uav_state("synth", u), M.encode(st), time_ns=ns(t + 0.003))
        if k == 3 and spec.signed:   # a SETUP_SIGNING the recorder must refuse to log
            gcs = gcs_links[1]
            send(gcs, gcs.setup_signing_encode(1, 1, SIGNING_KEY, 1), "uav1", "tx", t + 0.004)
    while ei < len(events):
        te, kind, fields = events[ei]
        rec.event(kind, time_ns=ns(te), time=round(te, 6), **fields)
        ei += 1
    wall = round(end_time * 0.9, 3)
    summary = rec.finish(sim_time_s=round(end_time, 3), wall_time_s=wall)
    late = sum(1 for tid, (_, _, end) in actual.items() if end > deadlines[tid])
    expected = {"scenario": "synth", "vehicles": spec.vehicles, "targets": spec.targets,
                "targets_completed": len(actual), "late_targets": late,
                "collaboration_requests": requests, "collaborations_granted": granted,
                "sim_time_s": round(end_time, 3), "wall_time_s": wall, "mcap": path,
                "messages_recorded": rec.messages}
    return SynthResult(expected=expected, live=summary, refused=rec.frames_refused,
                       stripped=rec.signatures_stripped)
