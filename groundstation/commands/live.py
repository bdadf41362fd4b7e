"""The operator's side of a live run, for `swarm status`, `swarm command` and `swarm target add`: find
the run (groundstation.liverun: the user's live runs, from any directory; or --zenoh-connect), join its bus,
ask it something and print the answer."""
from __future__ import annotations

import argparse
import queue
import time

from groundstation.commands.common import CliError, print_json


def open_live(args: argparse.Namespace):
    """(bus, mission) of the live run; CliError when there is none."""
    from groundstation import liverun
    from swarmlink.bus import Bus
    from swarmlink.bus.config import BusConfig, BusConfigError
    endpoint, mission = args.zenoh_connect, args.mission
    if endpoint is None:
        try:
            live = liverun.find(mission)
        except liverun.LiveRunError as e:
            raise CliError(str(e)) from None
        endpoint, mission = live["endpoint"], live.get("mission") or mission
    elif mission is None:            # the mission of the live run on that endpoint, if this machine runs it
        mission = next((r.get("mission") for r in liverun.runs() if r["endpoint"] == endpoint), None)
    mission = mission or "demo"
    try:
        if getattr(args, "zenoh_secure", None):
            from swarmlink.bus.secure import open_client
            who = "observer" if args.command == "status" else "operator"
            return Bus(open_client(args.zenoh_secure, who, endpoint), name=who), mission
        return Bus.open(BusConfig.client(endpoint), name="operator"), mission
    except BusConfigError as e:
        raise CliError(f"{e} (is the run still going?)") from None


def send(args: argparse.Namespace, command: str, uav: int, extra: dict) -> int:
    """Publish one GcsCommand, wait for the runtime's CommandReply and print it: its text, or with
    --json the object {command, uav, mission, request_id, ok, text}. Exit 0 when the run did it, 1 when it
    refused or did not answer within --timeout."""
    import uuid

    from groundstation.fleet.messages import CommandReply, reply_key
    from swarmlink.bus import keys as bus_keys
    from swarmlink.bus.messages import GcsCommand
    bus, mission = open_live(args)
    rid = uuid.uuid4().hex[:10]
    report = {"command": command, "uav": uav, "mission": mission, "request_id": rid, "ok": False, "text": None}
    try:
        q, _ = bus.inbox(reply_key(mission, rid), (CommandReply,))
        msg = GcsCommand(uav=uav, command=command, args=dict(extra, id=rid))
        end = time.monotonic() + args.timeout
        while time.monotonic() < end:
            bus.publish(bus_keys.gcs(mission, "command", uav), msg)   # the runtime ignores repeats of one id
            try:
                _, r = q.get(timeout=1.0)
            except queue.Empty:
                continue
            report.update(ok=r.ok, text=r.text)
            print_json(report) if args.json else print(r.text)
            return 0 if r.ok else 1
        failure = f"no answer from mission {mission!r} within {args.timeout:g} s"
        if args.json:
            print_json(dict(report, text=failure))
        raise CliError(failure)
    finally:
        bus.close()
