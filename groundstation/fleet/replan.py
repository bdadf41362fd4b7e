"""Re-planning during a run: put targets (a lost UAV's remaining ones, or an operator's new one) into
the remaining schedules of the UAVs still flying, keeping every deadline when that is possible.

Why here and not in the planner's solvers: at execution time the question is local and must be
answered in milliseconds - "after its current target, where in its remaining route does this target
cost the least without breaking a deadline" - and the answer must leave each mission's flown prefix
(done and current visits) untouched, so the autopilot continues at the same item after the
re-upload. The pricing is the planner's incremental insertion engine
(groundstation.planner.insertion) on a flight-time table (`Legs`, seeded from the planner's
instance by groundstation.fleet.placer); this module turns missions into its routes and its answer
back into missions.

Ready times: a target may not be worked before its `ready` (scenario targets: the readies map;
added ones: NewTarget.ready). The times are the planner evaluator's (start = max(arrival, ready)), and
a re-timed visit's wait is start - arrival from its new arrival, flown as the first plan flies it (a
NAV_DELAY before the target waypoint, slackmeta); slack counts the waits that absorb a delay.

    ups = insert_targets([UavNow(...), ...], [NewTarget(7, (x, y, z), 250.0, epoch=1)], obstacles, legs=legs,
                         readies={target: its ready time})
    ups.schedules[uav] -> MissionSchedule to encode and upload; ups.placed[target] -> Placement
    ups = reorder(uavs, {uav: [target ids in order]}, {target: NewTarget}, obstacles)   # a whole re-plan
    lateness(uavs, ups, obstacles) -> predicted total lateness, to choose between the two
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Mapping, Sequence

import numpy as np

from groundstation.planner.insertion import LATE_EPS, Insertion, Legs, Route
from swarmlink.flightmodel import path_time, shortest_path
from swarmlink.mavlink.slackmeta import WAIT_MIN, MissionSchedule, MissionVisit, TargetMeta

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class UavNow:
    """A UAV as the fleet sees it now (mission time)."""
    uav: int
    schedule: MissionSchedule
    seq: int                          # MISSION_CURRENT
    position: Vec3
    now: float
    cruise_speed: float
    max_accel: float
    work: float                       # detect + handle + assess of its type
    done: frozenset[int] = frozenset()
    hold_since: float | None = None   # at a target waypoint since (its current visit)


@dataclass(frozen=True)
class NewTarget:
    target: int
    position: Vec3
    deadline: float
    epoch: int = 1
    ready: float = 0.0                # earliest start of its work (0: none; the readies map may say more)


@dataclass(frozen=True)
class Placement:
    target: int
    uav: int
    index: int                        # among the UAV's remaining visits
    finish: float
    late: bool                        # no UAV could take it in time (placed where it is least late)
    lateness: float


@dataclass
class Updates:
    schedules: dict[int, MissionSchedule] = field(default_factory=dict)
    placed: dict[int, Placement] = field(default_factory=dict)
    unplaced: list[int] = field(default_factory=list)
    late_by: dict[int, float] = field(default_factory=dict)   # predicted lateness of each changed UAV's rest


def _boxes(obstacles) -> tuple:
    return tuple((tuple(b.min), tuple(b.max)) if hasattr(b, "min") else b for b in obstacles)


def _split(u: UavNow) -> tuple[list[MissionVisit], list[MissionVisit]]:
    """(fixed prefix: done and current visits, movable rest)."""
    fixed, rest = [], []
    for v in u.schedule.visits:
        if rest:
            rest.append(v)
        elif v.target in u.done or v.meta_seq < u.seq or v.first_seq <= u.seq:
            fixed.append(v)           # done, or the one it is flying to / holding at now
        else:
            rest.append(v)
    return fixed, rest


def ready_of(v: MissionVisit, readies: Mapping[int, float]) -> float:
    """A visit's ready time: the map's, else its planned start when it waits (a wait is only ever
    planned for a ready time, so it starts at it), else none."""
    r = readies.get(v.target)
    if r is not None:
        return float(r)
    return float(v.meta.start) if v.wait >= WAIT_MIN else 0.0


def _free(u: UavNow, fixed: list[MissionVisit], readies: Mapping[int, float]) -> tuple[float, Vec3, int | None]:
    """(when, where, which target) the UAV is free once its visit in progress ends (its position
    now, target None, when it flies none). A wait in progress ends at the ready time (the agent cuts
    a NAV_DELAY that would run past it)."""
    t, pos, last = u.now, u.position, None
    for v in (v for v in fixed if v.target not in u.done and v.meta_seq >= u.seq):
        if u.hold_since is not None and u.seq == v.waypoint_seq:
            t = max(u.hold_since + v.hold, u.now)
        else:
            pts = [pos] + [q for q, s in zip(v.path, range(v.first_seq, v.waypoint_seq + 1)) if s >= u.seq]
            t = t + path_time(pts if len(pts) > 1 else [pos, v.position], u.cruise_speed, u.max_accel)
            t = max(t, ready_of(v, readies)) + v.hold
        pos, last = v.position, v.target
    return t, tuple(pos), last


class _Fleet:
    """The UAVs' movable parts as routes of one insertion engine, and the way back to missions."""

    def __init__(self, uavs: Sequence[UavNow], legs: Legs, readies: Mapping[int, float]):
        self.legs, self.eng, self.readies = legs, Insertion(legs), readies
        self.uavs, self.fixed, self.known, self.row = {}, {}, {}, {}
        for u in uavs:
            fixed, rest = _split(u)
            t0, pos, last = _free(u, fixed, readies)
            start = legs.point(pos) if last is None else legs.node(("t", last), pos)
            r = self.eng.route(uav=u.uav, kind=(u.cruise_speed, u.max_accel), start=start, t0=t0,
                               nodes=[legs.node(("t", v.target), v.position) for v in rest],
                               holds=[v.hold for v in rest], deadlines=[v.meta.deadline for v in rest],
                               readies=[ready_of(v, readies) for v in rest])
            self.uavs[u.uav], self.fixed[u.uav], self.row[u.uav] = u, fixed, r
            self.known[u.uav] = {v.target: v for v in rest}
        self.targets: dict[int, dict[int, tuple]] = {u.uav: {} for u in uavs}   # uav -> node -> (target, pos)
        for u in uavs:
            for v in self.known[u.uav].values():
                self.targets[u.uav][legs.node(("t", v.target), v.position)] = (v.target, tuple(v.position))

    def node(self, nt: NewTarget) -> int:
        return self.legs.node(("t", nt.target), nt.position)

    def ready(self, nt: NewTarget) -> float:
        return float(nt.ready) if nt.ready > 0 else float(self.readies.get(nt.target, 0.0))

    def order(self, uav: int) -> list[tuple[int, Vec3, float, float]]:
        """(target, position, hold, deadline) along its movable part."""
        r: Route = self.row[uav]
        return [(*self.targets[uav][n], h, d) for n, h, d in zip(r.nodes, r.holds, r.deadlines)]

    def set_order(self, uav: int, route: Sequence[tuple[int, Vec3, float, float]], readies: Sequence[float]) -> Route:
        r: Route = self.row[uav]
        nodes = []
        for t, p, _, _ in route:
            n = self.legs.node(("t", t), p)
            self.targets[uav][n] = (t, tuple(p))
            nodes.append(n)
        self.eng.reroute(r, nodes, [h for _, _, h, _ in route], [d for *_, d in route], readies)
        return r

    def schedule(self, uav: int, epochs: dict[int, int], boxes) -> MissionSchedule:
        """The UAV's schedule: the fixed prefix unchanged, then its route with fresh times, paths and slack."""
        u, fixed, r, known = self.uavs[uav], self.fixed[uav], self.row[uav], self.known[uav]
        route = self.order(uav)
        ends, waits = np.asarray(r.ends, dtype=float), np.asarray(r.waits, dtype=float)
        holds = np.array([h for _, _, h, _ in route], dtype=float)
        starts = ends - holds
        arrivals = starts - waits
        # the planner's slack (groundstation.planner.evaluator): a delay before visit j first eats its
        # own wait, then the later ones, before a deadline from j on breaks
        c = np.cumsum(waits)
        dl = np.array([d for *_, d in route], dtype=float)
        raw = np.minimum.accumulate((dl - ends + c)[::-1])[::-1] - c if len(route) else np.zeros(0)
        slack = np.maximum(0.0, waits + raw)
        visits = list(fixed)
        prev = fixed[-1].position if fixed else u.schedule.start
        for k, (target, pos, hold, deadline) in enumerate(route):
            path = tuple(tuple(map(float, q)) for q in shortest_path(tuple(prev), tuple(pos), boxes)[1:])
            start, arrival, wait = float(starts[k]), float(arrivals[k]), float(waits[k])
            wait = wait if wait >= WAIT_MIN else 0.0
            fields = dict(start=start, arrival=arrival, slack=float(slack[k]), latest_start=start + float(raw[k]))
            old = known.get(target)
            if old is not None:
                visits.append(replace(old, meta=replace(old.meta, **fields), path=path, wait=wait))
            else:
                meta = TargetMeta(target=target, deadline=deadline, version=epochs.get(target, 1), **fields)
                visits.append(MissionVisit(meta=meta, position=tuple(pos), hold=hold, path=path, wait=wait))
            prev = pos
        return replace(u.schedule, visits=tuple(visits))


