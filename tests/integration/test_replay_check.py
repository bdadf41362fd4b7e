"""`swarm replay --check` on a recording of real CollabFSMs talking through recorded bus messages."""
from groundstation.cli import main
from groundstation.replay_check import check
from swarmlink import bus_keys, bus_messages
from swarmlink.collab_messages import HelpOffer, Transition, topic
from swarmlink.recorder import Recorder
from swarmlink.slackmeta import ALL_ACTIVITIES
from vehicle_agent.collab_fsm import CollabFSM, Config, Forecast, InsertWork, Owned, Quote, WorkFinished, WorkInserted

SCENARIO = """
[mission]
name = "chk"
origin = { lat = 47.397742, lon = 8.545594, alt = 488.0 }

[[uav_type]]
name = "q"
cruise_speed = 10.0
max_accel = 2.5
detect = 3.0
handle = 4.0
assess = 3.0

[[uav]]
id = 1
type = "q"
start = [0.0, 0.0, 30.0]

[[uav]]
id = 2
type = "q"
start = [100.0, 0.0, 30.0]

[[uav]]
id = 3
type = "q"
start = [200.0, 0.0, 30.0]

[[target]]
id = 1
position = [50.0, 50.0, 30.0]
deadline = 200.0

[[target]]
id = 2
position = [60.0, 120.0, 30.0]
deadline = 80.0
"""
T0 = 1_765_000_000_000_000_000


def record_round(path: str, drop_offer_from: int | None = None) -> None:
    """Three FSMs over an in-memory 'bus' (every message delivered to every FSM, and recorded)."""
    rec = Recorder(path, threaded=False)
    rec.write_run_info(scenario="chk", vehicles=3, targets=2, scenario_toml=SCENARIO, extra={"collab": True})
    quotes = {2: Quote(finish=60.0, detour=5.0), 3: Quote(finish=70.0, detour=9.0)}
    fsms = {1: CollabFSM(1, [Owned(1, 1, (50.0, 50.0, 30.0), 200.0), Owned(2, 1, (60.0, 120.0, 30.0), 80.0)],
                         lambda r, now: None, Config(), boot="b1")}
    for u in (2, 3):
        fsms[u] = CollabFSM(u, [], lambda r, now, u=u: quotes[u], Config(), boot=f"b{u}")
    queue: list = []

    def publish(out: list, now: float, u: int) -> None:
        for a in out:
            if isinstance(a, InsertWork):
                if a.reason == "award":       # the helper's mission upload takes 0.5 s
                    queue.append(("local", (u, a.req_id), now + 0.5))
                continue
            try:
                key = topic(a, "chk")
            except TypeError:
                continue
            if not (isinstance(a, HelpOffer) and a.helper == drop_offer_from):
                rec.zenoh(key, bus_messages.encode(a), time_ns=T0 + int(now * 1e9))
            if not isinstance(a, Transition):
                queue.append(("bus", a, now + 0.01))

    def claims(now):
        for u, f in fsms.items():
            c = f.claims(now)
            rec.zenoh(topic(c, "chk"), bus_messages.encode(c), time_ns=T0 + int(now * 1e9))
            queue.append(("bus", c, now + 0.01))

    now = 0.0
    claims(now)
    publish(fsms[1].handle(Forecast(((2, 95.0, 0),)), 10.0), 10.0, 1)
    t = 10.0
    while t < 30.0:
        t = round(t + 0.05, 2)
        due = [q for q in queue if q[2] <= t]
        for q in due:
            queue.remove(q)
            if q[0] == "local":
                helper, req = q[1]
                publish(fsms[helper].handle(WorkInserted(req, True), t), t, helper)
            else:
                for u, f in fsms.items():
                    publish(f.handle(q[1], t), t, u)
        for u, f in fsms.items():
            publish(f.poll(t), t, u)
        if abs(t - 20.0) < 1e-9:
            claims(t)
        if abs(t - 25.0) < 1e-9:
            publish(fsms[2].handle(WorkFinished(2), t), t, 2)
    rec.close()


def test_check_agrees_with_a_faithful_recording(tmp_path):
    path = str(tmp_path / "ok.mcap")
    record_round(path)
    r = check(path)
    assert r.agents == 3 and r.recorded >= 6 and r.recorded == r.replayed
    assert r.differences == [], r.report()
    assert main(["replay", path, "--check"]) == 0


def test_check_reports_a_decision_that_differs(tmp_path, capsys):
    # the best offer (UAV 2's) is missing from the recording, yet UAV 1 awarded UAV 2: re-run awards UAV 3
    path = str(tmp_path / "bad.mcap")
    record_round(path, drop_offer_from=2)
    r = check(path)
    assert any(u == 1 for u, _, _ in r.differences), r.report()
    assert main(["replay", path, "--check"]) == 4
    out = capsys.readouterr().out
    assert "differ" in out and "UAV 1: recorded" in out
