"""vehicle_agent.sidecars: a PX4 mission's metadata kept by the agent, found only for its own mission,
recovered from the file by a restarted agent, and sent to a ground station whose plan lacks it."""
from __future__ import annotations

from swarmlink.mavlink.autopilots import PX4Multicopter
from swarmlink.mavlink.slackmeta import PX4_SIDECAR, MissionSchedule, MissionVisit, TargetMeta, encode_with_sidecar
from vehicle_agent.sidecars import SidecarStore

ORIGIN = (47.397742, 8.545594, 488.0)


def mission(target: int):
    meta = TargetMeta(target=target, deadline=90.0, slack=4.5, latest_start=30.0, start=20.0, arrival=19.0, version=2)
    sched = MissionSchedule(start=(0.0, 0.0, 20.0), visits=(MissionVisit(meta, (30.0, 5.0 * target, 20.0), hold=7.5),))
    items, sidecar = encode_with_sidecar(sched, ORIGIN, PX4_SIDECAR, PX4Multicopter().storage)
    return PX4Multicopter().storage.expected_download(items), sidecar


def test_found_only_for_its_own_mission_and_recovered_after_a_restart(tmp_path):
    path = tmp_path / "uav3.sidecar.json"
    (items_a, car_a), (items_b, car_b) = mission(5), mission(6)
    store = SidecarStore(path)
    assert store.find(items_a) is None                       # nothing heard yet
    assert store.keep_json(car_a.to_json())
    assert store.find(items_a) == car_a and store.find(items_b) is None    # never another mission's
    store.keep(car_b)
    again = SidecarStore(path)                               # the agent restarted: the newest one is back
    assert again.find(items_b) == car_b and again.find(items_a) is None
    assert not again.keep_json('{"format": "swarm-sidecar/1", "identity": {}}')      # refused, nothing kept
    assert again.find(items_b) == car_b


def test_a_plan_without_the_sidecar_of_the_mission_flown_is_answered_with_it():
    """An agent's edit made while no ground station ran: the resumed one's plan carries the old sidecar."""
    (_, car_a), (items_b, car_b) = mission(5), mission(6)
    store = SidecarStore()
    store.keep(car_a)
    store.keep(car_b)                                        # the agent's own edit: it flies mission b
    assert store.unknown_to(car_a.to_json(), items_b) == car_b        # the plan has the old one: answered
    assert store.unknown_to(None, items_b) == car_b                   # no sidecar in the plan at all
    assert store.unknown_to("{not json", items_b) == car_b
    assert store.unknown_to(car_b.to_json(), items_b) is None         # it has it: quiet (a normal start)
    assert SidecarStore().unknown_to(None, items_b) is None           # nothing to answer with
