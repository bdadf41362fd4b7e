"""The recorder's event vocabulary: every event kind, its fields and its JSON Schema, in one table.

Why a closed set: `swarm replay --json` must compute `swarm run --json` from the recording alone,
so the events it counts are a contract. Each event is written to the MCAP channel `/events/<kind>`
(message_encoding json, schema `swarm.event.<kind>`) and mirrored as a `foxglove.Log` line on `/log`.
`time` is mission time in seconds (0 = mission start); the record's log_time is the wall clock.

Field kinds: "int", "num", "str", "bool", "obj", "list", "int?" / "num?" / ... (nullable). The JSON
Schema of a kind is the subset Foxglove reads (one string `type` per property, typed array items,
`properties` on every object; see tests/fixtures/foxglove_rules.py); a nullable field is declared
by its type (null is a value the viewers show as empty; they do not validate).
Fields marked optional may be omitted; others are required; unknown fields are rejected.
"""
from __future__ import annotations

import math
from typing import Any

# kind -> (description, {field: (kind, required)})
EVENTS: dict[str, tuple[str, dict[str, tuple[str, bool]]]] = {
    "plan": ("the plan the ground station flies (as `swarm plan --json`)",
             {"time": ("num", True), "plan": ("obj", True)}),
    "mission_uploaded": ("a UAV's mission was uploaded and acknowledged; confirmed_by = \"readback\": its final ACK "
                         "was lost (the vehicle answered an error or nothing) and the read-back is the new mission",
                         {"time": ("num", True), "uav": ("int", True), "items": ("int", True),
                          "confirmed_by": ("str", False)}),
    "target_start": ("a UAV arrived at a target and starts its first remaining activity",
                     {"time": ("num", True), "uav": ("int", True), "target": ("int", True)}),
    "activity": ("one activity (fly, detect, handle, assess) of a UAV on a target ended",
                 {"time": ("num", True), "uav": ("int", True), "target": ("int", True),
                  "activity": ("str", True), "start": ("num", True), "end": ("num", True)}),
    "target_done": ("a target's assess ended; late = after its deadline; owner = the planned UAV; planned_end = "
                    "the end its UAV's mission was planned for (mission s)",
                    {"time": ("num", True), "uav": ("int", True), "target": ("int", True),
                     "deadline": ("num", True), "late": ("bool", True), "owner": ("int?", False),
                     "planned_end": ("num", False)}),
    "collab_request": ("a UAV at risk asked for help",
                       {"time": ("num", True), "request_id": ("str", True), "uav": ("int", True),
                        "target": ("int", True), "deadline": ("num", False),
                        "predicted_end": ("num", False), "activities": ("list", False)}),
    "collab_offer": ("a peer offered to help",
                     {"time": ("num", True), "request_id": ("str", True), "uav": ("int", True),
                      "target": ("int", True), "finish": ("num", False)}),
    "collab_granted": ("a request was awarded to a helper who acknowledged it",
                       {"time": ("num", True), "request_id": ("str", True), "uav": ("int", True),
                        "helper": ("int", True), "target": ("int", True)}),
    "collab_failed": ("a request got no usable offer; policy = continue_late | skip",
                      {"time": ("num", True), "request_id": ("str", True), "uav": ("int", True),
                       "target": ("int", True), "policy": ("str", False)}),
    "fsm": ("a collaboration FSM transition (for `swarm replay --check`)",
            {"time": ("num", True), "uav": ("int", True), "state_from": ("str", True),
             "state_to": ("str", True), "trigger": ("str", True), "detail": ("obj", False)}),
    "target_added": ("an operator's target known only at run time, and how it was placed: path = replan "
                     "(keeps every deadline) | replan_late | offered (to the swarm; finish = the re-plan's) | "
                     "offer (a helper took it) | replan_fallback (no helper after the offer)",
                     {"time": ("num", True), "target": ("int", True), "position": ("list", True),
                      "deadline": ("num", True), "path": ("str", True), "uav": ("int", False),
                      "finish": ("num", False), "request_id": ("str", False)}),
    "link": ("a MAVLink link changed state: up | lost | regained",
             {"time": ("num", True), "uav": ("int", True), "state": ("str", True)}),
    "link_stats": ("a MAVLink link's quality as the ground station measured it, at the end of a run: frames "
                   "received from the vehicle, lost (its sequence numbers' gaps) and duplicated, the fraction lost, "
                   "and the mission transfers' re-sends (what the link cost the other way)",
                   {"time": ("num", True), "uav": ("int", True), "received": ("int", True), "lost": ("int", True),
                    "duplicates": ("int", True), "loss": ("num", True), "resends": ("int", True)}),
    "log": ("a free-text line for humans",
            {"time": ("num", True), "level": ("str", True), "text": ("str", True)}),
    "replan": ("the routes changed while flying (a re-plan, an added target placed): routes as `swarm plan "
               "--json` has them, only those that changed; reason = what caused it",
               {"time": ("num", True), "routes": ("list", True), "reason": ("str", False)}),
    "run_summary": ("written once at the end of a run by the fleet runtime",
                    {"time": ("num", True), "sim_time_s": ("num", True), "wall_time_s": ("num", True)}),
}

LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}


class EventError(ValueError):
    """An event that does not match its schema: a bug in the caller, named precisely."""


def _ok(kind: str, v: Any) -> bool:
    if kind.endswith("?"):
        return v is None or _ok(kind[:-1], v)
    if kind == "int":
        return isinstance(v, int) and not isinstance(v, bool)
    if kind == "num":
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if kind == "str":
        return isinstance(v, str)
    if kind == "bool":
        return isinstance(v, bool)
    if kind == "obj":
        return isinstance(v, dict)
    if kind == "list":
        return isinstance(v, (list, tuple))
    raise AssertionError(kind)


def validate(kind: str, fields: dict[str, Any]) -> dict[str, Any]:
    """The event as a JSON-ready dict with "kind" first; raises EventError naming the problem."""
    if kind not in EVENTS:
        raise EventError(f"unknown event kind {kind!r} (known: {', '.join(EVENTS)})")
    spec = EVENTS[kind][1]
    extra = set(fields) - set(spec)
    if extra:
        raise EventError(f"event {kind!r}: unknown field(s) {sorted(extra)} (allowed: {', '.join(spec)})")
    out: dict[str, Any] = {"kind": kind}
    for name, (fk, required) in spec.items():
        if name not in fields:
            if required:
                raise EventError(f"event {kind!r}: missing field {name!r}")
            continue
        v = fields[name]
        if not _ok(fk, v):
            raise EventError(f"event {kind!r}: field {name!r} must be {fk}, got {v!r}")
        out[name] = list(v) if isinstance(v, tuple) else v
    return out


# Item schemas of the list fields (what the runtime puts in them).
_ITEMS: dict[tuple[str, str], dict[str, Any]] = {
    ("collab_request", "activities"): {"type": "string"},
    ("target_added", "position"): {"type": "number"},
    ("replan", "routes"): {"type": "object", "properties": {
        "uav": {"type": "integer"}, "targets": {"type": "array", "items": {"type": "integer"}}}},
}
_OBJECTS: dict[tuple[str, str], dict[str, Any]] = {
    ("fsm", "detail"): {"target": {"type": "integer"}, "req_id": {"type": "string"}, "note": {"type": "string"}},
}


def json_schema(kind: str) -> dict[str, Any]:
    desc, spec = EVENTS[kind]
    js = {"int": {"type": "integer"}, "num": {"type": "number"}, "str": {"type": "string"},
          "bool": {"type": "boolean"}}
    props: dict[str, Any] = {"kind": {"type": "string", "description": f"always {kind!r}"}}
    for name, (fk, _) in spec.items():
        base = fk.rstrip("?")
        if base == "obj":
            s: dict[str, Any] = {"type": "object", "properties": _OBJECTS.get((kind, name), {})}
        elif base == "list":
            s = {"type": "array", "items": _ITEMS.get((kind, name), {"type": "number"})}
        else:
            s = dict(js[base])
        if fk.endswith("?"):
            s["description"] = "may be null"
        props[name] = s
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": f"swarm.event.{kind}",
            "description": desc, "type": "object", "properties": props,
            "required": ["kind"] + [n for n, (_, r) in spec.items() if r]}


def log_line(ev: dict[str, Any]) -> tuple[int, str]:
    """(foxglove.Log level, one human line) for an event."""
    kind = ev["kind"]
    if kind == "log":
        return LOG_LEVELS.get(ev["level"], 2), ev["text"]
    level = 3 if (kind == "target_done" and ev.get("late")) or kind == "collab_failed" else 2
    if kind == "plan":
        return level, f"t={ev['time']:.1f}s plan"
    if kind == "replan":
        routes = "; ".join(f"UAV {r.get('uav')} > {' '.join(map(str, r.get('targets', [])))}"
                           for r in ev["routes"] if isinstance(r, dict))
        return level, f"t={ev['time']:.1f}s replan ({ev.get('reason', 'replan')}): {routes}"
    rest = " ".join(f"{k}={v}" for k, v in ev.items() if k not in ("kind", "time", "plan", "detail"))
    return level, f"t={ev['time']:.1f}s {kind} {rest}"
