"""Vehicle agents over real Zenoh sessions and the emulator (accelerated clock): collaboration saves a
deadline that a disturbance makes impossible for its UAV alone, also with 20% of bus messages lost.

The test plays the ground station itself (plan -> missions with slack -> upload over MAVLink -> arm
and start), so it needs nothing of the fleet runtime.
"""
from __future__ import annotations

import threading
import time

import pytest

from emulator import Box, Disturbance, Emulator, EmulatorConfig, RealClock, VehicleSpec
from groundstation import scenario as sc
from groundstation.fleet.prepare import autopilots_of, fleet_missions
from groundstation.planner import build
from groundstation.planner.evaluator import evaluate
from swarmlink.bus import keys as bus_keys
from swarmlink.bus import Bus, Loss
from swarmlink.bus.config import BusConfig, open_hub
from swarmlink.collab.messages import HelpAck, HelpRequest, TargetDone, Transition
from swarmlink.mavlink.gcs import Gcs
from swarmlink.mavlink.items import mavlink as M
from vehicle_agent.agent import VehicleAgent
from vehicle_agent.pool import AgentPool
from swarmlink.collab.config import Config
from vehicle_agent.predict import UavProfile
from scenario_files import toml

# UAV 1 does targets 1 then 2; held 50 s at target 1, it cannot make target 2's deadline alone.
# UAV 2 finishes target 3 early and has the slack to fly to target 2 in time; UAV 3 is far away.
SCENARIO = toml("collab-it", end="loiter", handover_time=2.0,
                uavs={1: (0, 0, 30), 2: (150, 150, 30), 3: (400, 0, 30)},
                targets={1: ((60, 0, 30), 150.0), 2: ((60, 120, 30), 80.0), 3: ((150, 90, 30), 100.0),
                         4: ((400, 60, 30), 100.0)},
                disturbances=[{"uav": 1, "at": 12.0, "kind": "hold", "duration": 50.0}])
ROUTES = [[1, 2], [3], [4]]          # target ids per UAV, in order
SPEED = 15.0                         # sim seconds per wall second
FSM = Config()                       # defaults: ask for help once the predicted slack drops below 5 s


def start_mission(g: Gcs) -> None:
    """Stock ArduCopter (AUTO_OPTIONS 0) cannot arm in AUTO: GUIDED, arm, then AUTO, which it accepts armed
    on the ground because the mission's next navigation item is its take-off (ModeAuto::init)."""
    for cmd, params in ((M.MAV_CMD_DO_SET_MODE, (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)),
                        (M.MAV_CMD_COMPONENT_ARM_DISARM, (1,)),
                        (M.MAV_CMD_DO_SET_MODE, (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3))):
        r = g.command_long(cmd, params)
        assert r.ok, (cmd, r)


def emulator_config(s: sc.Scenario) -> EmulatorConfig:
    specs = []
    for u in s.uavs:
        t = s.type_of(u.id)
        specs.append(VehicleSpec(sysid=u.id, home=(u.start[0], u.start[1], 0.0), takeoff_alt=u.start[2],
                                 cruise_speed=t.cruise_speed, max_accel=t.max_accel, detect=t.detect,
                                 handle=t.handle, assess=t.assess, type_name=t.name))
    o = s.mission.origin
    return EmulatorConfig(vehicles=tuple(specs), origin=(o.lat, o.lon, o.alt), base_ports=(0,),
                          obstacles=tuple(Box(b.min, b.max) for b in s.obstacles),
                          disturbances=tuple(Disturbance(d.uav, d.at, d.kind, d.duration or 0.0)
                                             for d in s.disturbances))


def profile(s: sc.Scenario, uid: int) -> UavProfile:
    t, o = s.type_of(uid), s.mission.origin
    return UavProfile(uav=uid, cruise_speed=t.cruise_speed, max_accel=t.max_accel, detect=t.detect,
                      handle=t.handle, assess=t.assess, origin=(o.lat, o.lon, o.alt),
                      obstacles=tuple((b.min, b.max) for b in s.obstacles), handover_time=s.mission.handover_time,
                      mission=s.mission.name)


