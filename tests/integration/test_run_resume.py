"""Kill-and-resume: `swarm run --connect` flies a `swarm emulate` swarm with a `swarm agent` beside each
vehicle on a `swarm router` bus (all their own processes), the ground station is SIGKILLed mid-mission
(some targets done, others flying), and `swarm run --connect --resume` carries the mission to the end:
every target done exactly once, none lost, exit 0, the JSON of the whole mission. The killed run's
recording, left without its summary, still replays; the resumed one names it.

While no ground station runs, the agents hand a target over: UAV 1 (a PX4: its slack metadata travels
in a sidecar beside the mission) is held, cannot make target 5's deadline, and gives it to UAV 2 (an
ArduCopter: the metadata in its mission). UAV 1's new mission's sidecar is then only with its agent,
which answers the resumed ground station's plan with it; the resumed run counts target 5 once, done by
the helper, and exits 0 (every target on time)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

from groundstation import replay
from groundstation.cli import main
from swarmlink.bus import Bus
from swarmlink.bus import keys as bus_keys
from swarmlink.bus.config import BusConfig, free_port
from swarmlink.collab.messages import HelpAck, TargetDone

from live_run import wait
from scenario_files import toml

ROOT = Path(__file__).resolve().parents[2]
SWARM = [sys.executable, "-m", "groundstation"]
SPEED = 10.0
# two rows of five targets 50 m apart, one row per UAV: a target done every 19 mission s on each; the
# kill after the first two are done, the resume after a handover and one more target done with no ground
# station. UAV 1 is held 60 s from 35 s: target 5 (due at 130 s, planned at ~86 s) would be late on it,
# UAV 2 ends its row at ~86 s 60 m away from it
TARGETS = {k + 1: ((50.0 * (k % 5 + 1), 0.0 if k < 5 else 60.0, 20.0), 130.0 if k == 4 else 400.0) for k in range(10)}
HELD = {"uav": 1, "at": 35.0, "kind": "hold", "duration": 60.0}


def scenario_text() -> str:
    """UAV 1 a PX4 quad, UAV 2 an ArduCopter one (the default)."""
    text = toml("resume-it", uavs={1: (0, 0, 20), 2: (0, 60, 20)}, targets=TARGETS, disturbances=[HELD])
    head, sep, rest = text.partition("[[uav]]")
    px4 = head[head.index("[[uav_type]]"):].replace('name = "quad"', 'name = "px4quad"\nautopilot = "px4"', 1)
    return head + px4.rstrip() + "\n\n" + sep + rest.replace('type = "quad"', 'type = "px4quad"', 1)


def _stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _states(runtime: Path) -> list[dict]:
    out = []
    for f in runtime.glob("state-*.json"):
        try:
            out.append(json.loads(f.read_text()))
        except (OSError, ValueError):
            pass                                 # never half-written (os.replace), but it may vanish
    return out


def test_ground_station_killed_and_resumed(tmp_path, monkeypatch, capsys):
    runtime = tmp_path / "runtime"
    monkeypatch.setenv("SWARM_RUNTIME_DIR", str(runtime))
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": os.pathsep.join(sys.path)}
    path = tmp_path / "resume.toml"
    path.write_text(scenario_text())
    ep = f"tcp/127.0.0.1:{free_port()}"
    procs: list[subprocess.Popen] = []
    bus = None
    try:
        router = subprocess.Popen(SWARM + ["router", "--zenoh-listen", ep, "--json", "-q"], stdout=subprocess.PIPE,
                                  text=True, env=env)
        procs.append(router)
        emu = subprocess.Popen(SWARM + ["emulate", "--scenario", str(path), "--base-port", "0", "--speed", str(SPEED),
                                        "--json", "-q"], stdout=subprocess.PIPE, text=True, env=env)
        procs.append(emu)
        assert json.loads(router.stdout.readline())["endpoint"] == ep
        bus = Bus.open(BusConfig.client(ep), name="test")               # what the agents report done, all along
        reported: set[tuple[int, int]] = set()
        handed: list[HelpAck] = []

        def heard(_k, m):
            if isinstance(m, TargetDone):
                reported.add((m.uav, m.target))
            elif isinstance(m, HelpAck) and m.accepted:
                handed.append(m)
        bus.subscribe(bus_keys.mission_all("resume-it"), heard)
        vehicles = json.loads(emu.stdout.readline())["vehicles"]
        addrs = {v["sysid"]: v["address"] for v in vehicles}
        for u, a in addrs.items():
            procs.append(subprocess.Popen(SWARM + ["agent", "--uav", str(u), "--mavlink", a, "--zenoh-connect", ep,
                                                   "--scenario", str(path), "-q"], env=env))
        connect = ["--connect", *(f"{u}={a}" for u, a in sorted(addrs.items())), "--zenoh-connect", ep]
        first = tmp_path / "first.mcap"
        gs = subprocess.Popen(SWARM + ["run", str(path), "--json", "-q", "--speed", str(SPEED), "--plan-iterations",
                                       "2000", "--record", str(first), *connect],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        procs.append(gs)
        wait(lambda: gs.poll() is not None or any(len(d["done"]) >= 2 for d in _states(runtime)), 90)
        assert gs.poll() is None, gs.communicate()[1]
        gs.send_signal(signal.SIGKILL)
        gs.wait(timeout=20)
        (before,) = _states(runtime)
        done_before = {f["target"] for f in before["done"]}
        assert 2 <= len(done_before) < len(TARGETS), done_before
        wait(lambda: {t for _u, t in reported} - done_before, 60)        # one more, with no ground station
        wait(lambda: handed, 60)                                         # ... and the handover
        assert [(a.requester, a.helper, a.target) for a in handed][:1] == [(1, 2, 5)], handed
        assert 5 not in done_before
        done_unattended = {t for _u, t in reported} - done_before

        killed = replay.load(str(first))          # no summary, no footer: still a recording
        assert not killed.recording.complete and killed.tally.scenario == "resume-it"
        assert main(["replay", str(first), "--json"]) == 1       # truncated: summarised as far as it goes
        got = capsys.readouterr()
        assert json.loads(got.out)["targets"] == len(TARGETS) and "writer was killed" in got.err

        second = tmp_path / "second.mcap"
        rc = main(["run", str(path), "--resume", "--json", "-q", "--record", str(second), "--connect-timeout", "30"])
        wait(lambda: len(reported) >= len(TARGETS), 10)                  # the last report may trail the run
    finally:
        for p in reversed(procs):
            _stop(p)
        if bus is not None:
            bus.close()
    out = capsys.readouterr().out
    r = json.loads(out)
    assert rc == 0, out
    assert r["targets_completed"] == len(TARGETS) and r["late_targets"] == 0 and r["targets"] == len(TARGETS), r
    assert not list(runtime.glob("state-*.json"))            # finished: nothing left to resume
    after = replay.load(str(second))
    assert after.recording.complete and after.recording.run_info()["resumes"] == str(first)
    assert set(after.tally.done) == set(TARGETS)              # the whole mission, the targets before the kill too
    flown_after = {t for t, e in after.tally.done.items() if e["time"] > after.tally.done[min(done_unattended)]["time"]}
    assert flown_after, "the resumed run saw no target done"   # the rest was flown with it attached
    # each target worked exactly once, as the vehicles' agents saw it: by one UAV, none left out
    by_target: dict[int, set[int]] = {}
    for u, t in reported:
        by_target.setdefault(t, set()).add(u)
    assert {t: len(us) for t, us in by_target.items()} == {t: 1 for t in TARGETS}, by_target
    assert {t: e["uav"] for t, e in after.tally.done.items()} == {t: min(us) for t, us in by_target.items()}
    assert by_target[5] == {2} and after.tally.done[5]["uav"] == 2       # the handover made in the gap
