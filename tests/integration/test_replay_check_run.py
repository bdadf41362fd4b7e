"""`swarm replay --check` on a real `swarm run` (emulator, agents, Zenoh hub, recorder) with a
collaboration: the agents' recorded FSM inputs re-run to the same decisions, and an offer altered
in a copy of the recording shows up as a difference."""
import json
import os
import subprocess
import sys

from groundstation.replay_check import check
from test_replay_check import copy_altered

# UAV 1 is held 40 s on its way to target 1: it asks for help with target 2, UAV 2 has the slack.
SCENARIO = """
[mission]
name = "check-it"
origin = { lat = 47.397742, lon = 8.545594, alt = 488.0 }
end = "loiter"
handover_time = 2.0

[[uav_type]]
name = "quad"
cruise_speed = 10.0
max_accel = 2.5
detect = 3.0
handle = 4.0
assess = 3.0

[[uav]]
id = 1
type = "quad"
start = [0.0, 0.0, 30.0]

[[uav]]
id = 2
type = "quad"
start = [0.0, 100.0, 30.0]

[[target]]
id = 1
position = [60.0, 0.0, 30.0]
deadline = 60.0

[[target]]
id = 2
position = [120.0, 0.0, 30.0]
deadline = 70.0

[[target]]
id = 3
position = [60.0, 100.0, 30.0]
deadline = 60.0

[[disturbance]]
uav = 1
at = 3.0
kind = "hold"
duration = 40.0
"""


def no_offers(topic: str, data: bytes) -> bytes:
    """UAV 1's recorded inputs: every offer it got finishes too late to be real help."""
    if not topic.endswith("/uav/1/fsm"):
        return data
    d = json.loads(data)
    for e in d["entries"]:
        if e.get("kind") == "bus" and e["msg"].get("type") == "help_offer":
            e["msg"]["finish"] = 1e6
    return json.dumps(d, separators=(",", ":")).encode()


def test_check_of_a_real_run_agrees_and_sees_an_altered_offer(tmp_path):
    scenario, mcap = tmp_path / "check-it.toml", str(tmp_path / "run.mcap")
    scenario.write_text(SCENARIO)
    r = subprocess.run([sys.executable, "-m", "groundstation", "run", str(scenario), "--json", "--speed", "8",
                        "--record", mcap], capture_output=True, text=True, timeout=180, cwd=str(tmp_path),
                       env={**os.environ, "PYTHONPATH": os.path.dirname(os.path.dirname(os.path.dirname(__file__)))})
    assert r.returncode == 0, r.stderr[-2000:]
    ran = json.loads(r.stdout.strip().splitlines()[-1])
    assert ran["collaborations_granted"] >= 1, ran
    res = check(mcap)
    assert res.agents == 2 and res.recorded >= 5 and res.recorded == res.replayed, res.report()
    assert res.differences == [] and res.notes == [], res.report()
    bad = str(tmp_path / "altered.mcap")
    assert copy_altered(mcap, bad, no_offers) >= 1
    res = check(bad)
    ours = [(a, b) for u, a, b in res.differences if u == 1]
    assert any(a is not None and a.event == "award" for a, _ in ours), res.report()
