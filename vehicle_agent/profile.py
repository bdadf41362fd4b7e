"""A UAV's profile (type times, speeds, origin, obstacles) from a scenario document.

The agent does not import the ground station, so it reads just what it needs from the scenario's
TOML (`--scenario FILE`) or from the same document the ground station publishes with its plan
(`gcs_plan` with `plan["scenario"]`), and says clearly what is missing.
"""
from __future__ import annotations

import math
import tomllib

from vehicle_agent.predict import UavProfile


class ProfileError(ValueError):
    pass


def profile_from_dict(doc: dict, uav: int, source: str = "<scenario>") -> UavProfile:
    """The profile, or ProfileError for any document that does not describe `uav` usably (never a traceback:
    the document may come from the bus, see tests/security/test_fuzz_inputs.py)."""
    try:
        prof = _profile_from_dict(doc, uav, source)
    except ProfileError:
        raise
    except (AttributeError, TypeError, ValueError, KeyError, IndexError) as e:
        raise ProfileError(f"{source}: not a usable scenario for UAV {uav}: {e}") from None
    nums = (*prof.origin, prof.cruise_speed, prof.max_accel, prof.detect, prof.handle, prof.assess,
            prof.handover_time)
    if not all(math.isfinite(x) for x in nums) or prof.cruise_speed <= 0 or prof.max_accel <= 0:
        raise ProfileError(f"{source}: UAV {uav}: origin, speeds and times must be finite (speeds > 0)")
    return prof


def _profile_from_dict(doc: dict, uav: int, source: str) -> UavProfile:
    def need(d, k, where):
        if not isinstance(d, dict) or k not in d:
            raise ProfileError(f"{source}: {where}: missing '{k}'")
        return d[k]

    m = need(doc, "mission", "file")
    o = need(m, "origin", "[mission]")
    origin = tuple(float(need(o, k, "[mission] origin")) for k in ("lat", "lon", "alt"))
    u = next((x for x in doc.get("uav", []) if x.get("id") == uav), None)
    if u is None:
        raise ProfileError(f"{source}: no [[uav]] with id {uav}")
    t = next((x for x in doc.get("uav_type", []) if x.get("name") == u.get("type")), None)
    if t is None:
        raise ProfileError(f"{source}: [[uav]] {uav}: unknown type {u.get('type')!r}")
    try:
        vals = {k: float(t[k]) for k in ("cruise_speed", "max_accel", "detect", "handle", "assess")}
        boxes = tuple((tuple(map(float, b["min"])), tuple(map(float, b["max"]))) for b in doc.get("obstacle", []))
    except (KeyError, TypeError, ValueError) as e:
        raise ProfileError(f"{source}: bad UAV type or obstacle entry: {e}") from None
    return UavProfile(uav=uav, origin=origin, obstacles=boxes, mission=str(need(m, "name", "[mission]")),
                      handover_time=float(m.get("handover_time", 2.0)), **vals)


def profile_from_toml(path: str, uav: int) -> UavProfile:
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except OSError as e:
        raise ProfileError(f"{path}: cannot read: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ProfileError(f"{path}: not valid TOML: {e}") from None
    return profile_from_dict(doc, uav, path)
