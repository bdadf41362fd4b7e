"""A scenario as arrays: the planner's view of the problem, built once per plan.

Node numbering: targets are 0..N-1 (in scenario order), UAV m's start is node N+m. Flight times
come from `swarmlink.flightmodel` (shortest path around the boxes, every corner a rest-to-rest
stop), one matrix per UAV type; distances are flight distances. A UAV's work time at a target is
what its autopilot will hold there (`slackmeta.kept_work`: ArduCopter keeps whole seconds), the
same value the mission builder writes, so the planned schedule is the flown one. Flights are symmetric, so a leg
back to a start (mission end "return") reads the same matrices.
"""
from __future__ import annotations

import dataclasses
import math
from array import array
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from groundstation.scenario import Scenario
from swarmlink.flightmodel import DEFAULT_MARGIN, PathOracle, leg_times, path_time
from swarmlink.mavlink.slackmeta import kept_work

# SetC rule (paper, eq. 12: "SetC_k identified statically by geographical proximity"): SetC_k is
# the FLEX_K targets nearest to k by flight distance. A UAV m is a collaboration candidate for a
# target k it does not own in its window between consecutive visits i -> j when i or j is in
# SetC_k (for the first window, from its start, when j is).
FLEX_K = 4


@dataclass
class Instance:
    scenario: Scenario
    target_ids: tuple[int, ...]
    uav_ids: tuple[int, ...]
    pos: np.ndarray            # (N+M, 3) node positions
    deadline: np.ndarray       # (N,)
    work: np.ndarray           # (M,) detect + handle + assess of each UAV, as its autopilot holds it (kept_work)
    detect: np.ndarray         # (M,)
    handle: np.ndarray         # (M,)
    assess: np.ndarray         # (M,)
    uav_type: np.ndarray       # (M,) index into fly
    dist: np.ndarray           # (N+M, N) flight distance node -> target
    fly: np.ndarray            # (types, N+M, N) flight time node -> target for each UAV type
    setc: list[list[int]]      # per target k: SetC_k, its FLEX_K nearest targets
    cand: list[list[int]]      # per target x: the targets k with x in SetC_k
    returns: bool              # UAVs fly back to their start after the last target
    ret_dist: np.ndarray       # (N, M) flight distance target -> UAV m's home (its scenario start)
    ret_fly: np.ndarray        # (N, M) flight time of that leg for UAV m
    ready: np.ndarray          # (M,) mission time at which UAV m is free at its start node (0 unless re-planning)
    oracle: PathOracle
    release: np.ndarray = None   # (N,) earliest detect start at each target (its `ready`), 0 if none
    demand: np.ndarray = None    # (N,) payload each target uses up
    capacity: np.ndarray = None  # (M,) payload UAV m may still spend (inf: no limit)
    endurance: np.ndarray = None  # (M,) latest mission time UAV m may end (back home if "return"; inf: none)
    _rows: dict = field(default_factory=dict, repr=False)

    @property
    def n(self) -> int:
        return len(self.target_ids)

    @property
    def m(self) -> int:
        return len(self.uav_ids)

    def tindex(self, tid: int) -> int:
        return self._tix[tid]

    def uindex(self, uid: int) -> int:
        return self._uix[uid]

    def __post_init__(self):
        self._tix = {t: i for i, t in enumerate(self.target_ids)}
        self._uix = {u: i for i, u in enumerate(self.uav_ids)}
        n, m = len(self.target_ids), len(self.uav_ids)
        self.release = np.zeros(n) if self.release is None else np.asarray(self.release, dtype=float)
        self.demand = np.zeros(n) if self.demand is None else np.asarray(self.demand, dtype=float)
        self.capacity = np.full(m, np.inf) if self.capacity is None else np.asarray(self.capacity, dtype=float)
        self.endurance = np.full(m, np.inf) if self.endurance is None else np.asarray(self.endurance, dtype=float)

    @property
    def timed(self) -> bool:
        """Some target has a ready time (a UAV may have to wait there)."""
        return bool(np.any(self.release > 0.0))

    @property
    def limited(self) -> bool:
        """Some UAV has a capacity or an endurance to keep."""
        return bool(np.isfinite(self.capacity).any() or np.isfinite(self.endurance).any())

    def fly_rows(self, m: int) -> list:
        """Flight-time rows for UAV m as compact Python arrays (fast scalar access in the annealer)."""
        k = ("fly", int(self.uav_type[m]))
        if k not in self._rows:
            self._rows[k] = [array("d", r.tobytes()) for r in self.fly[self.uav_type[m]]]
        return self._rows[k]

    def deadline_list(self) -> list[float]:
        if "dl" not in self._rows:
            self._rows["dl"] = self.deadline.tolist()
        return self._rows["dl"]

    def release_list(self) -> list[float]:
        if "rel" not in self._rows:
            self._rows["rel"] = self.release.tolist()
        return self._rows["rel"]

    def demand_list(self) -> list[float]:
        if "dem" not in self._rows:
            self._rows["dem"] = self.demand.tolist()
        return self._rows["dem"]

    def dist_rows(self) -> list:
        if "dist" not in self._rows:
            self._rows["dist"] = [array("d", r.tobytes()) for r in self.dist]
        return self._rows["dist"]

    def path(self, a: int, b: int) -> tuple:
        """ENU points flown from node a to node b (corners then b itself, a excluded)."""
        return self.oracle.path(self.pos[a], self.pos[b])[1:]


