"""The vehicle agent's runtime: MAVLink to its autopilot, Zenoh to its peers, the FSM in between.

A thin IO shell around sans-IO parts: swarmlink.mavlink (Link heartbeats, MissionClient transfers),
vehicle_agent.predict (flight-model forecasts) and swarmlink.collab.fsm (decisions). It holds its
collaborators: its clocks (vehicle_agent.clock), its bus inboxes (vehicle_agent.mailbox), its flight
(vehicle_agent.motion: position, holds, stalls), the edits of the autopilot's mission
(vehicle_agent.mission_edits) and what its FSM sends (vehicle_agent.outbox). One thread runs
`step()` in a loop (or an AgentPool steps many agents); `start_agent(...)` is what the fleet runtime
calls for in-process agents, `python -m vehicle_agent` the standalone CLI.

The mission on the autopilot is the agent's durable memory: on (re)start it downloads it and
rebuilds the FSM from the coming visits and their epochs (slack metadata version field), read from
the carrier its autopilot stores (ArduPilot: script-message items; PX4: the Sidecar the ground station
published, kept by vehicle_agent.sidecars). The autopilot's family comes from its HEARTBEAT
(swarmlink.mavlink.autopilots); a hold starts when the vehicle is at its target's waypoint (both
autopilots report a waypoint reached only when its hold is over).
"""
from __future__ import annotations

import logging
import math
import threading
import time
import uuid
from dataclasses import replace
from typing import Any

from swarmlink.bus import keys as bus_keys
from swarmlink.bus import Bus
from swarmlink.bus.messages import GcsPlan, UavState
from swarmlink.collab.config import Config, agent_config
from swarmlink.collab.fsm import CollabFSM
from swarmlink.collab.messages import Claims, Transition, publish
from swarmlink.collab.table import CollabProtocolError
from swarmlink.collab.values import (Forecast, Owned, Quote, WorkFinished, WorkInserted)
from swarmlink.geo import geodetic_to_enu
from swarmlink.mavlink.autopilots import SIDECAR, ArduCopter, for_heartbeat
from swarmlink.mavlink.items import mavlink
from swarmlink.mavlink.link import Link
from swarmlink.mavlink.mission_client import MissionClient
from swarmlink.mavlink.slackmeta import MissionFormatError, decode, flavor_for
from swarmlink.mavlink.transport import Connection
from swarmlink.record.fsm import tap
from vehicle_agent import predict
from vehicle_agent.awards import Awards
from vehicle_agent.clock import MissionClock
from vehicle_agent.mailbox import Mailbox
from vehicle_agent.mission_edits import MissionEdits, MissionView, overdue_wait
from vehicle_agent.motion import Motion
from vehicle_agent.outbox import Outbox
from vehicle_agent.profile import ProfileError, profile_from_dict
from vehicle_agent.sidecars import SidecarStore

__all__ = ["VehicleAgent", "start_agent", "COMPID"]

log = logging.getLogger("vehicle_agent")
COMPID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER


