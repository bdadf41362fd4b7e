"""RunTally: the run's figures computed from its events - one definition for `swarm run` and replay.

Why one object: `swarm replay FILE --json` must print exactly what `swarm run --json` printed. The
fleet runtime feeds the same events to the recorder (which feeds this tally) that replay reads back,
so both sides compute the keys with this code. Sans-IO: feed `add(event_dict)`, ask `summary()`.

Definitions (the result keys of docs/runtime.md, "The result"):
  targets_completed       distinct targets with a target_done event
  late_targets            targets done after their deadline (first target_done has late=true)
                          plus targets of the scenario never done
  collaboration_requests  distinct request ids of collab_request events
  collaborations_granted  distinct request ids of collab_granted events
  sim_time_s, wall_time_s from the run_summary event (else the last event time / 0.0)
  planned_vs_flown        each target's planned and flown end and their error (swarmlink.record.flown)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from swarmlink.record.flown import FlownVsPlanned

RUN_KEYS = ("scenario", "vehicles", "targets", "targets_completed", "late_targets",
            "collaboration_requests", "collaborations_granted", "sim_time_s", "wall_time_s",
            "mcap", "messages_recorded", "planned_vs_flown")


@dataclass
class UavTally:
    uav: int
    done: list[dict[str, Any]] = field(default_factory=list)        # target_done events
    started: dict[int, float] = field(default_factory=dict)         # target -> start time
    activities: list[dict[str, Any]] = field(default_factory=list)  # activity events
    requested: int = 0
    helped: int = 0          # granted as helper
    was_helped: int = 0      # granted as requester
    transitions: int = 0


class RunTally:
    def __init__(self, scenario: str = "", vehicles: int = 0, targets: int = 0):
        self.scenario, self.vehicles, self.targets = scenario, vehicles, targets
        self.uavs: dict[int, UavTally] = {}
        self.done: dict[int, dict[str, Any]] = {}    # target -> first target_done event
        self.requests: dict[str, dict[str, Any]] = {}
        self.granted: dict[str, dict[str, Any]] = {}
        self.failed: dict[str, dict[str, Any]] = {}
        self.plan: dict[str, Any] | None = None
        self.run_summary: dict[str, Any] | None = None
        self.last_time = 0.0
        self.events = 0
        self.flown = FlownVsPlanned()

    def _uav(self, uid: int) -> UavTally:
        t = self.uavs.get(uid)
        if t is None:
            t = self.uavs[uid] = UavTally(uid)
        return t

    def add(self, ev: dict[str, Any]) -> None:
        """One validated event (as `record_events.validate` returns it)."""
        self.events += 1
        kind = ev["kind"]
        if kind in ("plan", "replan", "target_done"):
            self.flown.add(ev)
        t = ev.get("time")
        if isinstance(t, (int, float)) and kind != "run_summary":
            self.last_time = max(self.last_time, float(t))
        if kind == "target_done":
            self.done.setdefault(ev["target"], ev)
            self._uav(ev["uav"]).done.append(ev)
        elif kind == "target_start":
            self._uav(ev["uav"]).started.setdefault(ev["target"], ev["time"])
        elif kind == "activity":
            self._uav(ev["uav"]).activities.append(ev)
        elif kind == "collab_request":
            if ev["request_id"] not in self.requests:
                self.requests[ev["request_id"]] = ev
                self._uav(ev["uav"]).requested += 1
        elif kind == "collab_granted":
            if ev["request_id"] not in self.granted:
                self.granted[ev["request_id"]] = ev
                self._uav(ev["uav"]).was_helped += 1
                self._uav(ev["helper"]).helped += 1
        elif kind == "collab_failed":
            self.failed.setdefault(ev["request_id"], ev)
        elif kind == "fsm":
            self._uav(ev["uav"]).transitions += 1
        elif kind == "plan":
            self.plan = ev["plan"]
        elif kind == "run_summary":
            self.run_summary = ev

    def late_count(self) -> int:
        late_done = sum(1 for ev in self.done.values() if ev["late"])
        never = max(0, self.targets - len(self.done))
        return late_done + never

    def summary(self, mcap: str, messages_recorded: int) -> dict[str, Any]:
        """The `swarm run --json` object, keys in the documented order."""
        rs = self.run_summary or {}
        return {
            "scenario": self.scenario,
            "vehicles": self.vehicles,
            "targets": self.targets,
            "targets_completed": len(self.done),
            "late_targets": self.late_count(),
            "collaboration_requests": len(self.requests),
            "collaborations_granted": len(self.granted),
            "sim_time_s": float(rs.get("sim_time_s", self.last_time)),
            "wall_time_s": float(rs.get("wall_time_s", 0.0)),
            "mcap": mcap,
            "messages_recorded": int(messages_recorded),
            "planned_vs_flown": self.flown.summary(),
        }