def _legs(obstacles, legs: Legs | None) -> Legs:
    return legs if legs is not None else Legs(obstacles)


def insert_targets(uavs: Sequence[UavNow], targets: Sequence[NewTarget], obstacles=(),
                   legs: Legs | None = None, readies: Mapping[int, float] | None = None) -> Updates:
    """Insert each target (earliest deadline first) where it keeps every deadline with the smallest
    detour (then the earliest finish); when no place keeps them all, where the added lateness is
    smallest (marked late). `legs`: the run's flight-time table (a fresh one when None); `readies`:
    target id -> ready time, for the targets that have one."""
    boxes = _boxes(obstacles)
    upd = Updates()
    if not uavs:
        upd.unplaced = [t.target for t in targets]
        return upd
    fl = _Fleet(uavs, _legs(obstacles, legs), readies or {})
    uids = [u.uav for u in uavs]
    changed: set[int] = set()
    for nt in sorted(targets, key=lambda x: (x.deadline, x.target)):
        c = fl.node(nt)
        ready = fl.ready(nt)
        p = fl.eng.best(c, [fl.uavs[uid].work for uid in uids], nt.deadline, ready)
        uid = uids[p.route]
        fl.targets[uid][c] = (nt.target, tuple(nt.position))
        fl.eng.insert(p, c, fl.uavs[uid].work, nt.deadline, ready)
        changed.add(uid)
        upd.placed[nt.target] = Placement(nt.target, uid, p.index, p.finish, p.late > LATE_EPS, p.late)
    epochs = {t.target: t.epoch for t in targets}
    for uid in uids:
        if uid not in changed:
            continue
        upd.schedules[uid] = fl.schedule(uid, epochs, boxes)
        r = fl.row[uid]
        upd.late_by[uid] = r.lateness()
        for k, ((t, _, _, dl), end) in enumerate(zip(fl.order(uid), r.ends)):   # later insertions moved earlier ones
            if t in upd.placed:
                p = upd.placed[t]
                upd.placed[t] = Placement(t, uid, k, float(end), p.late, max(0.0, float(end) - dl))
    return upd


