"""`python -m vehicle_agent --uav K --mavlink ADDRESS --zenoh-connect ENDPOINT --scenario FILE [...]`.

Runs one agent beside a real or emulated autopilot until interrupted. The scenario file gives the
UAV's type (speeds, activity times), the origin and the obstacles; it is read here with tomllib
(the agent does not import the ground station), checked only for what the agent needs.
"""
from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
import tomllib

from vehicle_agent.collab_fsm import Config
from vehicle_agent.predict import UavProfile


class ProfileError(ValueError):
    pass


def profile_from_dict(doc: dict, uav: int, source: str = "<scenario>") -> UavProfile:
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vehicle_agent", description="One UAV's collaboration agent.")
    ap.add_argument("--uav", type=int, required=True, help="the UAV's MAVLink system id")
    ap.add_argument("--mavlink", required=True, help="pymavlink address of its autopilot, e.g. udpout:127.0.0.1:14560")
    ap.add_argument("--zenoh-connect", required=True, help="Zenoh endpoint, e.g. tcp/127.0.0.1:7447")
    ap.add_argument("--scenario", required=True, help="the scenario TOML (UAV type, origin, obstacles)")
    ap.add_argument("--mission", help="mission name on the bus (default: the scenario's)")
    ap.add_argument("--no-collab", action="store_true", help="never ask peers for help")
    ap.add_argument("--policy", choices=("continue", "skip"), default="continue",
                    help="when nobody can help: finish late (default) or skip the target and report it")
    ap.add_argument("--signing-key", metavar="FILE", help="sign MAVLink 2 to the autopilot with this key")
    ap.add_argument("--signing-passphrase", metavar="TEXT", help="the same with key SHA-256(TEXT) (MAVProxy's form)")
    ap.add_argument("-v", "--verbose", action="store_true")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO if a.verbose else logging.WARNING, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(message)s")
    from swarmlink.bus import Bus
    from swarmlink.bus_config import BusConfig, BusConfigError
    from swarmlink.mavlink.transport import TransportError
    from vehicle_agent.agent import COMPID, VehicleAgent

    try:
        prof = profile_from_toml(a.scenario, a.uav)
        if a.mission:
            from dataclasses import replace
            prof = replace(prof, mission=a.mission)
        bus = Bus.open(BusConfig.client(a.zenoh_connect), name=f"agent-{a.uav}")
    except (ProfileError, BusConfigError) as e:
        print(f"vehicle_agent: error: {e}", file=sys.stderr)
        return 2
    from swarmlink.mavlink.transport import Connection
    from swarmlink.signing import SigningKeyError, key_from
    try:
        key = key_from(a.signing_key, a.signing_passphrase)
        conn = Connection(a.mavlink, sysid=a.uav, compid=COMPID, signing_key=key) if key else a.mavlink
        agent = VehicleAgent(prof, conn, bus, collab=not a.no_collab, config=Config(policy=a.policy))
    except (TransportError, SigningKeyError) as e:
        bus.close()
        print(f"vehicle_agent: error: {e}", file=sys.stderr)
        return 2
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    agent.start()
    try:
        done.wait()
    except KeyboardInterrupt:
        pass
    agent.stop()
    bus.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
