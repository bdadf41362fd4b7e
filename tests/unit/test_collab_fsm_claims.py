"""The collaboration FSM's claims, conflicts, watches and restarts, message by message with fake time."""
from __future__ import annotations

import pytest

from collab_fsm_kit import (POS, at_risk, award, claims_from, helper, of, offer, one, owned, request, requester,
                            to_awarding)
from swarmlink.collab.messages import (Claims, HelpAck, HelpAward, HelpDecline, HelpOffer, HelpRequest,
                                       TargetDone, Transition)
from swarmlink.mavlink.slackmeta import ALL_ACTIVITIES
from swarmlink.collab.config import Config
from swarmlink.collab.fsm import CollabFSM
from swarmlink.collab.table import State
from swarmlink.collab.values import Forecast, InsertWork, Owned, Quote, RemoveWork, WorkFinished, WorkInserted


# -- claims, conflicts, watches, restarts ---------------------------------------------------
def test_lost_ack_resolved_by_helper_claims():
    fsm = requester()
    req, aw = to_awarding(fsm)
    out = fsm.handle(Claims(2, ((7, 1),)), 11.2)
    assert one(out, RemoveWork).reason == "handed_over" and fsm.state is State.NORMAL


def test_conflict_higher_epoch_wins_then_higher_uav_id():
    a = CollabFSM(1, [owned(epoch=3)], lambda r, n: None)
    assert one(a.handle(Claims(2, ((7, 4),)), 0.0), RemoveWork).reason == "superseded" and 7 not in a.owned
    b = CollabFSM(1, [owned(epoch=3)], lambda r, n: None)
    assert b.handle(Claims(2, ((7, 2),)), 0.0) == []            # it loses, not us
    c = CollabFSM(1, [owned(epoch=3)], lambda r, n: None)
    assert of(c.handle(Claims(2, ((7, 3),)), 0.0), RemoveWork)   # tie: higher uav id keeps it
    d = CollabFSM(3, [owned(epoch=3)], lambda r, n: None)
    assert d.handle(Claims(2, ((7, 3),)), 0.0) == []
    assert d.handle(Claims(3, ((7, 9),)), 0.0) == []            # our own claims echoed back


def test_peer_closed_target_is_dropped():
    fsm = requester()
    assert one(fsm.handle(TargetDone(2, 7, 1, False), 1.0), RemoveWork).reason == "superseded"
    fsm2 = requester()
    at_risk(fsm2)
    out = fsm2.handle(Claims(3, (), (7,)), 11.0)
    assert one(out, RemoveWork) and fsm2.state is State.NORMAL


def test_silent_helper_after_handover_is_reclaimed():
    fsm = requester()
    req, aw = to_awarding(fsm)
    fsm.handle(HelpAck(req.req_id, 2, 1, 7, 1, True), 11.1)
    fsm.handle(Claims(2, ((7, 1),)), 14.0)                       # alive and holding it
    assert fsm.poll(18.9) == []
    out = fsm.poll(19.1)
    ins = one(out, InsertWork)
    assert (ins.target, ins.epoch, ins.reason) == (7, 2, "reclaim") and fsm.owned[7].epoch == 2


def test_watch_ends_when_done():
    fsm = requester()
    req, aw = to_awarding(fsm)
    fsm.handle(HelpAck(req.req_id, 2, 1, 7, 1, True), 11.1)
    fsm.handle(TargetDone(2, 7, 1, False), 12.0)
    assert fsm.poll(100.0) == [] and 7 in fsm.closed


def test_helper_restart_after_silent_acceptance_resolves_to_one_owner():
    req_fsm = requester()
    req, aw = to_awarding(req_fsm)
    h = helper()
    h.handle(req, 10.2)
    h.handle(aw, 11.0)
    h.handle(WorkInserted(req.req_id, True), 11.2)              # its ack is lost ...
    h = CollabFSM(2, [owned(t=20, deadline=500.0), Owned(7, 1, POS, 100.0)], lambda r, n: None)   # ... restart
    refusal = one(h.handle(aw, 11.5), HelpAck)                  # the retried award: it forgot
    assert refusal.accepted is False
    out = req_fsm.handle(refusal, 11.6)
    assert req_fsm.owned[7].epoch == 2                          # above the awarded epoch
    out = h.handle(req_fsm.claims(12.0), 12.0)
    assert one(out, RemoveWork).reason == "superseded" and 7 not in h.owned


def test_config_validation():
    with pytest.raises(ValueError):
        Config(policy="panic")
    with pytest.raises(ValueError):
        Config(offer_valid=6.0, award_timeout=5.0)


def test_offers_no_better_than_doing_it_yourself_are_ignored():
    fsm = requester()
    req = one(at_risk(fsm), HelpRequest)                      # own forecast: 130
    fsm.handle(offer(req, 2, finish=131.0), 10.1)
    out = fsm.poll(11.0)
    assert of(out, HelpAward) == [] and one(out, HelpRequest).round == 2


