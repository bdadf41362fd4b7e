"""A UAV's planned route <-> its MAVLink mission with slack metadata.

The layout itself lives in swarmlink.mavlink.slackmeta (the agent needs it too); this module only maps the
planner's Route/Visit and the scenario (origin, UAV type times, deadlines, end mode) onto it, and
back. Planner objects are read by attribute (`route.uav`, `route.schedule[i].target/arrival/start/
slack/latest_start/path`), so any object of that shape works.

The flavor says which autopilot the mission is for (slackmeta.flavor_for(autopilot seam)): an
ArduPilot script-carrier mission gets its holds rounded up to the whole seconds ArduCopter keeps; a
sidecar flavor (PX4) gets its metadata as a Sidecar beside the items (build_mission_with_sidecar).
`refusals` checks missions against the autopilot's storage (capacity, accept list) before any is
uploaded: ArduPilot writes items as they arrive, so a refusal mid-upload leaves half a mission.
"""
from __future__ import annotations

import tomllib
from typing import Any, Iterable, Sequence

from groundstation.scenario import Scenario, dumps
from swarmlink.mavlink.autopilots.storage import MissionStorage
from swarmlink.mavlink.carriers import Sidecar
from swarmlink.mavlink.items import MissionItem, mavlink
from swarmlink.mavlink.slackmeta import (ARDUPILOT, Flavor, MissionFormatError, MissionSchedule, MissionVisit,
                                         WAIT_MIN, TargetMeta, decode, encode, encode_with_sidecar, round_hold)

__all__ = ["schedule_of", "build_mission", "build_missions", "build_mission_with_sidecar", "decode_mission",
           "refusals", "plan_message", "MissionFormatError"]


def _return_path(scenario: Scenario, last, start) -> tuple:
    """Waypoints around obstacles from the last target back to the start (end = return)."""
    if not scenario.obstacles:
        return ()
    try:
        from swarmlink.flightmodel import shortest_path
    except ImportError:           # flight model not available: RTL flies straight
        return ()
    pts = list(shortest_path(tuple(last), tuple(start), scenario.obstacles))
    return tuple(tuple(map(float, p)) for p in pts[1:-1])


def _target_id(v: Any) -> int:
    t = v.target
    return int(getattr(t, "id", t))


def schedule_of(scenario: Scenario, route: Any, version: int = 0, flavor: Flavor = ARDUPILOT) -> MissionSchedule:
    """The MissionSchedule of one planned route (`route.uav` id, `route.schedule` visits in order); the
    hold at a target is the UAV type's work time as the flavor's autopilot keeps it (round_hold, the
    value the planner planned with), and a planned wait for a ready time (start - arrival) is a
    NAV_DELAY at the target, so the mission flies the planned schedule."""
    uav = scenario.uav(int(getattr(route.uav, "id", route.uav)))
    work = round_hold(flavor, scenario.type_of(uav.id).work_time)
    visits = []
    for v in route.schedule:
        tid = _target_id(v)
        target = scenario.target(tid)
        meta = TargetMeta(target=tid, deadline=target.deadline, slack=float(v.slack),
                          latest_start=float(v.latest_start), start=float(v.start),
                          arrival=float(getattr(v, "arrival", v.start)), version=int(version))
        path = tuple(tuple(map(float, p)) for p in (getattr(v, "path", None) or ()))
        wait = float(v.start) - float(getattr(v, "arrival", v.start))    # for a ready time: flown as a NAV_DELAY
        visits.append(MissionVisit(meta=meta, position=target.position, hold=work, path=path,
                                   wait=wait if wait >= WAIT_MIN else 0.0))
    ret = ()
    if scenario.mission.end == "return":
        home = tuple(tuple(map(float, p)) for p in (getattr(route, "home_path", None) or ()))
        if home:                  # the planner's path back: corners, then the start (RTL flies that leg)
            ret = home[:-1] if max(abs(a - b) for a, b in zip(home[-1], uav.start)) < 1e-3 else home
        else:
            last = visits[-1].position if visits else uav.start
            ret = _return_path(scenario, last, uav.start)
    return MissionSchedule(start=uav.start, visits=tuple(visits), end=scenario.mission.end, return_path=ret)


def build_mission(scenario: Scenario, route: Any, *, version: int = 0,
                  flavor: Flavor = ARDUPILOT) -> list[MissionItem]:
    """The mission items (seq 0..n-1) to upload to the route's UAV."""
    return encode(schedule_of(scenario, route, version, flavor), scenario.mission.origin, flavor)


def build_mission_with_sidecar(scenario: Scenario, route: Any, *, version: int = 0, flavor: Flavor,
                               storage: MissionStorage | None = None) -> tuple[list[MissionItem], Sidecar]:
    """The items and their metadata Sidecar, bound to the items as the autopilot's `storage` keeps them."""
    return encode_with_sidecar(schedule_of(scenario, route, version, flavor), scenario.mission.origin, flavor,
                               storage)


def refusals(missions: dict[int, Sequence[MissionItem]], storage: MissionStorage) -> dict[int, str]:
    """{uav id: why its vehicle would refuse the mission} for the missions that do not fit `storage`
    (too many items, or an item it does not accept): report it before flying, never upload half."""
    out = {}
    for uav, items in missions.items():
        bad = storage.first_refusal(list(items))
        if bad is None:
            continue
        k, code = bad
        name = mavlink.enums["MAV_MISSION_RESULT"][code].name
        if code == mavlink.MAV_MISSION_NO_SPACE:
            out[uav] = f"{len(items)} items, the {storage.name} store keeps {storage.capacity} ({name})"
        else:
            out[uav] = f"item {k} (command {items[k].command}) refused: {name}"
    return out


def build_missions(scenario: Scenario, plan: Any, *, version: int = 0,
                   flavor: Flavor = ARDUPILOT) -> dict[int, list[MissionItem]]:
    """{uav id: mission items} for every UAV of the scenario; a UAV without targets gets take-off + end."""
    by_uav = {int(getattr(r.uav, "id", r.uav)): r for r in plan.routes}
    out = {}
    for u in scenario.uavs:
        route = by_uav.get(u.id)
        if route is None:
            out[u.id] = encode(MissionSchedule(start=u.start, visits=(), end=scenario.mission.end),
                               scenario.mission.origin, flavor)
        else:
            out[u.id] = build_mission(scenario, route, version=version, flavor=flavor)
    return out


def decode_mission(scenario: Scenario, items: Sequence[MissionItem] | Iterable[MissionItem],
                   flavor: Flavor | None = None) -> MissionSchedule:
    """A downloaded mission back to its schedule (times, slack, deadlines, paths in scenario ENU)."""
    return decode(items, scenario.mission.origin, flavor)


def plan_message(scenario: Scenario, plan: Any, mission_start: float | None = None) -> dict:
    """The `plan` dict of the gcs_plan bus message the agents read: the plan as `swarm plan --json`
    prints it, the scenario document (so an agent started without --scenario learns its UAV type,
    the origin and the obstacles) and the mission start in the autopilots' boot seconds."""
    d = dict(plan.to_dict()) if hasattr(plan, "to_dict") else {}
    d["scenario"] = tomllib.loads(dumps(scenario))
    if mission_start is not None:
        d["mission_start"] = float(mission_start)
    return d
