"""`swarm mission`: upload, download or clear a vehicle's MAVLink mission (and fence / rally points)."""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace

from groundstation.commands.common import (BAD_INPUT, FAILED, MISSION_TYPES, CliError, actions, add_json, add_types,
                                           add_vehicle, parse_target, print_json, progress, signing_key)
from swarmlink.mavlink.rtt import BUDGET

HELP = "upload, download or clear a vehicle's MAVLink mission"
DESCRIPTION = """Upload, download or clear a vehicle's mission over MAVLink.

FILE is QGC WPL 110 text (item 0 = home, as QGroundControl and MAVProxy write it) or a QGroundControl
.plan (mission, geofence and rally points).  ADDRESS is a pymavlink connection string: udpout:HOST:PORT,
udpin:HOST:PORT, tcp:HOST:PORT or a serial device (/dev/ttyUSB0,57600).

  swarm mission upload mission.waypoints --to udpout:127.0.0.1:14560
  swarm mission download --from udpout:127.0.0.1:14560 --out got.plan --types all
  swarm mission clear --from udpout:127.0.0.1:14560

Exit status 0 only when every transfer completed and was acknowledged; 1 when the vehicle refused or
timed out (the message says at which item and with which MAV_MISSION_RESULT); 2 for bad input.
Before a mission upload the vehicle's mission is read, and after a failed one read again, so the
message says what the vehicle now holds: ArduPilot writes items as they arrive ("partial mission:
items 0..k-1 of the new one"), PX4 switches only to a complete mission ("old mission intact"). An
error or silence after the last item was sent is decided by that read-back: ArduPilot answers a re-sent
last item with MAV_MISSION_ERROR when only its final ACK was lost, so a mission read back equal to the
new one is a success ("confirmed_by": "readback" in --json)."""

PROGRESS_MIN_ITEMS = 20
READBACK_WAIT = 12.0     # s: a read-back after a failed upload is retried this long while the vehicle
                         # answers DENIED (ArduPilot during its own upload, which it ends 8 s after an item)


def _common(p: argparse.ArgumentParser) -> None:
    add_vehicle(p)
    p.add_argument("--retries", type=int, default=5, metavar="N", help="re-sends at least before giving up (default 5)")
    p.add_argument("--budget", type=float, default=BUDGET, metavar="S",
                   help=f"give up a transfer after S s without progress from a silent vehicle (default {BUDGET:g}: "
                        "longer than ArduPilot's 8 s; a vehicle still heard is asked again)")
    p.add_argument("--raw", action="store_true", help="no seq-0 home translation: the file's items go over "
                   "MAVLink as they are (default: item 0 = home is dropped for non-ArduPilot vehicles on upload and "
                   "a placeholder home put back on download)")
    p.add_argument("--no-readback", action="store_true", help="upload: do not read the vehicle's mission before "
                   "and after a failed upload (the failure then cannot say what the vehicle holds)")
    add_json(p, "the result {action, address, ok, transfers[, out][, holds]}")


def register(p: argparse.ArgumentParser) -> None:
    action = actions(p)
    up = action("upload", "upload FILE to a vehicle")
    up.add_argument("file", metavar="FILE")
    up.add_argument("--to", required=True, metavar="ADDRESS", dest="address")
    add_types(up, "all", "which parts of FILE to upload (all: every part the file has)")
    _common(up)
    down = action("download", "download a vehicle's mission into FILE")
    down.add_argument("--from", required=True, metavar="ADDRESS", dest="address")
    down.add_argument("--out", required=True, metavar="FILE")
    add_types(down, "mission", "what to download (fence and rally need a .plan FILE)")
    _common(down)
    clr = action("clear", "clear a vehicle's mission")
    clr.add_argument("--from", required=True, metavar="ADDRESS", dest="address")
    add_types(clr, "mission", "what to clear")
    _common(clr)


