"""Where targets go while flying (a lost UAV's remaining ones, an operator's new one), without
stopping the run loop:

- at once, the cheapest insertion into the flying UAVs' remaining routes
  (groundstation.fleet.replan.insert_targets: the planner's insertion engine on a flight-time table
  built once per run from the planner's instance), applied when chosen;
- beside the loop, when that insertion leaves work late, a whole re-plan of everything not yet done
  (groundstation.planner.replan, warm-started from the flight plan, committed targets kept first) in
  a worker process (groundstation.fleet.replanner). Its answer is applied when it comes, only if
  the fleet has not changed under it (no vehicle lost or back, no target placed, handed over or
  added meanwhile: progress along the routes is fine) and only if it is predicted clearly less late
  than what flies now, since it re-uploads every changed mission.

The chosen schedules go to MissionOps, which uploads them once each vehicle is not holding.

    placer = Placer(scenario, plan, vehicles, targets, missions, log)
    placer.place([NewTarget(7, (x, y, z), 250.0, epoch=2)])   # {"placed": {7: (uav, finish, late)}, ...}
    upd, how = placer.propose([...]); placer.apply(upd, [...], how)    # weigh it first (groundstation.fleet.adds)
    placer.poll()                                             # every loop turn: a whole re-plan's answer
"""
from __future__ import annotations

import dataclasses
import logging
from typing import TYPE_CHECKING, Sequence

from groundstation.fleet.replan import NewTarget, Updates, UavNow, insert_targets, lateness, reorder
from groundstation.fleet.replanner import Job, Replanner
from groundstation.planner.insertion import Legs
from swarmlink.mavlink.slackmeta import kept_work

if TYPE_CHECKING:
    from groundstation.fleet.missionops import MissionOps
    from groundstation.fleet.state import RunLog, Targets, Vehicle, Vehicles
    from groundstation.scenario import Scenario

log = logging.getLogger("groundstation.fleet")
GLOBAL_MARGIN = 1.0        # s of predicted lateness a whole re-plan must save to be worth re-uploading all
GLOBAL_ITERATIONS = 4000   # annealing steps of the whole re-plan (deterministic)
GLOBAL_BUDGET = 20.0       # wall s the whole re-plan may take before its answer is dropped