def build(scenario: Scenario, margin: float = DEFAULT_MARGIN, uav_starts: dict[int, tuple] | None = None,
          uav_ids: tuple[int, ...] | None = None, target_ids: tuple[int, ...] | None = None,
          ready: dict[int, float] | None = None, spent: dict[int, float] | None = None) -> Instance:
    """Arrays for `scenario`; optionally a subset of UAVs / targets, overridden start points, the
    time each UAV is free and the payload each has spent already (what re-planning needs: UAVs
    where they are now, only the work left)."""
    uids = tuple(u.id for u in scenario.uavs) if uav_ids is None else tuple(uav_ids)
    tids = tuple(t.id for t in scenario.targets) if target_ids is None else tuple(target_ids)
    starts = dict(uav_starts or {})
    by_id = {t.id: t for t in scenario.targets}
    tgt = [by_id[t] if t in by_id else scenario.target(t) for t in tids]   # (the latter: its KeyError)
    tpos = [t.position for t in tgt]
    spos = [tuple(starts.get(u, scenario.uav(u).start)) for u in uids]
    pos = np.array(tpos + spos, dtype=float).reshape(-1, 3)
    n, m = len(tids), len(uids)
    oracle = PathOracle([(o.min, o.max) for o in scenario.obstacles], margin)
    dist = oracle.distance_matrix(pos, pos[:n]) if n else np.zeros((n + m, 0))
    types = [scenario.type_of(u) for u in uids]
    tnames = list(dict.fromkeys(t.name for t in types))
    tobj = {t.name: t for t in types}
    uav_type = np.array([tnames.index(t.name) for t in types], dtype=int)
    straight = np.linalg.norm(pos[:, None, :] - pos[None, :n, :], axis=2) if n else np.zeros((n + m, 0))
    bent = np.argwhere(dist > straight + 1e-9)
    fly = np.zeros((len(tnames), n + m, n))
    for ti, name in enumerate(tnames):
        t = tobj[name]
        fly[ti] = leg_times(dist, t.cruise_speed, t.max_accel)
        for a, b in bent:            # legs around boxes stop at every corner
            fly[ti, a, b] = path_time(oracle.path(pos[a], pos[b]), t.cruise_speed, t.max_accel)
    homes = np.array([scenario.uav(u).start for u in uids], dtype=float).reshape(-1, 3)
    ret_dist = oracle.distance_matrix(pos[:n], homes) if n else np.zeros((0, m))
    ret_fly = np.zeros((n, m))
    for j, u in enumerate(uids):
        t = types[j]
        ret_fly[:, j] = leg_times(ret_dist[:, j], t.cruise_speed, t.max_accel)
        for a in np.nonzero(ret_dist[:, j] > np.linalg.norm(pos[:n] - homes[j], axis=1) + 1e-9)[0]:
            ret_fly[a, j] = path_time(oracle.path(pos[a], homes[j]), t.cruise_speed, t.max_accel)
    k = min(FLEX_K, max(n - 1, 0))
    setc: list[list[int]] = []
    cand: list[list[int]] = [[] for _ in range(n)]
    d = dist[:n, :n] + dist[:n, :n].T          # symmetric anyway; robust to rounding
    np.fill_diagonal(d, np.inf)
    near = np.argsort(d, axis=1, kind="stable")[:, :k].tolist() if k else [[] for _ in range(n)]
    for a in range(n):
        setc.append(near[a])
        for x in near[a]:
            cand[x].append(a)
    return Instance(
        scenario=scenario, target_ids=tids, uav_ids=uids, pos=pos,
        deadline=np.array([t.deadline for t in tgt], dtype=float),
        work=np.array([kept_work(t.autopilot, t.work_time) for t in types], dtype=float),
        detect=np.array([t.detect for t in types], dtype=float),
        handle=np.array([t.handle for t in types], dtype=float),
        assess=np.array([t.assess for t in types], dtype=float),
        uav_type=uav_type, dist=dist, fly=fly, setc=setc, cand=cand,
        returns=scenario.mission.end == "return", ret_dist=ret_dist, ret_fly=ret_fly,
        ready=np.array([float((ready or {}).get(u, 0.0)) for u in uids]), oracle=oracle,
        release=np.array([t.ready for t in tgt], dtype=float),
        demand=np.array([t.demand for t in tgt], dtype=float),
        capacity=np.array([(math.inf if t.capacity is None else t.capacity) - float((spent or {}).get(u, 0.0))
                           for u, t in zip(uids, types)], dtype=float),
        endurance=np.array([math.inf if t.endurance is None else t.endurance for t in types], dtype=float))