def fly(collab: bool, bus_loss: float = 0.0, sim_limit: float = 160.0, restart_helper: bool = False,
        pooled: bool = False, extra: str = "") -> dict:
    s = sc.loads(SCENARIO + extra)
    inst = build(s)
    idx = {t: i for i, t in enumerate(inst.target_ids)}
    plan = evaluate(inst, [[idx[t] for t in r] for r in ROUTES], solver="fixed")
    missions, _ = fleet_missions(s, plan, autopilots_of(s))        # stock ArduCopter: script-message metadata
    emu = Emulator(emulator_config(s), clock=RealClock(speed=SPEED)).start()
    hub_session, hub_cfg = open_hub()
    hub = Bus(hub_session, name="hub")
    buses, agents, gcss, pool = [], [], [], None
    done: dict[int, TargetDone] = {}
    seen = {"requests": 0, "granted": 0, "transitions": [], "done_count": {}, "helper": None, "restarted": None}
    lock = threading.Lock()

    def on_msg(key, m):
        with lock:
            if isinstance(m, TargetDone):
                done.setdefault(m.target, m)
                if not m.recovered:          # a restarted agent's re-report of work done before it started
                    seen["done_count"][m.target] = seen["done_count"].get(m.target, 0) + 1
            elif isinstance(m, HelpRequest):
                seen["requests"] += 1
            elif isinstance(m, HelpAck) and m.accepted:
                seen["granted"] += 1
                seen["helper"] = seen["helper"] or m.helper
            elif isinstance(m, Transition):
                seen["transitions"].append(m)

    hub.subscribe(bus_keys.mission_all(s.mission.name), on_msg)
    try:
        for u in s.uavs:
            host, port = emu.address(u.id)
            bus = Bus.open(BusConfig.client(hub_cfg.endpoint), loss=Loss(incoming=bus_loss, seed=u.id), name=f"a{u.id}")
            buses.append(bus)
            a = VehicleAgent(profile(s, u.id), f"udpout:{host}:{port}", bus, collab=collab, config=FSM)
            agents.append(a if pooled else a.start())
        pool = AgentPool(agents).start() if pooled else None
        for u in s.uavs:                                 # the ground station's part
            host, port = emu.address(u.id)
            g = Gcs(f"udpout:{host}:{port}", target=(u.id, 1))
            gcss.append(g)
            g.connect(timeout=10)
            assert g.upload(missions[u.id]).ok
        for g in gcss:
            start_mission(g)
        t_end = time.monotonic() + sim_limit / SPEED + 30
        while time.monotonic() < t_end and len(done) < len(s.targets):
            time.sleep(0.05)
            h = seen["helper"]
            if restart_helper and h is not None and seen["restarted"] is None:
                # the helper's agent dies right after taking the work over; a new one reads the
                # mission (with the work and its epoch) back from the autopilot and carries on
                seen["restarted"] = h
                k = next(i for i, a in enumerate(agents) if a.uav == h)
                agents[k].stop()
                host, port = emu.address(h)
                agents[k] = VehicleAgent(profile(s, h), f"udpout:{host}:{port}", buses[k], collab=collab,
                                         config=FSM).start()
            if emu.error is not None:
                raise emu.error
        errors = sum(a.errors for a in agents)
        debug = {a.uav: dict(start=a.clock.mission_start, state=a.fsm and a.fsm.state.value, seq=a.view.seq,
                             hold=a.view.hold_since, edits=len(a.edits.pending),
                             op=a.edits.op.kind if a.edits.op else "", saw=a.clock.saw_takeoff, errors=a.errors,
                             bus=a.bus.counters) for a in agents}
    finally:
        if pool is not None:
            pool.stop()
        for a in agents:
            a.stop()
        for g in gcss:
            g.close()
        for b in buses:
            b.close()
        hub.close()
        emu.stop()
    holder = {t: m.uav for t, m in done.items()}
    return {"done": dict(done), "holder": holder, "late": sorted(t for t, m in done.items() if m.late),
            "errors": errors, "debug": debug, **seen}


@pytest.fixture(scope="module")
def runs():
    return {}


def test_collaboration_keeps_every_deadline(runs):
    r = fly(collab=True)
    assert sorted(r["done"]) == [1, 2, 3, 4], r
    assert r["late"] == [], r
    assert r["holder"][2] != 1 and r["granted"] >= 1            # target 2 was handed over
    assert r["done"][2].time > 40.0                             # and really flown: >= 13 s flight + 10 s work after ~20
    assert r["errors"] == 0


def test_without_collaboration_a_target_is_late(runs):
    r = fly(collab=False, pooled=True)          # and the agents stepped by one AgentPool thread
    assert sorted(r["done"]) == [1, 2, 3, 4], r
    assert 2 in r["late"] and r["requests"] == 0


def test_collaboration_with_20_percent_bus_loss(runs):
    # Who flies target 2 in the end is not the point here: with offers lost, and a slow machine's
    # delays worth seconds of mission at x15, UAV 1 may hand it over and get it back (seen: UAV 3,
    # awarded 3 s after it quoted a finish at 68.7, predicted 83.7 once it had inserted it), then fly
    # it itself, before target 1, and still in time. The point: every deadline kept, by way of a
    # handover, where without collaboration target 2 is late.
    r = fly(collab=True, bus_loss=0.2)
    assert sorted(r["done"]) == [1, 2, 3, 4], r
    assert r["late"] == [], r
    handed = [m for m in r["transitions"] if m.uav == 1 and m.event == "handed_over" and m.target == 2]
    assert r["granted"] >= 1 and handed, r
    assert r["done"][2].time > 40.0                             # flown after UAV 1's hold (from about 12 s)


def test_helper_agent_restart_after_handover(runs):
    r = fly(collab=True, restart_helper=True)
    assert r["restarted"] is not None
    assert sorted(r["done"]) == [1, 2, 3, 4], r
    assert r["done_count"][2] == 1                               # done once, by the helper
    assert r["holder"][2] == r["restarted"] and r["done"][2].epoch >= 1
    assert r["late"] == [], r


def test_helper_vehicle_failing_after_handover_does_not_lose_the_target(runs):
    # UAV 2's autopilot dies (emulator "failure", from its arming) after it took target 2 over: its
    # agent goes silent, UAV 1 takes target 2 back after peer_dead_after and it is still done, once.
    r = fly(collab=True, sim_limit=200.0, extra='''
[[disturbance]]
uav = 2
at = 52.0
kind = "failure"
''')
    assert r["helper"] == 2
    assert 2 in r["done"] and r["done_count"][2] == 1, r
    assert r["holder"][2] != 2
    assert any(t.event == "reclaim" and t.target == 2 for t in r["transitions"]), r["transitions"]
