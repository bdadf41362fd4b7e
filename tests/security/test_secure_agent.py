"""A whole secure deployment in miniature: a signed emulated vehicle, a secure Zenoh router, and the agent
CLI joining both (`--signing-key`, `--zenoh-secure`): its state reaches an observer under its own UAV key."""
import queue
import subprocess
import sys

from emulator import Emulator, EmulatorConfig, RealClock, VehicleSpec
from groundstation import planner, scenario as sc
from groundstation.fleet.prepare import autopilots_of, fleet_missions
from groundstation.missionplan import plan_message
from swarmlink.mavlink.gcs import Gcs
from swarmlink.bus import keys as bus_keys
from swarmlink.bus import Bus
from secure_router import open_free_router
from swarmlink.bus.messages import GcsPlan, UavState
from swarmlink.bus.secure import generate, open_client
from swarmlink.mavlink.signing import new_key, write_key



def test_agent_on_signed_mavlink_and_secure_bus(tmp_path):
    key = new_key()
    write_key(tmp_path / "swarm.key", key)
    d = generate(tmp_path / "pki", uavs=[1])
    router, ep = open_free_router(d)
    emu = Emulator(EmulatorConfig(vehicles=(VehicleSpec(sysid=1),), origin=(47.397742, 8.545594, 488.0),
                                  base_ports=(0,), signing_key=key),
                   clock=RealClock(1.0)).start()
    observer = Bus(open_client(d, "observer", ep), name="observer")
    q, _ = observer.inbox(bus_keys.uav_state("demo", 1), (UavState,))
    host, port = emu.address(1)
    scenario = sc.load("missions/demo.toml")
    plan = planner.plan(scenario, solver="list")
    items = fleet_missions(scenario, plan, autopilots_of(scenario))[0][1]     # what stock ArduCopter stores
    with Gcs(f"udpout:{host}:{port}", signing_key=key) as g:        # the signed ground station uploads
        g.connect(10)
        assert g.upload(items).ok
    cmd = [sys.executable, "-m", "vehicle_agent", "--uav", "1", "--mavlink", f"udpout:{host}:{port}",
           "--zenoh-connect", ep, "--zenoh-secure", str(d.root), "--scenario", "missions/demo.toml",
           "--signing-key", str(tmp_path / "swarm.key")]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    gcs = Bus(open_client(d, "gcs", ep), name="gcs")
    try:
        msg = GcsPlan(plan=plan_message(scenario, plan, mission_start=emu.sim_time), time=0.0)
        st = None
        for _ in range(60):                       # the plan (with the mission start) until the agent is up
            gcs.publish(bus_keys.gcs("demo", "plan"), msg)
            try:
                _, st = q.get(timeout=0.5)
                break
            except queue.Empty:
                continue
        assert st is not None and st.uav == 1
        assert emu.state(1)["signing"]["accepted"] > 0 and emu.state(1)["signing"]["rejected"] == 0
        bad = subprocess.run([*cmd[:4], "2", *cmd[5:]], capture_output=True, text=True, timeout=60)
        assert bad.returncode == 2 and "no identity 'uav-2'" in bad.stderr
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        gcs.close()
        observer.close()
        emu.stop()
        router.close()
