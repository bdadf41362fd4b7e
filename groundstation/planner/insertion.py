"""Incremental insertion: where one more target costs least in routes already flown, priced on arrays.

Why: at run time a lost UAV's orphans (or an operator's new target) go into the remaining routes of
the others. Re-timing every whole route in Python for every candidate place of every orphan on every
UAV (20 x 49 x 21 x 20 flight computations at 1000 targets / 50 UAVs) took the ground station's loop
away for minutes. Here a route is an array of nodes with its end times; a place is priced from three
legs read in a flight-time table and the route's own end times and deadlines, all places of all
routes at once per target, so pricing a target costs O(places), not O(places x route length) flights.

The model is the planner's (groundstation.planner.evaluator): a UAV works a target as soon as it
arrives unless the target's ready time is later (start = max(arrival, ready), the only waits), then
holds `hold`. A detour `delta_i` at place i (how much later the next visit is reached) is eaten by
the waits after it, so visit j >= i ends later by shift_ij = max(0, delta_i - waits of visits i..j):

    added lateness(i) = max(0, finish_c - dl_c) + sum_{j >= i} max(0, end_j + shift_ij - dl_j) - max(0, end_j - dl_j)

Flight times are the planner's (groundstation.planner.instance: the shared flight model, around
boxes, every corner a stop); `Legs` seeds its table from an Instance and grows it for points the
instance does not hold (added targets, a UAV between targets).

    legs = Legs.of_instance(build(scenario), {type_index: (cruise, accel)})    # or Legs(obstacles)
    eng = Insertion(legs)
    r = eng.route(uav=2, kind=(12.0, 3.0), start=legs.node(("t", 7), pos7), t0=80.0,
                  nodes=[...], holds=[...], deadlines=[...])
    best = eng.best(c_node, hold_of={route: w}, deadline=250.0)   # Place(route, index, finish, late, detour)
    eng.insert(best, c_node, hold, deadline)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Hashable, Sequence

import numpy as np

from swarmlink.flightmodel import DEFAULT_MARGIN, PathOracle, leg_times, path_time

LATE_EPS = 1e-6          # s of added lateness below which a place keeps every deadline
SAME_M = 0.05            # m: a mission's positions are quantized by MAVLink (1e-7 degree, about 1 cm)
POINT_GRID = 1.0         # m: free points closer than this share a node (a flight-time error of ~0.1 s)
GROW = 256               # nodes added to the table's capacity when it is full
Kind = tuple[float, float]   # (cruise speed, max acceleration): what a flight time depends on


class Legs:
    """Flight times between nodes (targets, or points a UAV flies from), one square table per UAV kind.

    Rows and columns are node indices; flights are symmetric (the flight model's are). A node is
    named by a key (("t", target id) or ("p", position)); `node(key, pos)` adds it on first use with
    one vectorized distance row against every node already known.
    """

    def __init__(self, obstacles=(), margin: float = DEFAULT_MARGIN, capacity: int = 64):
        boxes = [(tuple(o.min), tuple(o.max)) if hasattr(o, "min") else o for o in obstacles]
        self.oracle = PathOracle(boxes, margin)
        self._init(capacity)

    def _init(self, capacity: int) -> None:
        self.index: dict[Hashable, int] = {}
        self._pts: list[tuple[float, float, float]] = []     # node positions as tuples (cheap lookups)
        self.pos = np.zeros((capacity, 3))
        self.dist = np.zeros((capacity, capacity))
        self.fly: dict[Kind, np.ndarray] = {}
        self.k = 0

    @classmethod
    def of_instance(cls, inst, kinds: dict[int, Kind]) -> "Legs":
        """Seeded with a planner Instance's nodes (its targets as ("t", id), its starts as points)
        and its flight tables (kinds: the Instance's type index -> its UAVs' kind)."""
        self = cls.__new__(cls)
        self.oracle = inst.oracle
        n, m = inst.n, inst.m
        k = n + m
        self._init(k + 64)
        self.pos[:k] = inst.pos
        self.dist[:k, :n] = inst.dist
        self.dist[:n, n:k] = inst.dist[n:k, :n].T
        if m:
            self.dist[n:k, n:k] = self.oracle.distance_matrix(inst.pos[n:k], inst.pos[n:k])
        for ti, kind in kinds.items():
            f = self._table(kind)
            f[:k, :n] = inst.fly[ti]
            f[:n, n:k] = inst.fly[ti][n:k, :n].T
            if m:
                f[n:k, n:k] = self._times(inst.pos[n:k], self.dist[n:k, n:k], kind, inst.pos[n:k])
        for i, tid in enumerate(inst.target_ids):
            self.index[("t", tid)] = i
        for j in range(m):
            self.index.setdefault(("p", tuple(map(float, inst.pos[n + j]))), n + j)
        self.k = k
        self._pts = [tuple(map(float, q)) for q in inst.pos]
        for kind in kinds.values():          # kinds the instance's tables did not hold are computed
            if kind not in self.fly:
                self._fill(kind)
        return self

    # -- nodes -----------------------------------------------------------------------------------
    def node(self, key: Hashable, pos: Sequence[float], exact: bool = True) -> int:
        """The node of `key` (added, with its flights to every known node, if new). A target key
        whose position moved is re-keyed as a point (the table never lies about a place)."""
        p = (float(pos[0]), float(pos[1]), float(pos[2]))
        i = self.index.get(key)
        if i is not None and not exact:
            return i
        if i is not None:
            q = self._pts[i]
            if abs(q[0] - p[0]) <= SAME_M and abs(q[1] - p[1]) <= SAME_M and abs(q[2] - p[2]) <= SAME_M:
                return i
        if i is not None:
            key = ("p", tuple(round(x / POINT_GRID) for x in p))
            i = self.index.get(key)
            if i is not None:
                return i
        return self._add(key, p)

    def point(self, pos: Sequence[float]) -> int:
        """The node of a free point (a UAV between targets), one per POINT_GRID cell: a loitering
        UAV's position jitters, and a node per reading would grow the table without end."""
        return self.node(("p", tuple(round(float(x) / POINT_GRID) for x in pos)), pos, exact=False)

    def _add(self, key: Hashable, p: tuple) -> int:
        if self.k == len(self.pos):
            self._grow(len(self.pos) + GROW)
        i = self.k
        self.pos[i] = p
        d = self.oracle.distance_matrix([p], self.pos[:i + 1])[0] if i else np.zeros(1)
        d[i] = 0.0
        self.dist[i, :i + 1] = d
        self.dist[:i + 1, i] = d
        for kind, f in self.fly.items():
            t = self._times(np.array([p]), d[None, :], kind, self.pos[:i + 1])[0]
            f[i, :i + 1] = t
            f[:i + 1, i] = t
        self.index[key] = i
        self._pts.append(p)
        self.k = i + 1
        return i

    def _grow(self, cap: int) -> None:
        k = self.k
        pos, dist = np.zeros((cap, 3)), np.zeros((cap, cap))
        pos[:k], dist[:k, :k] = self.pos[:k], self.dist[:k, :k]
        self.pos, self.dist = pos, dist
        for kind, f in list(self.fly.items()):
            g = np.zeros((cap, cap))
            g[:k, :k] = f[:k, :k]
            self.fly[kind] = g

    # -- flight times -----------------------------------------------------------------------------
    def _table(self, kind: Kind) -> np.ndarray:
        f = self.fly.get(kind)
        if f is None:
            f = self.fly[kind] = np.zeros_like(self.dist)
        return f

    def _fill(self, kind: Kind) -> None:
        k = self.k
        self._table(kind)[:k, :k] = self._times(self.pos[:k], self.dist[:k, :k], kind, self.pos[:k])

    def _times(self, src: np.ndarray, dist: np.ndarray, kind: Kind, dst: np.ndarray) -> np.ndarray:
        """Flight times src x dst for `dist` (flight distances): one leg when straight, else the
        polyline around the boxes with a stop at every corner (the flight model's rule)."""
        speed, accel = kind
        t = leg_times(dist, speed, accel)
        if len(self.oracle.lo):
            straight = np.linalg.norm(src[:, None, :] - dst[None, :, :], axis=2)
            for a, b in np.argwhere(dist > straight + 1e-9):
                t[a, b] = path_time(self.oracle.path(src[a], dst[b]), speed, accel)
        return t

    def table(self, kind: Kind) -> np.ndarray:
        """The flight-time table of `kind` (rows and columns: nodes; computed on first use)."""
        if kind not in self.fly:
            self._fill(kind)
        return self.fly[kind]

    def time(self, kind: Kind, a: int, b: int) -> float:
        return float(self.table(kind)[a, b])


@dataclass
class Route:
    """One UAV's movable part: from node `start`, free there at `t0`, then `nodes` in order."""
    uav: int
    kind: Kind
    start: int
    t0: float
    nodes: list[int]
    holds: list[float]
    deadlines: list[float]
    readies: list[float] = field(default_factory=list)     # earliest start at each node (0: none)
    ends: np.ndarray = field(default=None, repr=False)      # (L,) end of the work at each node
    legs: np.ndarray = field(default=None, repr=False)      # (L,) flight into each node
    waits: np.ndarray = field(default=None, repr=False)     # (L,) wait at each node for its ready time

    @property
    def end(self) -> float:
        return float(self.ends[-1]) if len(self.nodes) else self.t0

    def lateness(self) -> float:
        return float(np.maximum(0.0, self.ends - np.asarray(self.deadlines)).sum()) if self.nodes else 0.0


@dataclass(frozen=True)
class Place:
    route: int           # index among the engine's routes
    index: int           # position in that route's nodes
    finish: float        # end of the inserted target's work
    late: float          # lateness it adds (its own and the others')
    detour: float        # how much later the route ends

    @property
    def keeps_deadlines(self) -> bool:
        return self.late <= LATE_EPS


class Insertion:
    """Routes as arrays and the cheapest place for one more target in any of them.

    Every route's places are also held in padded (routes x width) arrays - the node before each
    place, when the UAV is free there, the leg it replaces, the ends and deadlines after it - so a
    target is priced at every place of every route in a few array operations."""

    def __init__(self, legs: Legs):
        self.legs = legs
        self.routes: list[Route] = []
        self._w = 0                     # padded width: places of the longest route, with room to grow

    def route(self, *, uav: int, kind: Kind, start: int, t0: float, nodes: Sequence[int],
              holds: Sequence[float], deadlines: Sequence[float], readies: Sequence[float] | None = None) -> Route:
        r = Route(uav, (float(kind[0]), float(kind[1])), int(start), float(t0), list(map(int, nodes)),
                  list(map(float, holds)), list(map(float, deadlines)), _readies(readies, len(nodes)))
        self._retime(r)
        self.routes.append(r)
        self._w = 0                     # padded again on the next pricing
        return r

    def reroute(self, r: Route, nodes: Sequence[int], holds: Sequence[float], deadlines: Sequence[float],
                readies: Sequence[float] | None = None) -> None:
        """Give route `r` another order (its start and free time stay)."""
        r.nodes, r.holds, r.deadlines = list(map(int, nodes)), list(map(float, holds)), list(map(float, deadlines))
        r.readies = _readies(readies, len(r.nodes))
        self._retime(r)
        self._w = 0

    def _retime(self, r: Route) -> None:
        f = self.legs.table(r.kind)
        seq = np.array([r.start] + r.nodes, dtype=int)
        r.legs = f[seq[:-1], seq[1:]] if len(r.nodes) else np.zeros(0)
        r.waits = np.zeros(len(r.nodes))
        if not r.nodes:
            r.ends = np.zeros(0)
        elif max(r.readies) <= 0.0:       # nothing to wait for: one cumulative sum
            r.ends = r.t0 + np.cumsum(r.legs + np.asarray(r.holds, dtype=float))
        else:
            r.ends, t = np.zeros(len(r.nodes)), r.t0
            for q, (leg, hold, ready) in enumerate(zip(r.legs.tolist(), r.holds, r.readies)):
                arrive = t + leg
                r.waits[q] = max(0.0, ready - arrive)
                t = r.ends[q] = arrive + r.waits[q] + hold

    # -- the padded arrays -------------------------------------------------------------------------
    def _pad(self) -> None:
        R = len(self.routes)
        self._w = W = max([len(r.nodes) for r in self.routes] + [0]) + 8
        self.PREV = np.zeros((R, W), dtype=int)
        self.NEXT = np.zeros((R, W), dtype=int)
        self.BEGIN = np.zeros((R, W))
        self.LEG = np.zeros((R, W))
        self.ENDS = np.zeros((R, W))
        self.DL = np.full((R, W), np.inf)
        self.BASE = np.zeros((R, W))
        self.CW = np.zeros((R, W))         # waits of visits 0..j, cumulative
        self.CWB = np.zeros((R, W))        # waits of the visits before place i
        self.L = np.zeros(R, dtype=int)
        self.UAV = np.array([r.uav for r in self.routes], dtype=float)
        self.kinds: dict[Kind, np.ndarray] = {}
        for k, r in enumerate(self.routes):
            self._row(k)
            self.kinds.setdefault(r.kind, [])
        for kind in self.kinds:
            self.kinds[kind] = np.array([k for k, r in enumerate(self.routes) if r.kind == kind], dtype=int)
        self.LATER = np.arange(W)[None, :] >= np.arange(W)[:, None]      # (place i, visit j): j >= i

    def _row(self, k: int) -> None:
        r, L = self.routes[k], len(self.routes[k].nodes)
        self.L[k] = L
        self.PREV[k, :L + 1] = [r.start] + r.nodes
        self.BEGIN[k, 0] = r.t0
        self.BEGIN[k, 1:L + 1] = r.ends
        self.NEXT[k, :L] = r.nodes
        self.LEG[k, :L] = r.legs
        self.LEG[k, L:] = 0.0
        self.ENDS[k, :L] = r.ends
        self.DL[k, :L] = r.deadlines
        self.DL[k, L:] = np.inf
        self.BASE[k, :L] = np.maximum(0.0, r.ends - np.asarray(r.deadlines))
        self.BASE[k, L:] = 0.0
        cw = np.cumsum(r.waits)
        self.CW[k, :L] = cw
        self.CW[k, L:] = cw[-1] if L else 0.0
        self.CWB[k, 0] = 0.0
        self.CWB[k, 1:L + 1] = cw
        self.CWB[k, L + 1:] = cw[-1] if L else 0.0

    def places(self, c: int, holds: Sequence[float], deadline: float, ready: float = 0.0) -> tuple[np.ndarray, ...]:
        """(finish, added lateness, detour, valid) of node `c` (workable from `ready` on) at every place
        of every route, as (routes x width) arrays; holds[k]: its hold on route k; detour: how much
        later the route ends."""
        if self._w == 0:
            self._pad()
        R, W = self.PREV.shape
        into, back = np.zeros((R, W)), np.zeros((R, W))
        for kind, rows in self.kinds.items():
            fc = self.legs.table(kind)[c]
            into[rows] = fc[self.PREV[rows]]
            back[rows] = fc[self.NEXT[rows]]
        cols = np.arange(W)[None, :]
        has_next = cols < self.L[:, None]
        w = np.asarray(holds, dtype=float)[:, None]
        finish = np.maximum(self.BEGIN + into, ready) + w
        # how much later the next visit is reached (the old arrival there: BEGIN + LEG)
        delta = np.where(has_next, finish + back - self.BEGIN - self.LEG, finish - self.BEGIN)
        shift = np.maximum(0.0, delta[:, :, None] - (self.CW[:, None, :] - self.CWB[:, :, None]))
        shifted = np.maximum(0.0, self.ENDS[:, None, :] + shift - self.DL[:, None, :]) - self.BASE[:, None, :]
        late = np.maximum(0.0, finish - deadline) + np.where(self.LATER[None], shifted, 0.0).sum(axis=2)
        last = np.maximum(self.L - 1, 0)[:, None]
        detour = np.where(has_next, np.take_along_axis(shift, np.broadcast_to(last[:, :, None], (R, W, 1)),
                                                       axis=2)[:, :, 0], delta)
        return finish, late, detour, cols <= self.L[:, None]

    def best(self, c: int, holds: Sequence[float], deadline: float, ready: float = 0.0) -> Place | None:
        """The cheapest place for node `c` (holds[k]: its hold on route k; workable from `ready`):
        first one that keeps every deadline, then the least added lateness, the smallest detour, the
        earliest finish, the lowest UAV id, the earliest place (rounded to ms, so float noise decides
        nothing)."""
        if not self.routes:
            return None
        finish, late, detour, valid = self.places(c, holds, deadline, ready)
        k, i = np.nonzero(valid)
        f, lt, d = finish[k, i], late[k, i], detour[k, i]
        j = int(np.lexsort((i, self.UAV[k], f, np.round(d, 3), np.round(lt, 3), lt > LATE_EPS))[0])
        return Place(int(k[j]), int(i[j]), float(f[j]), float(lt[j]), float(d[j]))

    def insert(self, p: Place, c: int, hold: float, deadline: float, ready: float = 0.0) -> None:
        r = self.routes[p.route]
        r.nodes.insert(p.index, int(c))
        r.holds.insert(p.index, float(hold))
        r.deadlines.insert(p.index, float(deadline))
        r.readies.insert(p.index, float(ready))
        self._retime(r)
        if self._w and len(r.nodes) < self._w:
            self._row(p.route)
        else:
            self._w = 0

    def lateness(self) -> float:
        return sum(r.lateness() for r in self.routes)


def _readies(readies: Sequence[float] | None, n: int) -> list[float]:
    out = [0.0] * n if readies is None else list(map(float, readies))
    if len(out) != n:
        raise ValueError(f"{len(out)} ready times for {n} nodes")
    return out
