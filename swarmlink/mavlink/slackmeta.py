"""A UAV's schedule <-> a standard MAVLink mission that carries its slack metadata.

Shared by the ground station (which builds missions from a plan) and the vehicle agent (which reads
its mission back from the autopilot after a restart and re-encodes it when it takes over work), so
both sides agree on one layout. The layout (docs/mission-encoding-rules.md says why, per autopilot):

    [home]        seq 0, ArduPilot only (PX4 keeps home outside the mission): NAV_WAYPOINT, MAV_FRAME_GLOBAL
    NAV_TAKEOFF   to the start altitude, over the start point
    per target:   NAV_WAYPOINT hold 0 for each path point routing around obstacles
                  [a wait for the target's ready time: NAV_WAYPOINT at the target, hold 0 (the arrival),
                   then NAV_DELAY param1 = the planned wait in seconds (float: both autopilots keep it)]
                  NAV_WAYPOINT at the target, param1 = hold = the work time of the UAV's activities there
                  the target's metadata items, if the flavor's carrier puts any in the mission:
                    script: 3 x MAV_CMD_DO_SEND_SCRIPT_MESSAGE (ArduPilot keeps them; carriers.script)
                    user1:  1 x MAV_CMD_USER_1 (legacy; no real autopilot keeps it; carriers.user1)
                    sidecar: none - the metadata travels in a Sidecar bound to the mission (PX4)
    end:          NAV_LOITER_UNLIM | NAV_LAND | [return path waypoints] NAV_RETURN_TO_LAUNCH

Every position is MAV_FRAME_GLOBAL_RELATIVE_ALT_INT from the scenario origin (swarmlink.geo), so any
ground station can show and keep it. Progress must come from the target waypoints (`waypoint_seq`),
never from a metadata item: ArduPilot never reports a DO_SEND_SCRIPT_MESSAGE item reached and its
MISSION_CURRENT only names navigation items; PX4 has no metadata items at all.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Iterable, Sequence

from swarmlink.geo import enu_to_geodetic, geodetic_to_enu
from swarmlink.mavlink.autopilots.base import SCRIPT, SIDECAR, USER1
from swarmlink.mavlink.autopilots.storage import MissionStorage
from swarmlink.mavlink.carriers import CODECS, Sidecar, SidecarEntry, mission_identity, script, user1
from swarmlink.mavlink.carriers.meta import (ALL_ACTIVITIES, ASSESS, DETECT, HANDLE, MissionFormatError,  # noqa: F401
                                             TargetMeta)
from swarmlink.mavlink.carriers.user1 import meta_item, parse_meta  # noqa: F401  (re-exported: the legacy item)
from swarmlink.mavlink.items import MissionItem, mavlink

Vec3 = tuple[float, float, float]

CMD_TARGET_META = user1.COMMAND                   # 31010 (legacy layout)
FRAME_POS = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
FRAME_META = mavlink.MAV_FRAME_MISSION

END_COMMANDS = {"loiter": mavlink.MAV_CMD_NAV_LOITER_UNLIM, "land": mavlink.MAV_CMD_NAV_LAND,
                "return": mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH}
_END_BY_CMD = {v: k for k, v in END_COMMANDS.items()}


@dataclass(frozen=True)
class Flavor:
    """An autopilot family's mission conventions: its home item and where the metadata travels."""

    name: str
    home_item: bool    # True: seq 0 is the home position (ArduPilot), not a mission step
    carrier: str = USER1

    def keeps_hold(self, hold: float) -> bool:
        """True if the autopilot keeps this hold time exactly (ArduCopter: whole seconds, uint16)."""
        if self.carrier == SCRIPT:
            return hold == int(hold) and 0 <= hold <= 65535
        return True


# Legacy flavors: USER_1 metadata items (what the fleet runtime flies until it takes the flavor from the
# autopilot seam); decode still reads their missions.
ARDUPILOT = Flavor("ardupilot", home_item=True)
PX4 = Flavor("px4", home_item=False)
# What real autopilots keep (swarmlink.mavlink.autopilots: ArduCopter.carrier, PX4Multicopter.carrier).
ARDUPILOT_SCRIPT = Flavor("ardupilot", home_item=True, carrier=SCRIPT)
PX4_SIDECAR = Flavor("px4", home_item=False, carrier=SIDECAR)


def flavor_for(autopilot) -> Flavor:
    """The flavor of an autopilot from the seam (anything with .name, .home_item, .carrier)."""
    return Flavor(autopilot.name, bool(autopilot.home_item), autopilot.carrier)


