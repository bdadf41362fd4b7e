"""Conformance checks a ground station can point at any MAVLink vehicle (our emulator, ArduPilot/PX4 SITL,
a real autopilot over a radio): identity, AUTOPILOT_VERSION, mission/fence/rally round trips,
set-current, clear, the rejection codes of bad transfers, and command acknowledgement.

    report = run_conformance("udpout:127.0.0.1:14560", log=print)   -> Report(vehicle, checks)

Why the care: it runs against vehicles we do not own.  It never changes an armed vehicle (mutating
checks are skipped, and re-checked before each one), it saves every mission type first and restores it
at the end (verified by a download), and every probe that starts a transfer also ends it.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Callable

from groundstation.conformance_probe import CARRIERS, carrier_kept, probe_mission, probe_schedule, transforms
from swarmlink.mavlink.autopilots import for_heartbeat, readback_difference
from swarmlink.mavlink.gcs import Gcs, LinkError
from swarmlink.mavlink.items import MissionItem, mavlink as M
from swarmlink.mavlink.mission_client import result_name

PASS, FAIL, SKIP = "pass", "fail", "skip"
TYPE_NAMES = {0: "mission", 1: "fence", 2: "rally"}
DEFAULT_REF = (47.397742, 8.545594, 488.0)


@dataclass(frozen=True)
class Check:
    name: str
    result: str
    detail: str = ""


@dataclass
class Report:
    address: str
    vehicle: dict = field(default_factory=dict)
    checks: list[Check] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return bool(self.checks) and all(c.result != FAIL for c in self.checks)

    def as_dict(self) -> dict:
        count = {r: sum(c.result == r for c in self.checks) for r in (PASS, FAIL, SKIP)}
        return {"address": self.address, "vehicle": self.vehicle, "ok": self.ok, "passed": count[PASS],
                "failed": count[FAIL], "skipped": count[SKIP], "checks": [asdict(c) for c in self.checks]}


class ArmedError(Exception):
    pass


def _enum(name: str, v) -> str:
    e = M.enums[name].get(v) if v is not None else None
    return (e.name[len(name) + 1:] if e.name.startswith(name + "_") else e.name) if e else str(v)


def _same(a: MissionItem, b: MissionItem) -> bool:
    """Equal as a vehicle may echo it: INT and float frame variants alike, float32 z, 1e-7 deg rounding."""
    frame = {M.MAV_FRAME_GLOBAL_INT: 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: 3, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: 10}
    return (a.command == b.command and frame.get(a.frame, a.frame) == frame.get(b.frame, b.frame)
            and abs(a.x - b.x) <= 1 and abs(a.y - b.y) <= 1 and (abs(a.z - b.z) < 0.01 or
                                                                  (math.isnan(a.z) and math.isnan(b.z))))


def _match(sent, got, ardupilot: bool) -> str | None:
    """None if `got` is what was sent; else why not.  ArduPilot rewrites item 0 of a mission (home)."""
    if len(sent) != len(got):
        return f"sent {len(sent)} items, read back {len(got)}"
    for k, (a, b) in enumerate(zip(sent, got)):
        if k == 0 and ardupilot and a.mission_type == 0:
            continue
        if not _same(a, b):
            return f"item {k} differs: sent cmd {a.command} ({a.x}, {a.y}, {a.z:g}), got cmd {b.command} " \
                   f"({b.x}, {b.y}, {b.z:g})"
    return None


def probe_items(mission_type: int, ref=DEFAULT_REF) -> list[MissionItem]:
    lat, lon, alt = int(ref[0] * 1e7), int(ref[1] * 1e7), ref[2]
    if mission_type == 0:
        its = [MissionItem(0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, current=1, x=lat, y=lon, z=alt),
               MissionItem(1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_TAKEOFF, x=lat, y=lon, z=20.0)]
        its += [MissionItem(k, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_WAYPOINT, x=lat + 900 * k,
                            y=lon + 500 * (k % 2), z=20.0 + k) for k in range(2, 6)]
        return its
    if mission_type == 1:
        corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
        return [MissionItem(k, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, param1=4,
                            x=lat + 20000 * cx, y=lon + 30000 * cy, mission_type=1)
                for k, (cx, cy) in enumerate(corners)]
    return [MissionItem(k, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_RALLY_POINT, x=lat + 3000 * k, y=lon - 2000,
                        z=25.0, mission_type=2) for k in range(2)]


class _Suite:
    def __init__(self, g: Gcs, report: Report, log: Callable[[str], None], types):
        self.g, self.report, self.log, self.types = g, report, log, types
        self.saved: dict[int, tuple] = {}
        self.ardupilot = False
        self.autopilot = for_heartbeat(0)
        self.ref = DEFAULT_REF

    def add(self, name: str, result: str, detail: str = "") -> bool:
        self.report.checks.append(Check(name, result, detail))
        self.log(f"  {result.upper():4s}  {name}  {detail}")
        return result == PASS

    def ok(self, name, cond, good, bad) -> bool:
        return self.add(name, PASS if cond else FAIL, good if cond else bad)

    def ensure_disarmed(self) -> None:
        p = self.g.peer()
        if p is not None and p.armed:
            raise ArmedError()

    # ---- identity -----------------------------------------------------------------------------------
    def identity(self, peer) -> None:
        self.ardupilot = peer.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
        self.autopilot = for_heartbeat(peer.autopilot, peer.mav_type)
        self.report.vehicle = {"sysid": peer.sysid, "compid": peer.compid, "type": _enum("MAV_TYPE", peer.mav_type),
                               "autopilot": _enum("MAV_AUTOPILOT", peer.autopilot), "armed": peer.armed,
                               "family": self.autopilot.name, "carrier": self.autopilot.carrier}
        self.add("heartbeat", PASS, f"{peer.sysid}:{peer.compid} {self.report.vehicle['type']} "
                                    f"{self.report.vehicle['autopilot']}")
        t0 = time.monotonic()
        hb = [self.g.wait_for("HEARTBEAT", 3.0) for _ in range(2)]
        dt = (time.monotonic() - t0) / 2
        self.ok("heartbeat rate", all(hb) and dt < 2.5, f"{1 / dt:.1f} Hz", "fewer than 2 heartbeats in 3 s")
        av = self.g.request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION")
        if av is None:
            op = self.g.commands.send_long(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,))
            av = self.g.wait_for("AUTOPILOT_VERSION", 3.0)
            self.g.commands.cancel(op, time.monotonic())
        if self.ok("AUTOPILOT_VERSION", av is not None, "", "no AUTOPILOT_VERSION on MAV_CMD_REQUEST_MESSAGE"):
            caps = av.capabilities
            self.report.vehicle["capabilities"] = caps
            self.ok("MISSION_INT capability", caps & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, f"capabilities 0x{caps:x}",
                    f"capabilities 0x{caps:x} lack MAV_PROTOCOL_CAPABILITY_MISSION_INT")
        cr = self.g.command_long(M.MAV_CMD_REQUEST_MESSAGE, (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,))
        self.ok("COMMAND_ACK", cr is not None and cr.status != "timeout", cr.message if cr else "",
                "no COMMAND_ACK for MAV_CMD_REQUEST_MESSAGE")
        cr = self.g.command_long(31014, (0,) * 7)  # MAV_CMD_USER_5: nothing should act on it
        self.ok("COMMAND_ACK for an unknown command", cr is not None and cr.status != "timeout",
                cr.message if cr else "", "no COMMAND_ACK for MAV_CMD_USER_5")
        cur = self.g.wait_for("MISSION_CURRENT", 3.0)
        self.ok("MISSION_CURRENT streamed", cur is not None, f"seq {cur.seq}" if cur else "", "none in 3 s")

    # ---- save / restore -----------------------------------------------------------------------------
    def save(self) -> None:
        for t in self.types:
            r, items = self.g.download(t)
            if r.ok:
                self.saved[t] = items
                self.add(f"download {TYPE_NAMES[t]}", PASS, f"{len(items)} items (saved for restore)")
            elif r.status == "nack" and t != 0:
                self.add(f"download {TYPE_NAMES[t]}", SKIP, f"not supported: {r.message}")
            else:
                self.add(f"download {TYPE_NAMES[t]}", FAIL, r.message)
        m = self.saved.get(0)
        if m and (m[0].x or m[0].y):
            self.ref = (m[0].x / 1e7, m[0].y / 1e7, m[0].z)

    def restore(self) -> None:
        for t, items in self.saved.items():
            self.ensure_disarmed()
            r = self.g.upload(list(items), t) if items else self.g.clear(t)
            r2, back = self.g.download(t)
            why = r.message if not r.ok else (r2.message if not r2.ok else _match(items, back, self.ardupilot))
            if not items and back and self.ardupilot and t == 0 and len(back) == 1:
                why = None  # ArduPilot keeps its home item after a clear
            self.ok(f"restore {TYPE_NAMES[t]}", why is None, f"{len(items)} items back", why or "")

    # ---- round trips --------------------------------------------------------------------------------
    def round_trips(self) -> None:
        for t in self.saved:
            self.ensure_disarmed()
            name, items = TYPE_NAMES[t], probe_items(t, self.ref)
            r = self.g.upload(items, t)
            if not r.ok:
                skip = r.status == "nack" and r.mission_result == M.MAV_MISSION_UNSUPPORTED and t != 0
                self.add(f"upload {name}", SKIP if skip else FAIL, r.message)
                continue
            r, back = self.g.download(t)
            why = r.message if not r.ok else _match(items, back, self.ardupilot)
            self.ok(f"round trip {name}", why is None, f"{len(items)} items", why or "")
            if t == 0:
                self.storage_rules(items, back if r.ok else None)
                self.set_current()
                self.carriers()
            self.ensure_disarmed()
            r = self.g.clear(t)
            r2, back = self.g.download(t)
            empty = r2.ok and (len(back) == 0 or (t == 0 and self.ardupilot and len(back) == 1))
            self.ok(f"clear {name}", r.ok and empty, "empty after clear",
                    r.message if not r.ok else f"{len(back)} items remain")

    def storage_rules(self, items, back) -> None:
        """The download equals what the family's mission store keeps (swarmlink.mavlink.autopilots):
        the rules the ground station verifies uploads with hold for this vehicle."""
        ap = self.autopilot
        if back is None or ap.name == "unknown":
            self.add(f"stored as {ap.name} stores", SKIP, "no download" if back is None else "unknown autopilot")
            return
        why = readback_difference(ap.storage.expected_download(items), back, skip_home=ap.home_item)
        self.ok(f"stored as {ap.name} stores", not why, f"carrier {ap.carrier}", why)

    def carriers(self) -> None:
        """Which slack-metadata carrier this vehicle really stores (upload + download of a one-target
        mission per carrier; the vehicle's own mission is restored at the end), and its transforms."""
        home = self.autopilot.home_item if self.autopilot.name != "unknown" else self.ardupilot
        sched, kept, seen = probe_schedule(), {}, []
        for carrier in CARRIERS:
            self.ensure_disarmed()
            items = probe_mission(sched, self.ref, carrier, home)
            r = self.g.upload(items, 0)
            if not r.ok:
                kept[carrier] = f"refused: {r.message}"
                continue
            r, back = self.g.download(0)
            why = r.message if not r.ok else carrier_kept(sched, back, self.ref, carrier, home)
            kept[carrier] = why or "stored"
            if r.ok and not seen:
                seen = transforms(items, back, home)
        chosen = next((c for c in CARRIERS if kept[c] == "stored"), "sidecar")
        self.report.vehicle.update(carrier_probe=kept, stored_carrier=chosen, transforms=seen)
        detail = f"{chosen} ({'; '.join(f'{c}: {w}' for c, w in kept.items())})"
        expect = self.autopilot.carrier
        self.ok("metadata carrier", self.autopilot.name == "unknown" or chosen == expect, detail,
                f"{detail}; the runtime would use {expect} for {self.autopilot.name}")
        self.add("storage transforms", PASS, ", ".join(seen) or "none: kept as sent")

    def set_current(self) -> None:
        r = self.g.set_current(2)
        self.ok("MISSION_SET_CURRENT", r.ok, r.message, r.message)
        cr = self.g.command_long(M.MAV_CMD_DO_SET_MISSION_CURRENT, (3,))
        cur = self.g.wait_for("MISSION_CURRENT", 3.0, where=lambda m: m.seq == 3) if cr and cr.ok else None
        self.ok("MAV_CMD_DO_SET_MISSION_CURRENT", cur is not None, "ACCEPTED, MISSION_CURRENT 3",
                cr.message if cr and not cr.ok else "no MISSION_CURRENT with seq 3")

    # ---- rejection codes ----------------------------------------------------------------------------
    def _count(self, n):
        return M.MAVLink_mission_count_message(*self.g.target, n, 0)

    def _reply(self, msg, timeout=1.5):
        return self.g.exchange(msg, ("MISSION_ACK", "MISSION_REQUEST_INT", "MISSION_REQUEST"), timeout)

    def _cancel(self):
        self.g.send(M.MAVLink_mission_ack_message(*self.g.target, M.MAV_MISSION_OPERATION_CANCELLED, 0))

    def _bad_upload(self, name: str, bad: MissionItem, expect: int) -> None:
        self.ensure_disarmed()
        good = probe_items(0, self.ref)[:2]
        rep = self._reply(self._count(2))
        if rep is None or rep.get_type() == "MISSION_ACK":
            self.add(name, FAIL, "no MISSION_REQUEST for a 2-item upload")
            return
        rep = self._reply(good[0].to_int_msg(*self.g.target))
        if rep is None or rep.get_type() == "MISSION_ACK":
            self.add(name, FAIL, "vehicle did not request item 1")
            self._cancel()
            return
        rep = self._reply(replace(bad, seq=1).to_int_msg(*self.g.target))
        if rep is None or rep.get_type() != "MISSION_ACK":
            self._cancel()
            self.add(name, FAIL, "no MISSION_ACK for the bad item")
        elif rep.type == M.MAV_MISSION_ACCEPTED:
            self.add(name, FAIL, "vehicle ACCEPTED it")
        else:
            exact = "" if rep.type == expect else f" (spec: {result_name(expect)})"
            self.add(name, PASS, result_name(rep.type) + exact)

    def rejections(self) -> None:
        self.ensure_disarmed()
        before = self.g.download(0)[1]
        rep = self._reply(self._count(65535))
        if rep is not None and rep.get_type() != "MISSION_ACK":
            self._cancel()
        self.ok("NO_SPACE for a 65535-item upload", rep is not None and rep.get_type() == "MISSION_ACK"
                and rep.type != M.MAV_MISSION_ACCEPTED, result_name(rep.type) if rep is not None and
                rep.get_type() == "MISSION_ACK" else "", "vehicle started the upload" if rep else "no answer")
        lat, lon = int(self.ref[0] * 1e7), int(self.ref[1] * 1e7)
        self._bad_upload("INVALID_PARAM5_X for latitude 95 deg",
                         MissionItem(1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, x=950000000, y=lon, z=20.0),
                         M.MAV_MISSION_INVALID_PARAM5_X)
        self._bad_upload("UNSUPPORTED_FRAME for frame 12 (BODY_FRD)",
                         MissionItem(1, M.MAV_FRAME_BODY_FRD, 16, x=lat, y=lon, z=20.0),
                         M.MAV_MISSION_UNSUPPORTED_FRAME)
        r, after = self.g.download(0)
        if self.autopilot.storage.upload_rules.in_place:     # ArduPilot: each wrote item 0, over old[:2]
            expect, name = probe_items(0, self.ref)[:1] + list(before[1:2]), "rejected upload keeps what it wrote"
        else:
            expect, name = before, "rejected upload leaves the old mission"
        why = r.message if not r.ok else _match(expect, after, self.ardupilot)
        self.ok(name, why is None, f"{len(after)} items as the autopilot keeps them", why or "")
        n = len(after)
        rep = self.g.exchange(M.MAVLink_mission_request_int_message(*self.g.target, n + 10, 0), "MISSION_ACK", 1.5)
        self.ok("INVALID_SEQUENCE for a request past the end", rep is not None and rep.type != M.MAV_MISSION_ACCEPTED,
                result_name(rep.type) if rep else "", "no MISSION_ACK" if rep is None else "ACCEPTED")
        self.sequencing()

    def sequencing(self) -> None:
        self.ensure_disarmed()
        its = probe_items(0, self.ref)[:3]
        req = lambda m, s: m is not None and m.get_type().startswith("MISSION_REQUEST") and m.seq == s  # noqa: E731
        rules = self.autopilot.storage.upload_rules
        first = self._reply(self._count(3))
        again = self._reply(its[2].to_int_msg(*self.g.target), 1.0) if req(first, 0) else None
        if rules.stray == "nack":        # ArduPilot: INVALID_SEQUENCE and nothing else, the upload goes on
            fine = again is not None and again.get_type() == "MISSION_ACK" and \
                again.type == M.MAV_MISSION_INVALID_SEQUENCE
            self.ok("out-of-sequence item answered INVALID_SEQUENCE", fine, "item 2 refused, the upload goes on",
                    f"got {again.get_type() if again else 'nothing'}")
        else:
            fine = req(again, 0)
            self.ok("out-of-sequence item re-requested", fine, "item 2 dropped, item 0 requested again",
                    f"got {again.get_type() if again else 'nothing'}")
        if not fine:
            self._cancel()
            return
        for k in (0, 1):
            self._reply(its[k].to_int_msg(*self.g.target), 1.0)
        done = self._reply(its[2].to_int_msg(*self.g.target), 1.5)
        repeat = self._reply(its[2].to_int_msg(*self.g.target), 1.5) if done is not None else None
        got = "nothing" if repeat is None else repeat.get_type()
        if repeat is not None and got == "MISSION_ACK":
            got = result_name(repeat.type)
        if rules.idle_item is None:      # PX4: the repeat of the last item is ACKed again
            self.ok("repeated last item (lost final ACK)", got == "MAV_MISSION_ACCEPTED",
                    "last item again -> ACCEPTED again", f"got {got}")
        else:                            # ArduPilot: any item while not receiving is an error; a read-back decides
            want = result_name(rules.idle_item)
            self.ok("repeated last item (lost final ACK)", got == want,
                    f"last item again -> {want} (the read-back decides a lost final ACK)", f"got {got}")
        first = self._reply(self._count(5))
        self._cancel()
        good = "OPERATION_CANCELLED honoured"
        if not rules.ack_cancels:        # ArduPilot has no MISSION_ACK handler: its upload still runs
            busy = self.g.exchange(M.MAVLink_mission_request_list_message(*self.g.target, 0),
                                   ("MISSION_ACK", "MISSION_COUNT"), 1.5)
            ignored = busy is not None and busy.get_type() == "MISSION_ACK"
            good = "cancel ignored (reads refused until the upload ends), ended by uploading the mission again"
            ended = self.g.upload(its, 0, limit=30)          # the uploader's new MISSION_COUNT restarts it
            if not (ignored and ended.ok):
                first = None
        r, back = self.g.download(0)
        why = r.message if not r.ok else _match(its, back, self.ardupilot)
        self.ok("cancelled upload leaves the mission", req(first, 0) and why is None, good,
                why or "no request for the 5-item upload, or the cancel was not what the autopilot does")


def run_conformance(address: str, *, target=None, sysid: int = 255, connect_timeout: float = 10.0,
                    timeout: float = 1.5, types=(0, 1, 2), log: Callable[[str], None] = lambda s: None,
                    signing_key: bytes | None = None) -> Report:
    report = Report(address)
    with Gcs(address, sysid, 190, target=target, timeout=timeout, signing_key=signing_key) as g:
        try:
            peer = g.connect(connect_timeout)
        except LinkError as e:
            report.checks.append(Check("heartbeat", FAIL, str(e)))
            return report
        s = _Suite(g, report, log, types)
        s.identity(peer)
        if peer.armed:
            s.add("mission checks", SKIP, "vehicle is armed: nothing that changes it is run")
            return report
        s.save()
        try:
            s.rejections()
            s.round_trips()
        except ArmedError:
            s.add("mission checks", FAIL, "vehicle armed during the run: stopped, mission NOT restored")
            return report
        try:
            s.restore()
        except ArmedError:
            s.add("restore", FAIL, "vehicle armed before the restore: mission NOT restored")
    return report
