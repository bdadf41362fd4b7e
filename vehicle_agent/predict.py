"""Predictions with the planner's flight model: when will each coming target end, and does extra work fit?

Pure functions over a decoded mission (swarmlink.mavlink.slackmeta) and the UAV's profile; the agent's
runtime feeds them live telemetry, the FSM gets their answers (Forecast, Quote). The model is the
one the plan and the emulator share (swarmlink.flightmodel): rest-to-rest trapezoid legs with a
stop at every path corner, and activity times fixed per UAV type.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

from swarmlink.collab.messages import HelpRequest
from swarmlink.flightmodel import leg_time, shortest_path
from swarmlink.mavlink.slackmeta import ASSESS, DETECT, HANDLE, MissionSchedule, MissionVisit, TargetMeta

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class UavProfile:
    """What an agent must know about its UAV and the world (the fleet runtime builds it from the scenario)."""
    uav: int
    cruise_speed: float
    max_accel: float
    detect: float
    handle: float
    assess: float
    origin: tuple[float, float, float]                      # lat, lon, alt of the mission's ENU origin
    obstacles: tuple[tuple[Vec3, Vec3], ...] = ()
    handover_time: float = 2.0
    mission: str = "demo"

    def work(self, activities: int) -> float:
        return ((self.detect if activities & DETECT else 0.0) + (self.handle if activities & HANDLE else 0.0)
                + (self.assess if activities & ASSESS else 0.0))

    def done_mask(self, activities: int, elapsed: float) -> int:
        """Activities finished `elapsed` seconds into the hold of a visit doing `activities`."""
        done, t = 0, 0.0
        for bit, dur in ((DETECT, self.detect), (HANDLE, self.handle), (ASSESS, self.assess)):
            if activities & bit:
                t += dur
                if elapsed >= t:
                    done |= bit
        return done


@dataclass(frozen=True)
class Progress:
    """Where the UAV is in its mission now (mission time)."""
    now: float
    position: Vec3
    seq: int                        # MISSION_CURRENT
    hold_since: float | None = None  # when it reached the target waypoint it holds at (current visit)
    stall: float = 0.0               # s it has been stuck so far while it should fly (no progress)
    pessimism: float = 1.0           # an unexplained delay is expected to last `pessimism` x as long again


def flight(p: UavProfile, a: Sequence[float], b: Sequence[float]) -> tuple[float, tuple[Vec3, ...]]:
    """(time, path ending at b, without a) of the obstacle-avoiding flight a -> b.

    Cached: a quote tries the work at every place of the route, O(n^2) legs, and is asked by every
    request the agent hears; legs between targets never change, only the first one (from the UAV's
    position) is new each time."""
    world = _WORLDS.get(id(p.obstacles))
    if world is None or world[0] is not p.obstacles:      # keyed by identity: hashing the obstacle
        if len(_WORLDS) > 64:                             # boxes on every leg cost more than the leg
            _WORLDS.clear()
        world = _WORLDS[id(p.obstacles)] = (p.obstacles, {})
    legs = world[1]
    key = (p.cruise_speed, p.max_accel, a if type(a) is tuple else tuple(a), b if type(b) is tuple else tuple(b))
    hit = legs.get(key)
    if hit is None:
        if len(legs) > 8192:
            legs.clear()
        pts = shortest_path(tuple(map(float, a)), tuple(map(float, b)), p.obstacles)
        hit = legs[key] = (path_time(pts, p.cruise_speed, p.max_accel), tuple(tuple(map(float, q)) for q in pts[1:]))
    return hit


_WORLDS: dict[int, tuple[object, dict]] = {}    # id(obstacles) -> (obstacles, {(speed, accel, a, b): flight})


def path_time(pts: Sequence[Sequence[float]], speed: float, accel: float) -> float:
    """flightmodel.path_time (a rest-to-rest leg per segment) in plain Python: these polylines have a
    handful of points, where numpy's per-call overhead is most of the cost."""
    return sum(leg_time(math.dist(a, b), speed, accel) for a, b in zip(pts, pts[1:]))


def warm(p: UavProfile, s: MissionSchedule) -> None:
    """Fly the route's legs into the cache once, when a mission is adopted: the first request a
    helper hears then costs only the legs to and from the requested target (obstacle-aware legs
    are the expensive part of a quote)."""
    for a, b in zip(s.visits, s.visits[1:]):
        flight(p, a.position, b.position)


def coming(s: MissionSchedule, seq: int) -> list[MissionVisit]:
    """Visits whose target waypoint is not passed yet (the current one included)."""
    return [v for v in s.visits if v.waypoint_seq >= seq]


def forecast(p: UavProfile, s: MissionSchedule, pr: Progress) -> list[tuple[int, float, int]]:
    """(target, predicted end, activities done) for every coming visit, in order.

    A delay nobody explains (held at a target beyond its work time, or stuck while it should fly)
    is assumed to go on for `pr.pessimism` times as long as it has lasted: a UAV held 20 s predicts
    20 s more, so it asks for help while a helper can still make the deadline."""
    out = []
    t, pos = pr.now + pr.pessimism * pr.stall, pr.position
    for v in coming(s, pr.seq):
        if v.first_seq <= pr.seq <= v.waypoint_seq and pr.hold_since is not None and pr.seq == v.waypoint_seq:
            over = max(0.0, pr.now - pr.hold_since - v.hold)          # held longer than its work takes
            end = pr.hold_since + v.hold if over == 0 else pr.now + pr.pessimism * over
            out.append((v.target, end, p.done_mask(v.meta.activities, pr.now - pr.hold_since)))
        else:
            if v.first_seq <= pr.seq:          # en route: the rest of its path from here
                pts = [pos] + [q for q, sq in zip(v.path, range(v.first_seq, v.waypoint_seq + 1)) if sq >= pr.seq]
            else:
                pts = [pos] + list(v.path)
            arrive = t + path_time(pts, p.cruise_speed, p.max_accel)
            if v.wait > 0:                     # a wait for its ready time: the work starts then at the earliest
                arrive = max(arrive, v.meta.start)
            end = arrive + v.hold
            out.append((v.target, end, 0))
        t, pos = out[-1][1], v.position
    return out