def reorder(uavs: Sequence[UavNow], orders: dict[int, Sequence[int]], info: dict[int, NewTarget],
            obstacles=(), legs: Legs | None = None, readies: Mapping[int, float] | None = None) -> Updates:
    """Schedules whose movable part (after each UAV's current visit) follows `orders[uav]` (target
    ids; e.g. a whole re-plan by groundstation.planner.replan). `info` gives position, deadline and
    epoch of every target that changes hands; a UAV's own targets keep their metadata (their times,
    waits and slack re-computed)."""
    boxes = _boxes(obstacles)
    upd = Updates()
    fl = _Fleet(uavs, _legs(obstacles, legs), readies or {})
    for u in uavs:
        mine = fl.known[u.uav]
        fixed_ids = {v.target for v in fl.fixed[u.uav]}
        order = [t for t in orders.get(u.uav, ()) if t not in fixed_ids]
        if order == [t for t, *_ in fl.order(u.uav)]:
            continue
        route, epochs, ready = [], {}, []
        for t in order:
            if t in mine:
                v = mine[t]
                route.append((t, v.position, v.hold, v.meta.deadline))
                ready.append(ready_of(v, fl.readies))
            elif t in info:
                nt = info[t]
                route.append((t, tuple(nt.position), u.work, nt.deadline))
                ready.append(fl.ready(nt))
                epochs[t] = nt.epoch
            else:
                raise ValueError(f"target {t} has neither a visit on UAV {u.uav} nor an entry in info")
        r = fl.set_order(u.uav, route, ready)
        upd.schedules[u.uav] = fl.schedule(u.uav, epochs, boxes)
        upd.late_by[u.uav] = r.lateness()
        for k, ((t, _, _, dl), end) in enumerate(zip(route, r.ends)):
            if t in epochs:
                upd.placed[t] = Placement(t, u.uav, k, float(end), float(end) > dl + LATE_EPS,
                                          max(0.0, float(end) - dl))
    return upd


def lateness(uavs: Sequence[UavNow], upd: Updates, obstacles=(), legs: Legs | None = None,
             readies: Mapping[int, float] | None = None) -> float:
    """Predicted total lateness of every UAV's remaining work after applying `upd`."""
    rest = [u for u in uavs if u.uav not in upd.late_by]
    total = sum(upd.late_by.get(u.uav, 0.0) for u in uavs)
    if rest:
        total += _Fleet(rest, _legs(obstacles, legs), readies or {}).eng.lateness()
    return total
