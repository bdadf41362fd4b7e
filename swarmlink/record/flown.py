"""Planned against flown: each target's planned end next to the end its UAV was seen to finish it.

Why in the tally: the paper's promise is predictability - the schedule, the slack and the Gantt the
operator sees must be what happens - and the run's recording is the one witness of both. The planned
end comes with the target_done event (`planned_end`: the end the UAV's mission was built for, mission
clock) or, for recordings made before that field, from the last plan or replan that scheduled the
target. Relative error = |flown end - planned end| / planned end (mission time counts from 0, so a
target done at t = 300 s within 3 s is within 1%).

    fl = FlownVsPlanned(); fl.add(event) for each validated event; fl.summary() -> the JSON value
"""
from __future__ import annotations

import statistics
from typing import Any


class FlownVsPlanned:
    def __init__(self) -> None:
        self.planned: dict[int, float] = {}       # target -> planned end from the plan / replan events
        self.rows: dict[int, dict[str, Any]] = {}  # target -> its first target_done's figures

    def add(self, ev: dict[str, Any]) -> None:
        kind = ev["kind"]
        if kind == "plan":
            self._routes(ev["plan"].get("routes", []))
        elif kind == "replan":
            self._routes(ev["routes"])
        elif kind == "target_done" and ev["target"] not in self.rows:
            planned = ev.get("planned_end", self.planned.get(ev["target"]))
            if isinstance(planned, (int, float)):
                self.rows[ev["target"]] = {"target": ev["target"], "uav": ev["uav"], "planned_end": float(planned),
                                           "flown_end": float(ev["time"])}

    def _routes(self, routes: Any) -> None:
        for r in routes if isinstance(routes, list) else ():
            for s in (r.get("schedule") or []) if isinstance(r, dict) else ():
                if isinstance(s, dict) and isinstance(s.get("target"), int) and isinstance(s.get("end"), (int, float)):
                    self.planned[s["target"]] = float(s["end"])

    def summary(self) -> dict[str, Any]:
        """{"targets": [{target, uav, planned_end, flown_end, error_s, relative_error}] by target id,
        "max_relative_error", "median_relative_error", "max_error_s"} (None without any target)."""
        rows = []
        for t in sorted(self.rows):
            r = self.rows[t]
            err = r["flown_end"] - r["planned_end"]
            rel = abs(err) / r["planned_end"] if r["planned_end"] > 0 else (0.0 if err == 0 else None)
            rows.append({**r, "planned_end": round(r["planned_end"], 3), "flown_end": round(r["flown_end"], 3),
                         "error_s": round(err, 3), "relative_error": None if rel is None else round(rel, 6)})
        rels = [r["relative_error"] for r in rows if r["relative_error"] is not None]
        return {"targets": rows,
                "max_relative_error": max(rels) if rels else None,
                "median_relative_error": round(statistics.median(rels), 6) if rels else None,
                "max_error_s": max((abs(r["error_s"]) for r in rows), default=None)}