def round_hold(flavor: Flavor, hold: float) -> float:
    """The hold time the autopilot will keep for a planned `hold` (ArduCopter: whole seconds, rounded
    up so the work is never cut short); the planner must plan with it so planned and flown agree."""
    if flavor.carrier == SCRIPT:
        return float(min(65535, math.ceil(hold - 1e-9)))
    return float(hold)


def kept_work(autopilot: str, work: float) -> float:
    """The work time a UAV whose autopilot family is `autopilot` (a scenario's `[[uav_type]] autopilot`)
    really holds at a target for a planned `work`: what the planner plans with and the mission builder
    writes. ArduCopter stores a waypoint's hold as uint16 whole seconds and ends it when the whole
    seconds since reaching the waypoint reach it (`ModeAuto::verify_nav_wp`); PX4 keeps the float."""
    from swarmlink.mavlink.autopilots import by_name     # the seam imports this package's carriers
    return round_hold(flavor_for(by_name(autopilot)), work)


WAIT_MIN = 1e-3   # s: a planned wait shorter than this is flown as none (NAV_DELAY needs seconds > 0)


@dataclass(frozen=True)
class MissionVisit:
    meta: TargetMeta
    position: Vec3                 # the target, local ENU metres
    hold: float                    # work time at the target (s): the waypoint's param1
    path: tuple[Vec3, ...] = ()    # ENU points flown from the previous point, ending at the target
    wait: float = 0.0              # s held at the target before the work (a ready time): the NAV_DELAY
    # Where the visit sits in the mission (filled by encode/decode; not part of the value).
    first_seq: int = field(default=-1, compare=False)
    waypoint_seq: int = field(default=-1, compare=False)
    meta_seq: int = field(default=-1, compare=False)   # last metadata item (= waypoint_seq without any)

    @property
    def target(self) -> int:
        return self.meta.target

    @property
    def end(self) -> float:
        return self.meta.start + self.hold

    @property
    def wait_seq(self) -> int:
        """The NAV_DELAY item of the wait (-1: none): it sits right before the target waypoint."""
        return self.waypoint_seq - 1 if self.wait > 0 and self.waypoint_seq > 0 else -1


@dataclass(frozen=True)
class MissionSchedule:
    start: Vec3                              # where the take-off ends (home is below it, at up = 0)
    visits: tuple[MissionVisit, ...]
    end: str = "loiter"                      # loiter | land | return
    return_path: tuple[Vec3, ...] = ()       # waypoints flown before RTL (around obstacles)

    def visit(self, target: int) -> MissionVisit:
        for v in self.visits:
            if v.target == target:
                return v
        raise KeyError(f"target {target} is not in this mission")

    def at_seq(self, seq: int) -> MissionVisit | None:
        """The visit whose items include mission item `seq` (None: take-off, end or unknown)."""
        for v in self.visits:
            if v.first_seq <= seq <= v.meta_seq:
                return v
        return None


def _origin(origin) -> tuple[float, float, float]:
    if hasattr(origin, "lat"):
        return (float(origin.lat), float(origin.lon), float(origin.alt))
    lat, lon, alt = origin
    return (float(lat), float(lon), float(alt))


# ---------------------------------------------------------------------------------------------
# Whole missions

def _pos_item(seq: int, command: int, p: Vec3, o, param1: float = 0.0) -> MissionItem:
    lat, lon, _ = enu_to_geodetic(p[0], p[1], p[2], *o)
    return MissionItem(seq=seq, frame=FRAME_POS, command=command, param1=float(param1),
                       x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=float(p[2]))


def _enu(item: MissionItem, o) -> Vec3:
    e, n, _ = geodetic_to_enu(item.x / 1e7, item.y / 1e7, o[2], *o)
    return (e, n, float(item.z))


def _close(a: Sequence[float], b: Sequence[float], tol: float = 1e-6) -> bool:
    return all(abs(x - y) <= tol for x, y in zip(a, b))


def encode(schedule: MissionSchedule, origin, flavor: Flavor = ARDUPILOT) -> list[MissionItem]:
    """The mission items (seq from 0) for a schedule; origin is (lat, lon, alt) or has .lat/.lon/.alt.
    With a sidecar flavor the items carry no metadata: use encode_with_sidecar for both."""
    return _layout(schedule, _origin(origin), flavor)[0]