class Placer:
    def __init__(self, scenario: Scenario, plan, vehicles: Vehicles, targets: Targets, missions: MissionOps,
                 log: RunLog, replanner: Replanner | None = None, legs: Legs | None = None):
        """replanner: where whole re-plans run (default: a worker process, started on first use);
        legs: the run's flight-time table (default: from the planner's instance of the scenario)."""
        self.scenario, self.plan, self.vehicles, self.targets, self.missions, self.log = \
            scenario, plan, vehicles, targets, missions, log
        self.replanner = replanner if replanner is not None else Replanner()
        self.legs = legs if legs is not None else flight_table(scenario)
        self.readies = {t.id: float(t.ready) for t in scenario.targets if t.ready > 0}   # what may not start sooner
        self.whole_replans = {"asked": 0, "applied": 0, "stale": 0, "not_better": 0, "failed": 0}
        self._again = False          # a placement came while a whole re-plan ran: ask again after it

    def close(self) -> None:
        self.replanner.close()

    def use(self, replanner: Replanner) -> None:
        """Run whole re-plans there from now on (the previous worker is ended)."""
        self.replanner.close()
        self.replanner = replanner

    def flying(self) -> list[Vehicle]:
        """Vehicles that can still take work: linked, armed, flying their mission, with a known schedule."""
        return [v for v in self.vehicles.alive() if v.tracker.fresh and v.link.in_mission
                and v.link.armed and v.mission_time() is not None]

    def place(self, targets: Sequence[NewTarget]) -> dict:
        """Place `targets` on the flying vehicles now; the uploads wait for any hold in progress."""
        upd, how = self.propose(targets)
        return self.apply(upd, targets, how)

    def propose(self, targets: Sequence[NewTarget]) -> tuple[Updates, str]:
        """(Updates, how) of the cheapest insertion for `targets`, not applied."""
        return insert_targets(self.uavs(), targets, self.scenario.obstacles, legs=self.legs,
                              readies=self.readies), "insertion"

    def apply(self, upd: Updates, targets: Sequence[NewTarget], how: str) -> dict:
        for uid, sched in upd.schedules.items():
            self.missions.replace(uid, sched)
        self.log.routes(upd.schedules, how + (f" (targets {sorted(t.target for t in targets)})" if targets else ""))
        for t in targets:
            self.targets.epochs[t.target] = t.epoch
        for p in upd.placed.values():
            self.log.say(f"target {p.target} -> UAV {p.uav} ({how}; predicted end {p.finish:.1f} s"
                         f"{', LATE' if p.late else ''})", "warning" if p.late else "info")
        if how == "insertion" and any(p.late for p in upd.placed.values()):
            self.ask_whole()
        return {"placed": {t: (p.uav, p.finish, p.late) for t, p in upd.placed.items()}, "unplaced": upd.unplaced,
                "how": how}

    def uavs(self) -> list[UavNow]:
        return [self._now_of(v) for v in self.flying()]

    def _now_of(self, v: Vehicle) -> UavNow:
        """The vehicle as insertion sees it; its work time is what its autopilot holds (kept_work: the
        planner's and the mission builder's value), so a placed target's predicted end is flown."""
        ty = self.scenario.type_of(v.uav)
        tr = v.tracker
        sched = self.missions.pending(v.uav) or tr.schedule
        holding = tr.current_target is not None and tr.current_target in tr.started and tr.current_target not in tr.done
        return UavNow(v.uav, sched, max(v.link.seq, 0), v.link.position or sched.start, v.mission_time(),
                      ty.cruise_speed, ty.max_accel, kept_work(ty.autopilot, ty.work_time), frozenset(tr.done),
                      tr.started.get(tr.current_target) if holding else None)

    # -- the whole re-plan, beside the loop --------------------------------------------------------
    def ask_whole(self) -> None:
        """Start a whole re-plan of what is left (one at a time; asked again after a running one)."""
        if self.replanner.busy:
            self._again = True
            return
        job = self._job()
        if job is not None and self.replanner.submit(job, GLOBAL_BUDGET):
            self._again = False
            self.whole_replans["asked"] += 1

    def poll(self) -> None:
        """A whole re-plan's answer: applied if still valid and clearly less late."""
        a = self.replanner.poll()
        if a is not None:
            self._answer(a)
        if self._again and not self.replanner.busy:
            self.ask_whole()

    def _basis(self) -> tuple:
        """What a whole re-plan's answer depends on, beyond progress along the routes."""
        tg = self.targets
        alive = frozenset(v.uav for v in self.vehicles.alive())
        return alive, tuple(sorted(tg.epochs.items())), frozenset(tg.deadlines), frozenset(tg.offered)

    def _routes(self) -> dict[int, tuple[int, ...]]:
        out = {}
        for v in self.vehicles.alive():
            s = self.missions.pending(v.uav) or v.tracker.schedule
            out[v.uav] = tuple(x.target for x in s.visits if x.target not in self.targets.done) if s else ()
        return out

    def _job(self) -> Job | None:
        from groundstation.planner.replan import FleetState
        from groundstation.scenario import Target
        uavs = self.uavs()
        if not uavs:
            return None
        tg = self.targets
        known = {t.id for t in self.scenario.targets}
        extra = tuple(Target(tid, tuple(tg.positions[tid]), dl) for tid, dl in tg.deadlines.items()
                      if tid not in known and tid not in tg.offered)
        committed = {}
        for u in uavs:
            tr = self.vehicles[u.uav].tracker
            if tr.current_target is not None and tr.current_target not in tg.done:
                committed[tr.current_target] = u.uav
        alive = {u.uav for u in uavs}
        done = frozenset(tg.done) | frozenset(tg.offered)      # offered targets are the swarm's to place
        state = FleetState(time=max(u.now for u in uavs), positions={u.uav: u.position for u in uavs},
                           done=done, committed=committed, lost=frozenset(v for v in self.vehicles if v not in alive))
        sc = dataclasses.replace(self.scenario, targets=tuple(self.scenario.targets) + extra)
        return Job(sc, state, seed=self.plan.seed, max_iter=GLOBAL_ITERATIONS, previous=self.plan,
                   basis=(self._basis(), self._routes()))

    def _answer(self, a) -> None:
        if a.error:
            self.whole_replans["failed"] += 1
            log.info("whole re-plan unavailable: %s", a.error)
            return
        basis, routes = a.job.basis
        now = self._routes()
        if basis != self._basis() or any(not _progressed(routes.get(u, ()), r) for u, r in now.items()):
            self.whole_replans["stale"] += 1
            log.info("whole re-plan after %.1f s: the fleet changed meanwhile, dropped", a.seconds)
            return
        uavs = self.uavs()
        upd, moved = self._updates(uavs, a.orders)
        boxes = self.scenario.obstacles
        if upd is None or lateness(uavs, upd, boxes, self.legs, self.readies) + GLOBAL_MARGIN >= \
                lateness(uavs, Updates(), boxes, self.legs, self.readies):
            self.whole_replans["not_better"] += 1
            log.info("whole re-plan after %.1f s: not clearly less late, kept the insertion", a.seconds)
            return
        self.whole_replans["applied"] += 1
        log.info("whole re-plan after %.1f s: applied", a.seconds)
        self.apply(upd, moved, "whole re-plan")

    def _updates(self, uavs: list[UavNow], orders: dict[int, list[int]]) -> tuple[Updates | None, list[NewTarget]]:
        """The answer's orders as schedule updates from where the UAVs are now (targets finished or
        begun since are left where they are), or None when it cannot be applied."""
        tg = self.targets
        fixed = {}
        for u in uavs:
            tr = self.vehicles[u.uav].tracker
            if tr.current_target is not None:
                fixed[tr.current_target] = u.uav
        orders = {u: [t for t in o if t not in tg.done and fixed.get(t, u) == u] for u, o in orders.items()}
        placed = {t for o in orders.values() for t in o} | set(fixed)
        if any(t not in placed for t in tg.deadlines if t not in tg.done and t not in tg.offered):
            log.info("whole re-plan not applicable: it leaves targets out")
            return None, []
        info = {}
        owner = {vis.target: u.uav for u in uavs for vis in u.schedule.visits}
        for uid, order in orders.items():
            for tid in order:                # targets that change hands get a new epoch
                if owner.get(tid) != uid and tid in tg.deadlines:
                    info[tid] = NewTarget(tid, tuple(tg.positions[tid]), tg.deadlines[tid], tg.epochs.get(tid, 0) + 1)
        try:
            return reorder(uavs, orders, info, self.scenario.obstacles, legs=self.legs,
                           readies=self.readies), list(info.values())
        except ValueError as e:
            log.info("whole re-plan not applicable: %s", e)
            return None, []


def _progressed(before: tuple[int, ...], now: tuple[int, ...]) -> bool:
    """`now` is `before` minus targets finished since (a suffix of it)."""
    return len(now) <= len(before) and before[len(before) - len(now):] == now


def flight_table(scenario: Scenario) -> Legs:
    """The run's flight-time table, seeded with the planner's instance of the scenario."""
    from groundstation.planner.instance import build
    inst = build(scenario)
    kinds = {}
    for m, uid in enumerate(inst.uav_ids):
        ty = scenario.type_of(uid)
        kinds[int(inst.uav_type[m])] = (float(ty.cruise_speed), float(ty.max_accel))
    return Legs.of_instance(inst, kinds)