class VehicleAgent:
    def __init__(self, profile: predict.UavProfile | None, mavlink_address: str | Connection, bus: Bus, *,
                 collab: bool = True, config: Config | None = None, mission_start: float | None = None,
                 autopilot_compid: int = 1, publish_period: float = 0.5, poll_wait: float = 0.005,
                 uav: int | None = None, mission: str | None = None, pessimism: float = 1.0,
                 wall=time.monotonic, wait_for_plan: bool = False, sidecar_file: str | None = None):
        """profile None: wait for the ground station's plan message to carry the scenario
        (`plan["scenario"]`, the scenario file as a dict); then `uav` and `mission` are required.
        wait_for_plan: read the autopilot's mission only once the ground station's plan message came
        (`swarm run` publishes it while the vehicles climb, before the mission starts): 250 agents
        reading missions while the ground station uploads them doubled the start-up's traffic.
        sidecar_file: where the metadata sidecar of a PX4 mission is kept across restarts."""
        if profile is None and (uav is None or mission is None):
            raise ValueError("without a profile, give uav= and mission=")
        self.p, self.bus, self.wall = profile, bus, wall
        self.uav = profile.uav if profile else int(uav)
        self.mission = profile.mission if profile else str(mission)
        self.cfg = replace(config or Config(), collaborate=collab and (config or Config()).collaborate)
        self.clock = MissionClock(wall, mission_start)
        self.conn = Connection(mavlink_address, sysid=self.uav, compid=COMPID) \
            if isinstance(mavlink_address, str) else mavlink_address
        self.link = Link(self.uav, COMPID, mav_type=mavlink.MAV_TYPE_ONBOARD_CONTROLLER)
        self.client = MissionClient(target=(self.uav, autopilot_compid), sysid=self.uav, compid=COMPID)
        self.client.int_items = True                 # answer ArduPilot's MISSION_REQUEST with exact ITEM_INTs
        self.publish_period = publish_period
        self.poll_wait = poll_wait             # wall s one step waits for MAVLink (bus latency bound)
        self.autopilot = (self.uav, autopilot_compid)
        self.ap = ArduCopter()                 # its family, from its HEARTBEAT (ArduCopter until heard)
        self.link_ok = False                   # autopilot heard within Link.lost_after
        self.mailbox = Mailbox(bus, self.mission, self.uav)
        # autopilot view
        self.view = MissionView()
        # pessimism: see predict.forecast (unexplained delays last as long again)
        self.motion = Motion(self.view, self.clock.mission_time, pessimism)
        self.sidecars = SidecarStore(sidecar_file)
        self._unadopted: list | None = None    # downloaded before the first MISSION_CURRENT
        self.edits = MissionEdits(self.client, self.view, wall, uav=self.uav, profile=lambda: self.p,
                                  progress=self.motion.progress, now=self.clock.mission_time, on_download=self._adopt,
                                  on_inserted=self._inserted, wait_for_plan=wait_for_plan, sidecars=self.sidecars,
                                  on_sidecar=lambda sc: self.outbox.sidecar(self.uav, sc, self.clock.mission_time()))
        self.fsm: CollabFSM | None = None
        self._tap = None                       # swarmlink.record.fsm.FsmTap of self.fsm
        self.outbox = Outbox(bus, self.mission)  # what the FSM sends (an AgentPool defers the record's part)
        self._finished: set[int] = set()
        self._last_pub = -1e9
        self._last_pub_wall = 0.0
        self._last_forecast = -1e9
        self._last_forecast_wall = -1e9
        self.errors = 0
        self.transitions: list = []            # every Transition, for tests and reports
        self.awards = Awards(self.uav)         # the awarded works the uploads carry (vehicle_agent.awards)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def mission_time(self) -> float | None:
        return self.clock.mission_time()

    @property
    def reconciled(self) -> int:
        """Uploads that ended after the FSM gave up on them (vehicle_agent.awards)."""
        return self.awards.reconciled

    def has_mail(self, waking_only: bool = True) -> bool:
        """Bus mail waiting (waking_only: in the inboxes that wake it; an AgentPool polls this)."""
        return self.mailbox.has_mail(waking_only)

    # -- lifecycle -----------------------------------------------------------------------------
    def start(self) -> "VehicleAgent":
        self._thread = threading.Thread(target=self.run, name=f"agent-{self.uav}", daemon=True)
        self._thread.start()
        return self

    def run(self) -> None:
        while not self._stop.is_set():
            try:
                self.step()
            except Exception:                                  # never let one bad step kill the agent
                self.errors += 1
                log.exception("agent %s: step failed", self.uav)
                time.sleep(0.01)

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        self.mailbox.close()
        self.conn.close()

    # -- one iteration -------------------------------------------------------------------------
    def step(self, wait: float | None = None, mail_only: bool = False) -> None:
        """One iteration; mail_only (an AgentPool's step for bus mail): of the bus inboxes only those
        that wake the agent, the periodic ones wait for its next full step (off a round's path)."""
        try:
            self._step(self.poll_wait if wait is None else wait, mail_only)
        finally:                # the FSM inputs of this step's decisions, after what they sent (one put)
            if not self.outbox.deferred:
                self.outbox.flush()

    def _step(self, wait: float, mail_only: bool = False) -> None:
        for msg in self.mailbox.wait(self.conn, wait):
            self.link.handle(msg, self.wall())
            for m in self.client.handle(msg, self.wall()):
                self.conn.send(m)
            self._telemetry(msg)
        wall = self.wall()                   # timers after what arrived: a late step never resends
        for m in self.link.poll(wall) + self.client.poll(wall):     # what an answer already waiting for
            self.conn.send(m)
        for ev in self.link.pop_events():
            if (ev.peer.sysid, ev.peer.compid) == self.autopilot:
                self.link_ok = type(ev).__name__ != "PeerLost"
                log.log(logging.WARNING if not self.link_ok else logging.INFO, "agent %s: autopilot link %s",
                        self.uav, "lost" if not self.link_ok else "up")
        self.edits.step()
        for m in self.mailbox.messages(mail_only):
            self._bus_message(m)
        if self.clock.mission_start is not None:
            self.mailbox.stop_states()
        now = self.mission_time()
        if now is None or self.fsm is None:
            return
        self._track(now)
        if self.fsm is not None:
            self._act(self.fsm.poll(now), now)
            # every publish_period of sim time, but at most 10 times per wall second
            if now - self._last_pub >= self.publish_period and wall - self._last_pub_wall >= 0.1:
                self._last_pub, self._last_pub_wall = now, wall
                self.fsm.cfg = agent_config(self.cfg, self.clock.rate)   # follows the measured sim rate
                self._publish_state(now)

    # -- MAVLink -------------------------------------------------------------------------------
    def _telemetry(self, msg) -> None:
        if msg.get_srcSystem() != self.uav:
            return
        t, v = msg.get_type(), self.view
        if t == "HEARTBEAT":
            if msg.get_srcComponent() == self.autopilot[1] and msg.autopilot != self.ap.mav_autopilot and \
                    msg.type != mavlink.MAV_TYPE_GCS:
                self.ap = for_heartbeat(msg.autopilot, msg.type)
        elif t == "GLOBAL_POSITION_INT":
            self.clock.position_time(msg.time_boot_ms)
            pos = None
            if self.p is not None:
                o = self.p.origin
                e, n, _ = geodetic_to_enu(msg.lat / 1e7, msg.lon / 1e7, o[2], *o)
                pos = (e, n, msg.relative_alt / 1000.0)
            self.motion.moved(pos, math.sqrt(msg.vx ** 2 + msg.vy ** 2 + msg.vz ** 2) / 100.0)
        elif t == "SYSTEM_TIME":
            self.clock.system_time(msg.time_boot_ms)
        elif t in ("MISSION_CURRENT", "MISSION_ITEM_REACHED") and self.edits.moving_current:
            return       # numbered by the mission before our upload: the vehicle's index is being moved
        elif t == "MISSION_CURRENT":
            if msg.seq != v.seq:
                v.hold_since = None
            v.seq = msg.seq
            if self._unadopted is not None:
                self._adopt(self._unadopted)
            if self.edits.idle and msg.total != v.total and msg.total != self.ap.mission_total(len(v.items)):
                self.edits.read_again()          # changed: read it now, not at the retry
            v.total = msg.total
            self.clock.mission_current(v.seq, 0 if v.flavor is not None and not v.flavor.home_item else 1)

    def _adopt(self, items: list) -> None:
        """A mission read from the autopilot: decode it and (re)build the FSM from its coming visits."""
        v = self.view
        if items and (v.seq < 0 or self.p is None):   # needs MISSION_CURRENT (what is done) and the origin
            self._unadopted = items
            return
        self._unadopted = None
        if not items:
            v.items, v.schedule = [], None
            self.edits.read_again(self.wall() + 1.0)
            return
        flavor = flavor_for(self.ap)
        try:
            sched = decode(items, self.p.origin, flavor, self.sidecars.find(items, flavor.home_item))
        except MissionFormatError as e:
            waiting = flavor.carrier == SIDECAR and self.sidecars.find(items, flavor.home_item) is None
            log.log(logging.INFO if waiting else logging.WARNING, "agent %s: mission is not slack-annotated (%s); "
                    "collaboration off for it%s", self.uav, e, " until its sidecar comes" if waiting else "")
            self.outbox.flush()
            if self._tap is not None:
                self._tap.flush()
            v.items, v.schedule, self.fsm, self._tap = items, None, None, None
            self.outbox.tap = None
            return
        same = v.schedule is not None and [(x.target, x.meta.version) for x in sched.visits] == \
            [(x.target, x.meta.version) for x in v.schedule.visits]
        v.items, v.schedule, v.flavor, v.storage = items, sched, flavor, self.ap.storage
        v.total = self.ap.mission_total(len(items))
        if same and self.fsm is not None:
            return
        seq = max(v.seq, 0)
        owned = [Owned(x.target, x.meta.version, x.position, x.meta.deadline, x.meta.activities)
                 for x in predict.coming(sched, seq)]
        passed = [(x.target, x.meta.version) for x in sched.visits if x.waypoint_seq < seq]
        self.fsm = CollabFSM(self.uav, owned, self._estimate, agent_config(self.cfg, self.clock.rate),
                             boot=uuid.uuid4().hex[:6], passed=passed)
        self.outbox.flush()                          # the previous FSM's last transitions and inputs
        if self._tap is not None:
            self._tap.flush()
        # its inputs on uav/<id>/fsm, for `swarm replay --check`
        self._tap = self.outbox.tap = tap(self.fsm, self.bus, self.mission, self.wall, deferred=True)
        self._finished = {t for t, _ in passed}
        try:
            predict.warm(self.p, sched)
        except ValueError as e:                      # no obstacle-free leg: quotes will say so
            log.warning("agent %s: %s", self.uav, e)
        log.info("agent %s: mission of %d items, %d targets to do", self.uav, len(items), len(owned))

    # -- FSM -----------------------------------------------------------------------------------
    def _estimate(self, req, now: float):
        if self.view.schedule is None or self.motion.position is None or not self.link_ok:
            return None
        try:
            q = predict.quote(self.p, self.view.schedule, self.motion.progress(now), req,
                              min(0.0, self.cfg.risk_margin))
        except ValueError as e:          # e.g. no obstacle-free path from where it is: it cannot help (declines)
            log.warning("agent %s: no quote for %s: %s", self.uav, req.req_id, e)
            return None
        return None if q is None else Quote(finish=q[0], detour=q[1])

    def _inserted(self, req_id: str, ok: bool) -> None:
        """The upload of an awarded work ended: tell the FSM (which acknowledges the award), if it
        still waits for it; else reconcile the mission with it (vehicle_agent.awards)."""
        now = self.mission_time() or 0.0
        if self.awards.waited(req_id, self.fsm):
            self._act(self.fsm.handle(WorkInserted(req_id, ok), now), now)
            return
        undo = self.awards.reconcile(req_id, ok, self.fsm, self.edits.pending)
        if undo is not None:
            self.edits.queue([undo])

    def _track(self, now: float) -> None:
        s = self.view.schedule
        late = overdue_wait(self.view, now)
        if late is not None and self.edits.move_to(late):     # arrived late: the ready time has come
            log.info("agent %s: ready time passed while waiting: on to item %s", self.uav, late)
        for v in s.visits:
            if v.waypoint_seq < self.view.seq and v.target not in self._finished:
                self._finished.add(v.target)
                if v.target in self.fsm.owned:
                    self._act(self.fsm.handle(WorkFinished(v.target), now), now)
        if now - self._last_forecast >= 0.2 and self.wall() - self._last_forecast_wall >= 0.05:
            self._last_forecast, self._last_forecast_wall = now, self.wall()
            ends = tuple(e for e in predict.forecast(self.p, s, self.motion.progress(now)) if e[0] in self.fsm.owned)
            self._act(self.fsm.handle(Forecast(ends), now), now)

    def _bus_message(self, m: Any) -> None:
        if isinstance(m, UavState):
            if m.uav != self.uav:
                self.clock.peer_time(m.time)
            return
        if isinstance(m, GcsPlan):
            self._plan(m)
            return
        now = self.mission_time()
        if self.fsm is None or now is None or isinstance(m, Transition):     # transitions are for the record
            return
        try:
            self._act(self.fsm.handle(m, now), now)
        except CollabProtocolError as e:
            self.errors += 1
            log.warning("agent %s: %s", self.uav, e)

    def _plan(self, m: GcsPlan) -> None:
        """The ground station's plan: the mission clock, and the scenario when it came without one."""
        plan = m.plan if isinstance(m.plan, dict) else {}
        start = plan.get("mission_start")
        if isinstance(start, (int, float)) and not isinstance(start, bool):
            self.clock.mission_start = float(start)
        if self.p is None and isinstance(plan.get("scenario"), dict):
            try:
                self.p = replace(profile_from_dict(plan["scenario"], self.uav, "gcs_plan"), mission=self.mission)
            except ProfileError as e:
                self.errors += 1
                log.warning("agent %s: %s", self.uav, e)
        car = (plan.get("sidecars") or {}).get(str(self.uav)) if isinstance(plan.get("sidecars"), dict) else None
        if isinstance(car, str) and self.sidecars.keep_json(car) and self.view.schedule is None and self.view.items:
            self._unadopted = self._unadopted or self.view.items      # read with it now
        self._answer_sidecar(car)
        self.edits.plan_heard = True
        if self._unadopted is not None and self.view.seq >= 0:
            self._adopt(self._unadopted)
        # re-read only a copy that may be stale: at x20 a needless download at mission start held
        # the first handover's upload back by tens of mission seconds
        if self.view.schedule is None or self.view.total != self.ap.mission_total(len(self.view.items)):
            self.edits.read_again(at=None)

    def _answer_sidecar(self, car: Any) -> None:
        """A plan without the sidecar of the mission this agent flies (it changed the mission while no
        ground station ran: a handover) is answered with that sidecar: a resumed ground station cannot
        decode the mission without it, and only this agent has it."""
        v = self.view
        if v.flavor is not None and v.flavor.carrier == SIDECAR and v.schedule is not None:
            mine = self.sidecars.unknown_to(car, v.items, v.flavor.home_item)
            if mine is not None:
                self.outbox.sidecar(self.uav, mine, self.clock.mission_time())

    def _act(self, out: list, now: float) -> None:
        self.awards.note(out)
        for m in out:
            if isinstance(m, Transition):
                self.transitions.append(m)
                log.info("agent %s: %s -> %s (%s) target %s %s", self.uav, m.source, m.dest, m.event, m.target, m.note)
        self.edits.queue(self.outbox.send(out))     # what a peer waits for first: see vehicle_agent.outbox

    def _publish_state(self, now: float) -> None:
        s, v = self.view.schedule, self.view
        ends = predict.forecast(self.p, s, self.motion.progress(now))
        cur = s.at_seq(v.seq)
        slack = min((s.visit(t).meta.deadline - e for t, e, _ in ends), default=None)
        here = self.motion.position or s.start
        st = UavState(uav=self.uav, time=now, position=tuple(here), mode=self.fsm.state.value,
                      current_target=cur.target if cur else None, remaining=tuple(t for t, _, _ in ends),
                      predicted_end=ends[0][1] if ends else None, slack=slack, seq=max(v.seq, 0))
        p = self.p
        claims: Claims = self.fsm.claims(now, reach=(*map(float, here), p.cruise_speed, p.max_accel,
                                                     p.detect, p.handle, p.assess, p.handover_time))
        try:
            self.bus.publish(bus_keys.uav_state(self.mission, self.uav), st, droppable=True)
            publish(self.bus, claims, self.mission)
        except Exception as e:
            log.debug("agent %s: publish failed: %s", self.uav, e)


def start_agent(profile: predict.UavProfile, mavlink_address: str, bus: Bus, **kw) -> VehicleAgent:
    """Start one agent on its own thread (for the fleet runtime); `agent.stop()` ends it.
    Agents may share one Bus (one Zenoh session): each hears its own messages back and ignores them."""
    return VehicleAgent(profile, mavlink_address, bus, **kw).start()