def test_risk_margin_applies_to_planned_targets_only():
    cfg = dict(risk_margin=-15.0)
    fsm = CollabFSM(1, [owned(t=7, deadline=100.0), Owned(8, 1, POS, 100.0)], lambda r, n: None, Config(**cfg))
    assert fsm.handle(Forecast(((8, 90.0, 0),)), 0.0) == []          # taken over (epoch 1): at risk only past 100
    assert one(fsm.handle(Forecast(((7, 90.0, 0),)), 0.0), HelpRequest).target == 7   # planned: 90 > 100 - 15
    h = helper(quote=Quote(finish=95.0, detour=1.0), **cfg)
    assert one(h.handle(request(), 0.0), HelpOffer)              # 95 <= deadline 100: worth offering


def test_watch_moves_on_when_the_helper_hands_it_on_again():
    fsm = requester()
    req, aw = to_awarding(fsm)
    fsm.handle(HelpAck(req.req_id, 2, 1, 7, 1, True), 11.1)
    assert fsm.handle(Claims(3, ((7, 2),)), 12.0) == []          # uav 3 got it from uav 2
    assert fsm.poll(100.0) == []                                 # uav 2's silence is no longer our business


def test_finishing_work_it_does_not_own_is_a_no_op():
    assert requester().handle(WorkFinished(99), 1.0) == []


def test_restarted_requester_watches_work_it_gave_away_from_the_helpers_claims():
    h = helper()
    h.handle(request(), 0.0)
    h.handle(award(), 1.0)
    h.handle(WorkInserted("1.b.1", True), 1.5)
    c = h.claims(2.0)
    assert c.taken == ((7, 1, 1, ALL_ACTIVITIES, *POS, 100.0),)
    fresh = CollabFSM(1, [], lambda r, n: None)                 # the requester, restarted: it forgot
    fresh.handle(c, 2.0)
    assert fresh.poll(6.9) == []
    ins = one(fresh.poll(7.1), InsertWork)                       # the helper went silent
    assert (ins.target, ins.epoch, ins.position, ins.deadline) == (7, 2, POS, 100.0)


def test_restarted_agent_reports_work_its_mission_shows_done_unless_peers_knew():
    fsm = CollabFSM(2, [], lambda r, n: None, passed=[(3, 0), (4, 1)])
    assert fsm.claims(0.0).closed == ()                           # not before it is reported
    assert fsm.poll(10.0) == []
    fsm.handle(Claims(1, (), (3,)), 11.0)                        # a peer heard target 3 done
    assert fsm.poll(14.9) == []
    done = one(fsm.poll(15.0), TargetDone)
    assert (done.target, done.epoch, done.recovered) == (4, 1, True)
    assert fsm.poll(30.0) == [] and fsm.claims(30.0).closed == (3, 4)




def test_award_as_soon_as_every_live_peer_answered():
    fsm = requester()
    claims_from(fsm, 2, 3, 4, now=9.0)
    req = one(at_risk(fsm), HelpRequest)
    assert fsm.handle(offer(req, 3, finish=95.0), 10.01) == []
    assert fsm.handle(HelpDecline(req.req_id, 4, 1, 7, "no_slack"), 10.02) == []
    assert fsm.handle(HelpDecline("other", 2, 1, 7, "busy"), 10.03) == []         # not this round: no answer
    out = fsm.handle(offer(req, 2, finish=92.0), 10.04)                          # the last live peer
    a = one(out, HelpAward)
    assert a.helper == 2 and fsm.state is State.AWARDING and "every candidate answered" in one(out, Transition).note


def test_peers_not_heard_within_peer_dead_after_are_not_waited_for():
    fsm = requester(peer_dead_after=5.0)
    claims_from(fsm, 2, now=9.0)
    claims_from(fsm, 3, now=4.0)                                   # silent for 6 s at 10.0
    assert fsm.live_peers(10.0) == {2}
    req = one(at_risk(fsm), HelpRequest)
    assert one(fsm.handle(offer(req, 2), 10.01), HelpAward).helper == 2


def test_every_live_peer_declining_starts_the_next_round_at_once():
    fsm = requester(max_rounds=3)
    claims_from(fsm, 2, 3, now=9.0)
    req = one(at_risk(fsm), HelpRequest)
    fsm.handle(HelpDecline(req.req_id, 2, 1, 7, "busy"), 10.01)           # may be free by the next round
    out = fsm.handle(HelpDecline(req.req_id, 3, 1, 7, "owned"), 10.02)
    assert out == []                                                     # the busy one: the window runs out
    out = fsm.poll(11.0)
    again = one(out, HelpRequest)
    assert again.round == 2 and again.to == (2,) and one(out, Transition).event == "retry"   # 3 declined for good
    out = fsm.handle(HelpDecline(again.req_id, 2, 1, 7, "no_slack"), 11.01)
    assert one(out, HelpRequest).to == () and [m.event for m in out if isinstance(m, Transition)] == \
        ["retry", "continue_late"]                                        # nobody left to ask: the policy