class _Progress:
    """Progress lines on stderr at 10% steps, for transfers of PROGRESS_MIN_ITEMS items or more.
    n = 0 (a download): the count is learnt from the first call, which reports item 1 of n."""

    def __init__(self, label: str, n: int, quiet: bool):
        self.label, self.n, self.quiet, self.shown = label, n, quiet, -1

    def __call__(self, f: float) -> None:
        if self.n == 0 and f > 0:
            self.n = int(round(1 / f))
        if self.n < PROGRESS_MIN_ITEMS:
            return
        step = int(f * 10)
        if not self.quiet and step > self.shown:
            self.shown = step
            print(f"  {self.label}: {int(f * 100):3d}% ({int(round(f * self.n))}/{self.n} items)", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    from groundstation import missionfile
    from swarmlink.mavlink.gcs import Gcs, LinkError
    from swarmlink.mavlink.mission_work import SUCCESS
    from swarmlink.mavlink.transport import TransportError

    if args.retries < 0 or not args.budget >= 0:
        raise CliError("--retries and --budget must not be negative", BAD_INPUT)
    key = signing_key(args)
    target = parse_target(args.target)
    types = list(args.types)
    log = progress(args)
    if args.action == "upload":
        try:
            f = missionfile.read(args.file)
        except missionfile.MissionFileError as e:
            raise CliError(str(e), BAD_INPUT) from None
        present = [t for t in types if f.by_type(MISSION_TYPES[t])]
        if not present:
            raise CliError(f"{args.file}: no {'/'.join(types)} items to upload", BAD_INPUT)
        if len(types) < len(MISSION_TYPES):          # asked for by name: say what the file did not have
            for t in types:
                if t not in present:
                    log(f"swarm mission: {args.file} has no {t} items: the vehicle's {t} is left as it is")
        types = present
    if args.action == "download" and types != ["mission"] and not missionfile.is_plan(args.out):
        raise CliError("fence and rally points need a .plan output file", BAD_INPUT)
    report = {"action": args.action, "address": args.address, "ok": False, "transfers": []}
    try:
        gcs = Gcs(args.address, args.sysid, 190, target=target, signing_key=key, timeout=args.timeout,
                  retries=args.retries, budget=args.budget)
    except TransportError as e:
        raise CliError(str(e), BAD_INPUT) from None
    with gcs:
        try:
            peer = gcs.connect(args.connect_timeout)
        except LinkError as e:
            raise CliError(str(e), FAILED) from None
        log(f"swarm mission: vehicle {peer.sysid}:{peer.compid} on {args.address}")
        downloaded = {}
        confirmed = {}           # upload type -> True: its failure after the last item was undone by the read-back
        for t in types:
            code = MISSION_TYPES[t]
            if args.action == "upload":
                items = list(f.by_type(code))
                if code == 0 and not args.raw:
                    try:
                        items = list(missionfile.to_vehicle(items, peer.autopilot))
                    except missionfile.MissionFileError as e:
                        raise CliError(f"{args.file}: {e}", BAD_INPUT) from None
                old = _snapshot(gcs, log) if code == 0 and not args.no_readback else None
                res = gcs.upload(items, code, _Progress(f"upload {t}", len(items), args.quiet))
                n = len(items)
                if not res.ok and code == 0 and not args.no_readback:
                    held, stored = _holds(gcs, res, items, old, peer, log)
                    report["holds"] = held
                    if stored:                               # the read-back decides: stored, the final ACK lost
                        confirmed[t] = True
                        res = replace(res, status=SUCCESS, mission_result=None, item=None,
                                      message=f"uploaded {n} items, confirmed by reading them back ({res.message}; "
                                              f"the vehicle holds {held})")
                    else:
                        res = replace(res, message=f"{res.message}; the vehicle now holds {held}")
            elif args.action == "download":
                res, got = gcs.download(code, _Progress(f"download {t}", 0, args.quiet))
                downloaded[t] = missionfile.from_vehicle(got, peer.autopilot) if code == 0 and not args.raw else got
                n = len(got)
            else:
                res = gcs.clear(code)
                n = 0
            report["transfers"].append({"type": t, "items": n, "status": res.status, "message": res.message,
                                        "mission_result": res.mission_result, "item": res.item,
                                        **({"confirmed_by": "readback"} if confirmed.get(t) else {})})
            if not res.ok:
                if args.json:
                    print_json(report)
                raise CliError(f"{args.action} {t} failed: {res.message}", FAILED)
            log(f"swarm mission: {t}: {res.message}")
    if args.action == "download":
        mf = missionfile.MissionFile(downloaded.get("mission", ()), downloaded.get("fence", ()),
                                     downloaded.get("rally", ()))
        try:
            missionfile.write(args.out, mf)
        except missionfile.MissionFileError as e:
            raise CliError(str(e), BAD_INPUT) from None
        report["out"] = args.out
        log(f"swarm mission: wrote {args.out}")
    report["ok"] = True
    if args.json:
        print_json(report)
    return 0


def _snapshot(gcs, log):
    """The vehicle's mission before an upload (None if it cannot be read: the failure says less)."""
    res, got = gcs.download(0)
    if res.ok:
        return list(got)
    log(f"swarm mission: could not read the vehicle's mission before uploading ({res.message})")
    return None


def _holds(gcs, failed, items, old, peer, log) -> tuple[str, bool]:
    """Read the mission back after the failed upload `failed`: (what the vehicle holds in words, whether
    the upload succeeded after all: readback_verdict)."""
    from swarmlink.mavlink.autopilots import for_heartbeat
    from swarmlink.mavlink.autopilots.holding import readback_verdict
    from swarmlink.mavlink.items import mavlink as M

    heard = gcs.mission.heard_at is not None and time.monotonic() - gcs.mission.heard_at < 1.0
    if not heard and gcs.wait_for("HEARTBEAT", timeout=3.0) is None:
        return "an unknown mission: the vehicle is not heard", False
    end = time.monotonic() + READBACK_WAIT
    while True:
        res, got = gcs.download(0)
        # DENIED: its side of the upload still runs; OPERATION_CANCELLED: that side just gave up (the ACK
        # meant for the upload ends the download that met it)
        busy = res.mission_result in (M.MAV_MISSION_DENIED, M.MAV_MISSION_OPERATION_CANCELLED)
        if res.ok or not busy or time.monotonic() > end:
            break
        log(f"swarm mission: read-back refused ({res.message}) while the vehicle's side of the upload ends; "
            "asking again")
        time.sleep(0.5)
    if not res.ok:
        return f"an unknown mission: the read-back failed ({res.message})", False
    ap = for_heartbeat(peer.autopilot, peer.mav_type)
    h, stored = readback_verdict(failed, items, got, ap.storage, old)
    return h.describe(), stored