def rounded(inst: Instance, fn: Callable[[np.ndarray], np.ndarray]) -> Instance:
    """`inst` with `fn` applied to every flight distance and time (e.g. a published table's
    rounding convention, such as DIMACS truncation to one decimal)."""
    return dataclasses.replace(inst, dist=fn(inst.dist), fly=fn(inst.fly), ret_dist=fn(inst.ret_dist),
                               ret_fly=fn(inst.ret_fly), _rows={})


def unservable(inst: Instance) -> list[int]:
    """Targets (indices) no UAV can serve from where it is: over every capacity, or not workable
    and (for "return") flown home within any endurance, flying straight to it at once (a ready
    time that leaves no room for the work counts too). Deadlines broken by flight are a late plan,
    not this."""
    if not inst.n:
        return []
    n, m = inst.n, np.arange(inst.m)
    arrive = inst.ready[:, None] + inst.fly[inst.uav_type[:, None], (n + m)[:, None], np.arange(n)[None, :]]
    end = np.maximum(arrive, inst.release[None, :]) + inst.work[:, None]
    home = end + (inst.ret_fly.T if inst.returns else 0.0)
    ok = (inst.demand[None, :] <= inst.capacity[:, None] + 1e-9) & (home <= inst.endurance[:, None] + 1e-3)
    ok &= (inst.release[None, :] <= 0.0) | (inst.release[None, :] + inst.work[:, None] <= inst.deadline[None, :] + 1e-3)
    return [int(j) for j in np.nonzero(~ok.any(axis=0))[0]]