def encode_with_sidecar(schedule: MissionSchedule, origin, flavor: Flavor,
                        storage: MissionStorage | None = None) -> tuple[list[MissionItem], Sidecar]:
    """The items and the Sidecar bound to them (its identity taken through the autopilot's `storage`,
    so it matches the mission read back from the vehicle)."""
    items, placed = _layout(schedule, _origin(origin), flavor)
    entries = tuple(SidecarEntry(v.meta, waypoint, first) for v, first, waypoint, _ in placed)
    return items, Sidecar(mission_identity(items, storage, home_item=flavor.home_item), entries)


def _layout(schedule: MissionSchedule, o, flavor: Flavor):
    if schedule.end not in END_COMMANDS:
        raise MissionFormatError(f"end must be one of {', '.join(END_COMMANDS)}, got {schedule.end!r}")
    codec = CODECS.get(flavor.carrier)
    if codec is None and flavor.carrier != SIDECAR:
        raise MissionFormatError(f"unknown metadata carrier {flavor.carrier!r}")
    items: list[MissionItem] = []
    placed = []                              # (visit, first_seq, waypoint_seq, meta_seq)
    sx, sy, sz = schedule.start
    if flavor.home_item:
        lat, lon, alt = enu_to_geodetic(sx, sy, 0.0, *o)
        items.append(MissionItem(seq=0, frame=mavlink.MAV_FRAME_GLOBAL, command=mavlink.MAV_CMD_NAV_WAYPOINT,
                                 x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=float(alt)))
    items.append(_pos_item(len(items), mavlink.MAV_CMD_NAV_TAKEOFF, schedule.start, o))
    prev: Vec3 = schedule.start
    for v in schedule.visits:
        if v.hold < 0 or not math.isfinite(v.hold):
            raise MissionFormatError(f"target {v.target}: hold time must be >= 0, got {v.hold}")
        if not flavor.keeps_hold(v.hold):
            raise MissionFormatError(f"target {v.target}: hold {v.hold} s is not kept by {flavor.name} "
                                     f"(round it with slackmeta.round_hold first)")
        if v.wait < 0 or not math.isfinite(v.wait):
            raise MissionFormatError(f"target {v.target}: wait must be >= 0, got {v.wait}")
        pts = list(v.path)
        if pts and _close(pts[0], prev):
            pts = pts[1:]                   # a path that repeats the point it starts from
        if pts and _close(pts[-1], v.position, 1e-3):
            pts = pts[:-1]                  # the target itself is written once, below
        first = len(items)
        for p in pts:
            items.append(_pos_item(len(items), mavlink.MAV_CMD_NAV_WAYPOINT, p, o))
        if v.wait >= WAIT_MIN:              # arrive, then wait there for the ready time, then work
            items.append(_pos_item(len(items), mavlink.MAV_CMD_NAV_WAYPOINT, v.position, o))
            items.append(MissionItem(seq=len(items), frame=FRAME_META, command=mavlink.MAV_CMD_NAV_DELAY,
                                     param1=float(v.wait), param2=-1.0, param3=-1.0, param4=-1.0))
        waypoint = len(items)
        items.append(_pos_item(waypoint, mavlink.MAV_CMD_NAV_WAYPOINT, v.position, o, param1=v.hold))
        if codec is not None:
            items.extend(codec.items(v.meta, len(items)))
        placed.append((v, first, waypoint, len(items) - 1))
        prev = v.position
    for p in schedule.return_path:
        items.append(_pos_item(len(items), mavlink.MAV_CMD_NAV_WAYPOINT, p, o))
    cmd = END_COMMANDS[schedule.end]
    if schedule.end == "return":
        items.append(MissionItem(seq=len(items), frame=FRAME_META, command=cmd))
    else:
        p = (prev[0], prev[1], 0.0 if schedule.end == "land" else prev[2])
        items.append(_pos_item(len(items), cmd, p, o))
    return items, placed


def _has_home(items: Sequence[MissionItem]) -> bool:
    return len(items) >= 2 and items[0].command == mavlink.MAV_CMD_NAV_WAYPOINT and \
        items[1].command == mavlink.MAV_CMD_NAV_TAKEOFF


def detect_flavor(items: Sequence[MissionItem]) -> Flavor:
    """ArduPilot when item 0 precedes the take-off as a plain waypoint (its home), else PX4; the carrier
    from the metadata items found (script or USER_1; none found: the legacy USER_1 layout)."""
    home = _has_home(items)
    if any(script.is_item(it) for it in items):
        return ARDUPILOT_SCRIPT if home else Flavor("px4", False, SCRIPT)
    return ARDUPILOT if home else PX4


