"""The collaboration FSM as a requester, message by message with fake time: the table itself, at-risk
requests, awards, refusals, timeouts and policies."""
from __future__ import annotations

import pytest

from collab_fsm_kit import POS, at_risk, one, requester, to_awarding
from swarmlink.collab.messages import (HelpAck, HelpAward, HelpDecline, HelpOffer, HelpRequest,
                                       TargetDone, TargetSkipped, Transition)
from swarmlink.mavlink.slackmeta import ALL_ACTIVITIES, ASSESS, DETECT, HANDLE
from swarmlink.collab.table import CollabProtocolError, State, TIMERS, TRANSITIONS
from swarmlink.collab.values import Forecast, InsertWork, RemoveWork, WorkFinished, WorkInserted


def test_table_rows_name_real_handlers():
    from operator import attrgetter
    fsm = requester()
    for row in list(TRANSITIONS.values()) + list(TIMERS.values()):
        assert callable(attrgetter(row.action)(fsm))


def test_event_not_allowed_raises():
    fsm = requester()
    with pytest.raises(CollabProtocolError, match="WorkInserted not allowed in state normal"):
        fsm.handle(WorkInserted("x", True), 0.0)
    with pytest.raises(CollabProtocolError):
        fsm.handle(object(), 0.0)


def test_on_time_forecast_stays_normal():
    fsm = requester()
    assert fsm.handle(Forecast(((7, 94.0, 0),)), 1.0) == []         # within the default 5 s margin
    assert fsm.state is State.NORMAL


def test_no_collab_never_requests():
    fsm = requester(collaborate=False)
    assert at_risk(fsm) == [] and fsm.state is State.NORMAL


def test_at_risk_requests_remaining_activities():
    fsm = requester()
    out = fsm.handle(Forecast(((7, 130.0, DETECT),)), 10.0)
    req = one(out, HelpRequest)
    assert (req.target, req.activities, req.deadline, req.epoch, req.round) == (7, HANDLE | ASSESS, 100.0, 0, 1)
    assert one(out, Transition).dest == "requesting" and fsm.state is State.REQUESTING
    assert fsm.poll(10.5) == []                                  # window still open


def test_best_offer_awarded_at_next_epoch_and_resent_until_acked():
    fsm = requester()
    req, award = to_awarding(fsm, helpers=(3, 2))
    assert award.helper == 3 and award.epoch == 1 and fsm.state is State.AWARDING   # earliest finish wins
    assert fsm.poll(11.1) == []
    assert one(fsm.poll(11.25), HelpAward).req_id == req.req_id                     # resent
    out = fsm.handle(HelpAck(req.req_id, 3, 1, 7, 1, True), 11.3)
    assert one(out, RemoveWork) == RemoveWork(7, ALL_ACTIVITIES, "handed_over")
    assert fsm.state is State.NORMAL and 7 not in fsm.owned and fsm.granted == 1
    assert fsm.handle(HelpAck(req.req_id, 3, 1, 7, 1, True), 11.4) == []             # duplicate ack
    assert fsm.poll(11.5) == []                                                      # no more resends


def test_ack_from_wrong_helper_or_request_is_ignored():
    fsm = requester()
    req, award = to_awarding(fsm)
    fsm.handle(HelpAck(req.req_id, 9, 1, 7, 1, True), 11.1)
    fsm.handle(HelpAck("other", 2, 1, 7, 1, True), 11.1)
    assert fsm.state is State.AWARDING


def test_refusal_takes_target_back_above_awarded_epoch_and_retries():
    fsm = requester()
    req, award = to_awarding(fsm)
    out = fsm.handle(HelpAck(req.req_id, 2, 1, 7, 1, False), 11.1)
    assert one(out, InsertWork).epoch == 2 and one(out, InsertWork).reason == "reclaim"
    req2 = one(out, HelpRequest)
    assert req2.round == 2 and req2.req_id != req.req_id and req2.epoch == 2
    assert fsm.state is State.REQUESTING


def test_award_timeout_takes_back_then_policy_continue():
    fsm = requester(max_rounds=2)
    req, award = to_awarding(fsm)
    t = 11.0
    while fsm.state is State.AWARDING:
        t += 0.25
        out = fsm.poll(t)
    assert t == pytest.approx(16.0)                             # award_timeout 5 s
    assert one(out, InsertWork).epoch == 2 and one(out, HelpRequest).round == 2
    out = fsm.poll(t + 1.0)                                     # round 2: nobody offers
    assert one(out, Transition).event == "continue_late" and fsm.state is State.NORMAL
    assert 7 in fsm.owned and 7 in fsm.requester.late
    assert at_risk(fsm, t + 2) == []                            # no more requests for it ...
    assert one(at_risk(fsm, t + 6.1), HelpRequest).round == 1   # ... until retry_after, if still at risk
    never = requester(max_rounds=1, retry_after=0)
    at_risk(never, 0.0)
    never.poll(1.0)
    assert at_risk(never, 1000.0) == []


def test_no_offer_rounds_then_policy_skip():
    fsm = requester(policy="skip", max_rounds=3)
    at_risk(fsm, 0.0)
    out1, out2 = fsm.poll(1.0), fsm.poll(2.0)
    assert one(out1, HelpRequest).round == 2 and one(out2, HelpRequest).round == 3
    out = fsm.poll(3.0)
    assert one(out, RemoveWork).reason == "skipped" and one(out, TargetSkipped).target == 7
    assert fsm.state is State.NORMAL and 7 in fsm.closed and fsm.requests == 3


def test_stale_messages_in_every_state_are_ignored():
    fsm = requester()
    stale = [HelpOffer("zz", 2, 1, 7, 1.0, 0.0, 3.0), HelpAck("zz", 2, 1, 7, 1, True)]
    for m in stale:
        assert fsm.handle(m, 0.0) == []
    at_risk(fsm)
    assert fsm.handle(HelpOffer("zz", 2, 1, 7, 1.0, 0.0, 3.0), 10.1) == []
    assert one(fsm.handle(HelpRequest("q", 3, 9, 7, POS, 50.0, 0), 10.1), HelpDecline).reason == "busy"  # at risk
    assert fsm.handle(HelpDecline("zz", 3, 1, 7, "no_slack"), 10.2) == []       # a decline of another round


def test_finishing_the_target_ends_the_request():
    fsm = requester()
    at_risk(fsm)
    out = fsm.handle(WorkFinished(7), 12.0)
    assert one(out, TargetDone) == TargetDone(uav=1, target=7, epoch=0, late=False, time=12.0)
    assert fsm.state is State.NORMAL and fsm.poll(20.0) == [] and 7 in fsm.closed


def test_late_finish_is_reported_late():
    fsm = requester()
    assert one(fsm.handle(WorkFinished(7), 120.0), TargetDone).late is True