@dataclass(frozen=True)
class Insertion:
    index: int                      # position among the coming visits
    finish: float
    detour: float                   # extra seconds added to the end of the route


def best_insertion(p: UavProfile, s: MissionSchedule, pr: Progress, position: Vec3, activities: int,
                   deadline: float, margin: float = 0.0) -> Insertion | None:
    """Where the work fits without breaking any of the UAV's own deadlines (its slack), earliest finish.
    `margin` (<= 0) tightens every deadline, the agent's risk margin, so helping never puts it at risk."""
    vis = coming(s, pr.seq)
    work = p.work(activities) + p.handover_time
    # cannot make it even flying straight from the nearest start: decline before forecasting (most
    # peers that hear a request are too far; a straight leg is never longer than the real flight)
    reach = min(math.dist(a, position) for a in [pr.position] + [v.position for v in vis])
    if pr.now + leg_time(reach, p.cruise_speed, p.max_accel) + work > deadline + margin:
        return None
    base = forecast(p, s, pr)                    # in vis order
    if any(end > v.meta.deadline + margin for (_, end, _), v in zip(base, vis)):
        return None                              # already late itself: no slack to give
    holding = pr.hold_since is not None and vis and pr.seq == vis[0].waypoint_seq
    base_end = base[-1][1] if base else pr.now
    # after the inserted work the route is unchanged from vis[i] on: with rest-to-rest legs its times
    # only shift, so one pass of prefix sums (and suffix minima of the deadline margins) prices every
    # insertion place with two new legs instead of re-flying the rest of the route each time
    n = len(vis)
    pre = [0.0] * max(n, 1)                  # pre[j]: flight + hold from vis[0]'s end to vis[j]'s end
    for j in range(1, n):
        pre[j] = pre[j - 1] + flight(p, vis[j - 1].position, vis[j].position)[0] + vis[j].hold
    room = [math.inf] * (n + 1)              # room[i]: min over j >= i of (deadline_j + margin - pre[j])
    for j in range(n - 1, -1, -1):
        room[j] = min(room[j + 1], vis[j].meta.deadline + margin - pre[j])
    best: Insertion | None = None
    for i in range(1 if holding else 0, n + 1):
        t0 = base[i - 1][1] if i > 0 else pr.now
        a = vis[i - 1].position if i > 0 else pr.position
        fk, _ = flight(p, a, position)
        finish = t0 + fk + work
        if finish > deadline + margin or (best is not None and finish >= best.finish):
            continue
        if i < n:
            t = finish + flight(p, position, vis[i].position)[0] + vis[i].hold      # vis[i]'s new end
            if t - pre[i] > room[i]:
                continue
            end = t + pre[n - 1] - pre[i]
        else:
            end = finish
        best = Insertion(i, finish, end - base_end)
    return best


def quote(p: UavProfile, s: MissionSchedule, pr: Progress, req: HelpRequest, margin: float = 0.0):
    """(finish, detour) of the best insertion of a requested piece of work, or None if none fits."""
    ins = best_insertion(p, s, pr, req.position, req.activities, req.deadline, margin)
    return None if ins is None else (ins.finish, max(0.0, ins.detour))


def insert_visit(p: UavProfile, s: MissionSchedule, pr: Progress, meta: TargetMeta,
                 position: Vec3) -> tuple[MissionSchedule, int]:
    """The schedule with the work inserted at its best place, and the target to fly to now."""
    ins = best_insertion(p, s, pr, position, meta.activities, meta.deadline)
    vis = coming(s, pr.seq)
    idx = ins.index if ins is not None else len(vis)        # no place fits: do it last (late, but done)
    done = [v for v in s.visits if v not in vis]
    prev = vis[idx - 1].position if idx > 0 else pr.position
    _, path = flight(p, prev, position)
    hold = p.work(meta.activities)
    if ins is not None:          # its metadata: when this UAV expects to do it, and the margin left
        meta = replace(meta, start=ins.finish - hold, arrival=ins.finish - hold,
                       slack=max(0.0, meta.deadline - ins.finish), latest_start=meta.deadline - hold)
    new = MissionVisit(meta=meta, position=position, hold=hold, path=path)
    rest = list(vis[idx:])
    if rest:
        _, path2 = flight(p, position, rest[0].position)
        rest[0] = replace(rest[0], path=path2)
    now_target = meta.target if idx == 0 else vis[0].target
    return replace(s, visits=tuple(done + list(vis[:idx]) + [new] + rest)), now_target


def remove_visit(p: UavProfile, s: MissionSchedule, pr: Progress, target: int) -> MissionSchedule:
    """The schedule without a coming target; the visit after it flies from wherever comes before."""
    vis = list(s.visits)
    i = next((k for k, v in enumerate(vis) if v.target == target), None)
    if i is None:
        return s
    current = vis[i].first_seq <= pr.seq <= vis[i].meta_seq
    del vis[i]
    if i < len(vis):
        prev = pr.position if current else (vis[i - 1].position if i > 0 else s.start)
        _, path = flight(p, prev, vis[i].position)
        vis[i] = replace(vis[i], path=path)
    return replace(s, visits=tuple(vis))
