"""Lost vehicles: link checks every loop turn, the loss, its orphaned targets re-placed, the return.

A vehicle is lost when the link says so, not when the ground station was busy: silent (no datagram
from it at all) for `lost_after` s of mission time while the others' clocks go on, AND for as long
in *served* wall time at the run's speed (at least SERVED_FLOOR): served time is wall time the loop
spent serving the links, counted at most MAX_TURN per loop turn, so a ground station that stalled
(a long computation, a starved machine) has first to read what arrived meanwhile before it can call
anyone silent. The silence must then last SUSPECT_TURNS more loop turns and SUSPECT_SERVED more
served seconds: an emulator that resumes after a stall sends all its vehicles' datagrams within a
millisecond, and the one read a turn after the others is not lost. Should every clock stop (no
vehicle heard: the emulator or the radio stalled, not one vehicle), it takes `lost_after / speed` +
ALL_SILENT s of served time: declaring the whole fleet lost re-places nothing and sends it home.

Then: a `link` event, `on_lost(uav)` (the embedded launcher stops its agent), and its remaining
targets - those not done meanwhile, nor re-placed at a higher epoch already (an offer's helper,
groundstation.fleet.adds) - go to the others one epoch up (groundstation.fleet.placer). One that is
heard again after its work was given away is sent home (RTL).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Callable

from groundstation.fleet.replan import NewTarget
from groundstation.fleet.state import LinkState

if TYPE_CHECKING:
    from groundstation.fleet.options import FleetOptions
    from groundstation.fleet.placer import Placer
    from groundstation.fleet.state import MissionClock, RunLog, Targets, Vehicle, Vehicles

QUIET_WALL = 0.3           # served s of silence below which a link counts as up (heartbeats are 1 Hz of sim time)
SERVED_FLOOR = 0.2         # served s of silence at least before a vehicle is lost, whatever the speed
MAX_TURN = 0.1             # wall s one loop turn counts for at most (longer: the loop was not serving)
ALL_SILENT = 20.0          # served s added when no clock moves (every vehicle silent at once)
SUSPECT_TURNS = 2          # loop turns a silence must outlast once it qualifies ...
SUSPECT_SERVED = 0.05      # ... and served s


class ServedClock:
    """Wall time the loop spent serving the links: each turn counts for at most MAX_TURN."""

    def __init__(self, wall: Callable[[], float]):
        self.wall = wall
        self.value = 0.0
        self._last: float | None = None

    def tick(self) -> float:
        now = self.wall()
        if self._last is not None:
            self.value += min(max(0.0, now - self._last), MAX_TURN)
        self._last = now
        return self.value


class LinkWatch:
    def __init__(self, vehicles: Vehicles, targets: Targets, clock: MissionClock, log: RunLog, placer: Placer,
                 options: FleetOptions, wall: Callable[[], float], on_lost: Callable[[int], None] | None = None):
        self.vehicles, self.targets, self.clock, self.log, self.placer = vehicles, targets, clock, log, placer
        self.lost_after, self.speed, self.wall, self.on_lost = options.lost_after, options.speed, wall, on_lost
        self.served = ServedClock(wall)
        self._heard: dict[int, tuple[float, float]] = {}      # uav -> (served, mission time) at its last datagram
        self._suspect: dict[int, tuple[int, float]] = {}      # uav -> (turns, served at first) silent enough
        self._lost_at: dict[int, float] = {}                  # uav -> served when it was declared lost
        for v in vehicles.values():
            v.link.listeners.append(self._datagram)

    def _datagram(self, link, msg) -> None:
        """Anything from the autopilot shows its link is up (a VehicleLink listener; a companion
        computer of the same system id does not speak for it)."""
        if msg.get_srcComponent() == link.target[1]:
            self._heard[link.sysid] = (self.served.value, self.clock.last)

    def silence(self, uav: int, now: float | None = None) -> tuple[float, float] | None:
        """(served s, mission s) since its last datagram; None: never heard. now: the mission time,
        read once by a caller that asks for every vehicle (reading it looks at every vehicle's clock)."""
        h = self._heard.get(uav)
        if h is None:
            return None
        if not self.clock.started:
            return self.served.value - h[0], 0.0
        return self.served.value - h[0], (self.clock.now() if now is None else now) - h[1]

    def check(self) -> None:
        """Every vehicle's silence against the same mission time, read once: a read per vehicle made
        each turn cost 250 x 250 vehicle clocks at 250 vehicles (0.2-0.7 s a turn, the rounds' lateness)."""
        self.served.tick()
        floor = max(SERVED_FLOOR, self.lost_after / self.speed)
        now = self.clock.now() if self.clock.started else None
        for v in self.vehicles.values():
            s = self.silence(v.uav, now)
            if s is None:
                continue
            served, sim = s
            if not v.lost and served > floor and (sim > self.lost_after or served > floor + ALL_SILENT):
                turns, since = self._suspect.get(v.uav, (0, self.served.value))
                self._suspect[v.uav] = (turns + 1, since)
                if turns + 1 > SUSPECT_TURNS and self.served.value - since >= SUSPECT_SERVED:
                    del self._suspect[v.uav]
                    self._lost(v)
            else:
                self._suspect.pop(v.uav, None)
                if v.lost and served < QUIET_WALL and self._heard[v.uav][0] > self._lost_at.get(v.uav, -1.0):
                    self._regained(v)              # heard again since it was declared lost

    def _lost(self, v: Vehicle) -> None:
        v.lost = True
        self._lost_at[v.uav] = self.served.value
        self.log.event("link", time=self.clock.now(), uav=v.uav, state=LinkState.LOST.value)
        if self.on_lost is not None:
            self.on_lost(v.uav)
        if not self.clock.started:
            return
        tg = self.targets
        orphans = [x for x in v.tracker.remaining() if x.target not in tg.done       # not re-placed meanwhile
                   and tg.epochs.get(x.target, x.meta.version) <= x.meta.version]
        v.written_off = True
        if not orphans:
            return
        self.log.say(f"UAV {v.uav} lost: re-planning targets {[x.target for x in orphans]} onto the others",
                     "warning")
        self.placer.place([NewTarget(x.target, x.position, tg.deadlines.get(x.target, x.meta.deadline),
                                     tg.epochs.get(x.target, x.meta.version) + 1) for x in orphans])

    def _regained(self, v: Vehicle) -> None:
        v.lost = False
        self.log.event("link", time=self.clock.now(), uav=v.uav, state=LinkState.REGAINED.value)
        if v.written_off:
            self.log.say(f"UAV {v.uav} is back; its targets were re-planned: sending it home (RTL)")
            rtl = v.link.autopilot.rtl()
            v.link.commands.send_long(rtl.command, rtl.params)
            v.tracker.set_schedule(None)
