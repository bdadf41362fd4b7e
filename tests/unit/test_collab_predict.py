"""vehicle_agent.predict: flight-model forecasts, the slack check behind an offer, mission edits."""
from __future__ import annotations

import pytest

from swarmlink.collab_messages import HelpRequest
from swarmlink.flightmodel import leg_time
from swarmlink.slackmeta import ALL_ACTIVITIES, ASSESS, DETECT, HANDLE, MissionSchedule, MissionVisit, TargetMeta, decode, encode
from vehicle_agent.predict import (Progress, UavProfile, best_insertion, coming, forecast, insert_visit, quote,
                                   remove_visit)

ORIGIN = (47.397742, 8.545594, 488.0)
P = UavProfile(uav=1, cruise_speed=10.0, max_accel=2.5, detect=3.0, handle=4.0, assess=3.0, origin=ORIGIN)
LEG60, LEG120 = leg_time(60, 10, 2.5), leg_time(120, 10, 2.5)


def sched(*targets):
    visits = []
    for tid, pos, deadline in targets:
        meta = TargetMeta(target=tid, deadline=deadline, slack=0, latest_start=0, start=0, arrival=0)
        visits.append(MissionVisit(meta=meta, position=pos, hold=10.0, path=(pos,)))
    s = MissionSchedule(start=(0.0, 0.0, 30.0), visits=tuple(visits))
    return decode(encode(s, ORIGIN), ORIGIN)            # with real seq numbers


S = sched((1, (60.0, 0.0, 30.0), 100.0), (2, (60.0, 120.0, 30.0), 200.0))


def test_forecast_from_the_start():
    ends = forecast(P, S, Progress(now=0.0, position=(0.0, 0.0, 30.0), seq=2))
    assert [t for t, _, _ in ends] == [1, 2]
    assert ends[0][1] == pytest.approx(LEG60 + 10, abs=0.05)
    assert ends[1][1] == pytest.approx(LEG60 + 10 + LEG120 + 10, abs=0.05)


def test_forecast_while_holding_knows_what_is_done_and_never_ends_in_the_past():
    v1 = S.visit(1)
    pr = Progress(now=25.0, position=v1.position, seq=v1.waypoint_seq, hold_since=20.0)
    (t, end, done), _ = forecast(P, S, pr)
    assert (t, end, done) == (1, 30.0, DETECT)                 # 5 s into the hold: detect (3 s) done
    pr = Progress(now=50.0, position=v1.position, seq=v1.waypoint_seq, hold_since=20.0)
    assert forecast(P, S, pr)[0][1] == 70.0                    # held 20 s beyond plan: 20 s more expected
    pr = Progress(now=50.0, position=v1.position, seq=v1.waypoint_seq, hold_since=20.0, pessimism=0.0)
    assert forecast(P, S, pr)[0][1] == 50.0                    # optimistic: it may leave any moment


def test_forecast_counts_a_stall_in_flight():
    base = forecast(P, S, Progress(now=10.0, position=(0.0, 0.0, 30.0), seq=2))
    stuck = forecast(P, S, Progress(now=10.0, position=(0.0, 0.0, 30.0), seq=2, stall=8.0))
    assert [b - a for (_, a, _), (_, b, _) in zip(base, stuck)] == pytest.approx([8.0, 8.0])


def test_done_mask_of_partial_visits():
    assert P.done_mask(HANDLE | ASSESS, 4.0) == HANDLE
    assert P.done_mask(ALL_ACTIVITIES, 100.0) == ALL_ACTIVITIES
    assert P.work(HANDLE | ASSESS) == 7.0


def test_insertion_respects_own_deadlines_and_margin():
    pr = Progress(now=0.0, position=(0.0, 0.0, 30.0), seq=2)
    ins = best_insertion(P, S, pr, (0.0, 60.0, 30.0), ALL_ACTIVITIES, 500.0)
    assert ins is not None and ins.detour > 0
    tight = sched((1, (60.0, 0.0, 30.0), LEG60 + 10.5))
    assert best_insertion(P, tight, pr, (0.0, 60.0, 30.0), ALL_ACTIVITIES, 500.0).index == 1   # only after it
    assert best_insertion(P, S, pr, (0.0, 60.0, 30.0), ALL_ACTIVITIES, 500.0, margin=-1000.0) is None
    assert best_insertion(P, S, pr, (0.0, 600.0, 30.0), ALL_ACTIVITIES, 20.0) is None     # cannot make it
    req = HelpRequest("r", 9, 7, ALL_ACTIVITIES, (0.0, 60.0, 30.0), 500.0, 0)
    finish, detour = quote(P, S, pr, req)
    assert finish == pytest.approx(ins.finish) and detour >= 0


def test_insert_and_remove_keep_a_valid_mission():
    pr = Progress(now=0.0, position=(0.0, 0.0, 30.0), seq=2)
    meta = TargetMeta(target=7, deadline=500.0, slack=0, latest_start=500, start=0, arrival=0, version=3)
    s2, now_target = insert_visit(P, S, pr, meta, (0.0, 60.0, 30.0))
    s2 = decode(encode(s2, ORIGIN), ORIGIN)
    assert sorted(v.target for v in s2.visits) == [1, 2, 7] and s2.visit(7).meta.version == 3
    assert s2.visit(7).hold == 10.0 and now_target in (1, 7)
    m7 = s2.visit(7).meta
    assert m7.latest_start == pytest.approx(490.0) and 0 < m7.start < 490 and m7.slack > 0
    s3 = decode(encode(remove_visit(P, s2, pr, 1), ORIGIN), ORIGIN)
    assert [v.target for v in s3.visits] == [v.target for v in s2.visits if v.target != 1]
    assert coming(s3, 0) == list(s3.visits)
