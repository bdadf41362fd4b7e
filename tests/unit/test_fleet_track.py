"""groundstation.fleet.track: mission progress from MISSION_CURRENT / position / MISSION_ITEM_REACHED, message by
message, as ArduCopter and PX4 send them: REACHED of a waypoint after its hold, never of a metadata item."""
from __future__ import annotations

from groundstation.fleet.track import Tracker
from swarmlink.mavlink.slackmeta import (ARDUPILOT_SCRIPT, ASSESS, HANDLE, MissionSchedule, MissionVisit, TargetMeta,
                                        decode, encode)

ORIGIN = (47.397742, 8.545594, 488.0)


def schedule(*visits, activities=None):
    vs = []
    for k, (tid, pos, deadline) in enumerate(visits):
        meta = TargetMeta(target=tid, deadline=deadline, slack=5.0, latest_start=20.0 * k + 5, start=20.0 * k,
                          arrival=20.0 * k, activities=(activities or {}).get(tid, 7))
        vs.append(MissionVisit(meta=meta, position=pos, hold=10.0, path=(pos,)))
    items = encode(MissionSchedule(start=(0.0, 0.0, 30.0), visits=tuple(vs)), ORIGIN, ARDUPILOT_SCRIPT)
    return decode(items, ORIGIN)


def tracker(s):
    return Tracker(uav=3, schedule=s, times=(2.0, 3.0, 5.0), deadlines={1: 40.0, 2: 30.0}, owner={1: 3, 2: 1})


def kinds(events):
    return [k for k, _ in events]


def test_arrival_starts_the_hold_and_reached_waypoint_ends_it():
    s = schedule((1, (50.0, 0.0, 30.0), 40.0), (2, (50.0, 50.0, 30.0), 30.0))
    v1, v2 = s.visits
    assert v1.meta_seq == v1.waypoint_seq + 3                         # three script-message items after it
    tr = tracker(s)
    assert tr.reached(1, 1.0) == []                                   # the take-off item
    assert tr.current(v1.waypoint_seq, 2.0) == [] and tr.current_target == 1
    assert tr.arrived((30.0, 0.0, 30.0), 5.0) == []                   # on the way
    ev = tr.arrived((49.0, 0.5, 30.0), 8.0)                           # within the waypoint radius
    assert kinds(ev) == ["target_start", "activity"] and ev[1][1]["activity"] == "fly"
    assert tr.arrived((50.0, 0.0, 30.0), 8.5) == []                   # once
    ev = tr.reached(v1.waypoint_seq, 18.5)                            # the waypoint completed: the hold ended
    assert kinds(ev) == ["activity", "activity", "activity", "target_done"]
    acts = [(f["activity"], f["start"], f["end"]) for k, f in ev if k == "activity"]
    assert acts == [("detect", 8.0, 10.0), ("handle", 10.0, 13.0), ("assess", 13.0, 18.5)]
    done = ev[-1][1]
    # planned_end: the visit's planned start (0) + its hold (10), what the mission was built to fly
    assert done == {"time": 18.5, "uav": 3, "target": 1, "deadline": 40.0, "late": False, "owner": 3,
                    "planned_end": 10.0}
    assert tr.reached(v1.waypoint_seq, 19.0) == []                    # a repeat (PX4 sends ten) counts once
    ev = tr.current(v2.waypoint_seq + 4, 35.0)                        # v2's REACHED was lost: past it
    assert kinds(ev)[0] == "target_start" and ev[-1][1]["late"] is True and ev[-1][1]["owner"] == 1
    assert tr.remaining() == []


def test_arrival_at_a_path_point_over_the_target_does_not_start_it():
    s = schedule((1, (50.0, 0.0, 30.0), 40.0))
    v1 = s.visits[0]
    tr = tracker(s)
    tr.current(v1.first_seq - 1, 1.0)                                 # not the target's waypoint: nothing
    assert tr.arrived((50.0, 0.0, 30.0), 2.0) == []


def test_mission_current_past_a_visit_finishes_it():
    s = schedule((1, (50.0, 0.0, 30.0), 40.0), (2, (50.0, 50.0, 30.0), 30.0))
    v1, v2 = s.visits
    tr = tracker(s)
    assert tr.current(v1.first_seq, 3.0) == [] and tr.current_target == 1
    ev = tr.current(v2.first_seq, 20.0)
    assert [f["target"] for k, f in ev if k == "target_done"] == [1]
    assert tr.current_target == 2


def test_stale_schedule_attributes_nothing_until_refreshed():
    s = schedule((1, (50.0, 0.0, 30.0), 40.0))
    tr = tracker(s)
    tr.stale()
    assert tr.reached(s.visits[0].waypoint_seq, 10.0) == [] and tr.current(99, 10.0) == []
    tr.set_schedule(s)
    assert "target_done" in kinds(tr.current(99, 11.0))


def test_handed_over_detection_only_visit_ends_without_target_done():
    s = schedule((1, (50.0, 0.0, 30.0), 40.0), activities={1: 1})       # detect only: handle+assess given away
    tr = tracker(s)
    ev = tr.reached(s.visits[0].waypoint_seq, 12.0)
    assert "target_done" not in kinds(ev)
    assert [f["activity"] for k, f in ev if k == "activity"] == ["fly", "detect"]


def test_helper_visit_with_handle_and_assess_is_done():
    s = schedule((1, (50.0, 0.0, 30.0), 40.0), activities={1: HANDLE | ASSESS})
    ev = tracker(s).reached(s.visits[0].waypoint_seq, 12.0)
    assert kinds(ev)[-1] == "target_done"
