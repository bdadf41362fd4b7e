"""The run loop is served while a whole re-plan runs (issue 18): a whole re-plan is asked mid-mission and
held open in its worker process until the test has seen the loop keep publishing the status, the
mission clock advancing and no vehicle declared lost; then it ends and its answer is taken up.
Whole run on the emulator at x20 with real agents, Zenoh and MCAP."""
from __future__ import annotations

from gated_replan import GATE_ENV, warmed
from groundstation import scenario as sc
from groundstation.fleet.messages import FleetStatus, status_key
from groundstation.fleet.run import RunInfo, RunOptions, fly
from scenario_files import toml
from swarmlink.bus import Bus
from swarmlink.bus.config import BusConfig

SCENARIO = toml("stall-it", uavs={1: (0, 0, 30), 2: (300, 0, 30), 3: (0, 300, 30)},
                targets={1: ((40, 0, 30), 200.0), 2: ((80, 20, 30), 220.0), 3: ((300, 60, 30), 200.0),
                         4: ((0, 360, 30), 200.0), 5: ((250, 250, 30), 240.0)})
WHILE_BUSY = 6           # status publications the test waits for while the re-plan runs (1.5 wall s)


def test_status_and_links_are_served_while_a_whole_replan_runs(tmp_path, monkeypatch):
    gate = tmp_path / "gate"
    monkeypatch.setenv(GATE_ENV, str(gate))
    s = sc.loads(SCENARIO, "stall.toml")
    info = RunInfo()
    seen = {"asked": False, "busy": 0, "heard_busy": 0, "t_busy": [], "lost_busy": 0, "bus": None, "sub": None}

    def on_fleet(f):
        f.placer.use(warmed(s, info.plan))     # its worker up before the run connects
        bus = Bus.open(BusConfig.client(info.endpoint), name="status-watch")
        seen["bus"] = bus
        seen["sub"] = bus.subscribe(status_key(s.mission.name), on_bus, types=(FleetStatus,))

    def on_bus(key, m):
        if seen["busy"] and not gate.exists():
            seen["heard_busy"] += 1          # `swarm status` gets its answer from these

    def on_status(f):                        # called from the run loop, between its turns
        p = f.placer
        if not seen["asked"] and f.state == "flying" and f.mission_time() > 2.0 and p.flying():
            p.ask_whole()
            seen["asked"] = True
        if p.replanner.busy and not gate.exists():
            seen["busy"] += 1
            seen["t_busy"].append(f.mission_time())
            seen["lost_busy"] += sum(1 for v in f.vehicles.values() if v.lost)
            if seen["busy"] >= WHILE_BUSY:
                gate.touch()                 # the re-plan may end now

    try:
        r = fly(s, RunOptions(speed=20, record=str(tmp_path / "stall.mcap"), live_file=False, plan_iterations=3000),
                info=info, on_fleet=on_fleet, on_status=on_status)
    finally:
        if seen["sub"] is not None:
            seen["sub"].close()
        if seen["bus"] is not None:
            seen["bus"].close()
    p = info.fleet.placer
    assert seen["asked"] and p.whole_replans["asked"] == 1
    assert seen["busy"] >= WHILE_BUSY, (seen, p.whole_replans)   # the loop went on publishing the status ...
    assert seen["heard_busy"] >= 1, seen               # ... which reached a status client on the bus
    assert seen["t_busy"][-1] > seen["t_busy"][0]      # the mission clock went on (links served)
    assert seen["lost_busy"] == 0
    wr = p.whole_replans
    assert p.replanner.dropped == 0 and wr["failed"] == 0
    assert wr["applied"] + wr["stale"] + wr["not_better"] == 1, wr     # its answer was taken up
    assert r["targets_completed"] == 5 and r["late_targets"] == 0, r
    assert not any(v.lost for v in info.fleet.vehicles.values())