def test_no_known_peer_waits_out_the_window():
    fsm = requester()
    req = one(at_risk(fsm), HelpRequest)
    assert fsm.handle(offer(req, 2), 10.01) == []                  # no claims heard: who else is there?
    assert one(fsm.poll(11.0), HelpAward).helper == 2


def test_peers_relay_a_vanished_helpers_handover_to_the_restarted_requester():
    fsm = requester()
    req, aw = to_awarding(fsm)
    fsm.handle(HelpAck(req.req_id, 2, 1, 7, 1, True), 11.1)
    given = fsm.claims(11.2)
    assert given.given == ((7, 1, 2, ALL_ACTIVITIES, *POS, 100.0),)
    peer = CollabFSM(3, [], lambda r, n: None)
    peer.handle(Claims(2, (), time=11.0), 11.0)                   # the helper, last heard before it took the work
    peer.handle(given, 11.2)
    assert peer.claims(15.9).relayed == ()                        # helper heard 4.9 s ago: nothing to relay
    relay = peer.claims(16.1)
    assert relay.relayed == ((2, 7, 1, 1, ALL_ACTIVITIES, *POS, 100.0),)
    fresh = CollabFSM(1, [], lambda r, n: None)                   # the requester restarted: it forgot
    fresh.handle(relay, 16.2)
    fresh.handle(relay, 18.0)                                     # a relay never confirms the helper
    assert fresh.poll(21.1) == []
    ins = one(fresh.poll(21.3), InsertWork)                       # its own peer_dead_after: reclaim above
    assert (ins.target, ins.epoch, ins.reason) == (7, 2, "reclaim")
    peer.handle(fresh.claims(21.4), 21.4)                         # owned above the handover: settled
    assert peer.claims(21.5).relayed == ()


def test_a_relay_is_ignored_while_the_helper_itself_confirms():
    fresh = CollabFSM(1, [], lambda r, n: None)
    fresh.handle(Claims(3, (), relayed=((2, 7, 1, 1, ALL_ACTIVITIES, *POS, 100.0),), time=0.0), 0.0)
    fresh.handle(Claims(2, ((7, 1),), time=4.0), 4.0)             # alive after all, and it holds the work
    assert fresh.poll(8.0) == []
    fresh.handle(Claims(2, (), closed=(7,), time=8.5), 8.5)       # and finished it
    assert fresh.poll(100.0) == [] and 7 in fresh.closed


def test_with_no_offer_a_busy_peer_makes_the_round_wait_out_its_window():
    fsm = requester(max_rounds=2)
    claims_from(fsm, 2, 3, now=9.0)
    req = one(at_risk(fsm), HelpRequest)
    fsm.handle(HelpDecline(req.req_id, 2, 1, 7, "no_slack"), 10.01)
    assert fsm.handle(HelpDecline(req.req_id, 3, 1, 7, "busy"), 10.02) == []   # 3 may be free in a moment
    assert fsm.poll(10.99) == []
    assert one(fsm.poll(11.0), HelpRequest).round == 2
    req2 = fsm.requester.request
    fsm.handle(HelpDecline(req2.req_id, 3, 1, 7, "busy"), 11.01)
    assert one(fsm.handle(offer(req2, 2), 11.02), HelpAward).helper == 2         # an offer: award at once


def test_closed_news_says_no_only_when_the_claims_closed_list_cannot_change_anything():
    """candidates.closed_news, the shortcut of _on_claims over a peer's closed list, against the
    loop it saves (seeded random sets): 'no news' must mean every listed target is closed here and
    none is held (owned, watched, seen taken); the same list as the peer's last, processed then, too."""
    import random

    from swarmlink.collab.candidates import closed_news

    rng = random.Random(7)
    for _ in range(3000):
        closed = {t for t in range(30) if rng.random() < 0.5}
        held = tuple({t: 0 for t in range(30) if rng.random() < 0.1} for _ in range(3))
        listed = tuple(sorted(t for t in range(30) if rng.random() < 0.4))
        last = listed if rng.random() < 0.5 else None
        if last is not None:
            closed |= set(last)                  # what the peer sent last was processed: all closed here
        would_change = any(t not in closed or any(t in h for h in held) for t in listed)
        if not closed_news(listed, last, closed, held):
            assert not would_change, (listed, last, closed, held)
        if any(closed & h.keys() for h in held):
            assert closed_news(listed, last, closed, held)      # a closed target still held: look


def test_a_peers_repeated_claims_are_cheap_but_still_close_what_is_news():
    fsm = CollabFSM(1, [owned(7), owned(8)], estimator=lambda r, now: None, boot="b")
    c = Claims(uav=2, owned=(), closed=(3, 4, 5), time=1.0)
    fsm.handle(c, 1.0)
    assert fsm.closed == {3, 4, 5} and set(fsm.owned) == {7, 8}
    fsm.handle(Claims(uav=2, owned=(), closed=(3, 4, 5), time=1.5), 1.5)       # nothing new
    out = fsm.handle(Claims(uav=2, owned=(), closed=(3, 4, 5, 8), time=2.0), 2.0)
    assert 8 in fsm.closed and 8 not in fsm.owned and of(out, RemoveWork)