def decode(items: Iterable[MissionItem], origin, flavor: Flavor | None = None,
           sidecar: Sidecar | None = None) -> MissionSchedule:
    """The schedule back from a (downloaded) mission. Items we do not use (DO_* commands a ground
    station may have added) are skipped; a metadata item without a waypoint before it is an error.
    Both in-mission layouts (script, USER_1) are read whatever the flavor; a sidecar flavor needs the
    mission's Sidecar, whose identity must match the items."""
    o = _origin(origin)
    items = sorted(items, key=lambda it: it.seq)
    if any(it.seq != i for i, it in enumerate(items)):
        raise MissionFormatError("mission items are not numbered 0..n-1")
    flavor = flavor or detect_flavor(items)
    if flavor.carrier == SIDECAR:
        if sidecar is None:
            raise MissionFormatError("this mission keeps its metadata in a sidecar, and none was given")
        sidecar.check(mission_identity(items, home_item=flavor.home_item))
    body = items[1:] if flavor.home_item and items else items
    by_wp = {e.waypoint_seq: e for e in sidecar.entries} if sidecar is not None and flavor.carrier == SIDECAR else {}
    start: Vec3 | None = None
    visits: list[MissionVisit] = []
    pending: list[MissionItem] = []     # waypoints since the previous visit
    delays: dict[int, MissionItem] = {}  # NAV_DELAY items by seq (a wait before a target waypoint)
    group: list[MissionItem] = []       # consecutive metadata items of one target
    end = None

    def close_group():
        codec = script if script.is_item(group[0]) else user1
        if not pending:
            raise MissionFormatError(f"item {group[0].seq}: target metadata without a target waypoint before it")
        add_visit(codec.parse(group), group[-1].seq)
        group.clear()

    def add_visit(meta: TargetMeta, meta_seq: int):
        nonlocal pending
        wp = pending[-1]
        wait = delays.get(wp.seq - 1)
        arrive = len(pending) >= 2 and wait is not None and pending[-2].seq == wp.seq - 2
        pts = pending[:-2] + pending[-1:] if arrive else pending      # the arrival point is the wait's
        path = tuple(_enu(p, o) for p in pts)
        visits.append(MissionVisit(meta=meta, position=path[-1], hold=float(wp.param1), path=path,
                                   wait=float(wait.param1) if arrive else 0.0,
                                   first_seq=pending[0].seq, waypoint_seq=wp.seq, meta_seq=meta_seq))
        pending = []

    for it in body:
        c = it.command
        if group and not (script.is_item(it) and script.is_item(group[0]) and len(group) < script.PER_TARGET):
            close_group()
        if c == mavlink.MAV_CMD_NAV_TAKEOFF and start is None and not visits:
            start = _enu(it, o)
        elif c == mavlink.MAV_CMD_NAV_WAYPOINT:
            if end is not None:
                raise MissionFormatError(f"item {it.seq}: waypoint after the end command")
            pending.append(it)
            if it.seq in by_wp:
                add_visit(by_wp.pop(it.seq).meta, it.seq)
        elif script.is_item(it) or user1.is_item(it):
            group.append(it)
        elif c == mavlink.MAV_CMD_NAV_DELAY and it.param1 > 0:
            delays[it.seq] = it
        elif c in _END_BY_CMD and end is None:
            end = _END_BY_CMD[c]
    if group:
        close_group()
    if by_wp:
        raise MissionFormatError(f"sidecar names item(s) {sorted(by_wp)} that are not waypoints of the mission")
    if start is None:
        raise MissionFormatError("mission has no NAV_TAKEOFF")
    if end is None:
        raise MissionFormatError("mission has no end command (NAV_LOITER_UNLIM, NAV_LAND or NAV_RETURN_TO_LAUNCH)")
    return MissionSchedule(start=start, visits=tuple(visits), end=end,
                           return_path=tuple(_enu(p, o) for p in pending))


def renumber(schedule: MissionSchedule, origin, flavor: Flavor = ARDUPILOT) -> MissionSchedule:
    """The same schedule with the seq fields its encoding will have (after inserting/removing visits)."""
    if flavor.carrier == SIDECAR:
        items, sc = encode_with_sidecar(schedule, origin, flavor)
        return decode(items, origin, flavor, sc)
    return decode(encode(schedule, origin, flavor), origin, flavor)


def with_visits(schedule: MissionSchedule, visits: Iterable[MissionVisit]) -> MissionSchedule:
    return replace(schedule, visits=tuple(visits))
