"""The collaboration FSM as a helper, message by message with fake time: offers, awards, inserts and
their failures."""
from __future__ import annotations

import pytest

from collab_fsm_kit import award, helper, one, request
from swarmlink.collab.messages import HelpAck, HelpDecline, HelpOffer, Transition
from swarmlink.collab.table import CollabProtocolError, State
from swarmlink.collab.values import InsertWork, Quote, RemoveWork, WorkInserted


def test_helper_offers_only_when_it_fits_else_declines():
    def declined(out):
        d = one(out, HelpDecline)
        assert (d.helper, d.requester, d.req_id) == (2, 1, "1.b.1") and len(out) == 1
        return d.reason
    assert declined(helper(quote=None).handle(request(), 0.0)) == "no_slack"
    assert declined(helper(quote=Quote(finish=101.0, detour=1.0)).handle(request(), 0.0)) == "no_slack"  # misses it
    h = helper()
    assert declined(h.handle(request(target=20), 0.0)) == "owned"              # its own target
    o = one(h.handle(request(), 0.0), HelpOffer)
    assert (o.helper, o.requester, o.finish, o.detour) == (2, 1, 90.0, 12.0) and h.state is State.OFFERED
    assert one(h.handle(request(), 0.5), HelpOffer).req_id == o.req_id                   # duplicate request
    assert one(h.handle(request(req_id="3.x.1"), 0.5), HelpDecline).reason == "busy"   # one offer at a time


def test_helper_award_insert_ack_and_idempotent_retries():
    h = helper()
    h.handle(request(), 0.0)
    out = h.handle(award(), 1.0)
    ins = one(out, InsertWork)
    assert (ins.target, ins.epoch, ins.reason, ins.req_id) == (7, 1, "award", "1.b.1") and h.state is State.ACCEPTING
    assert h.handle(award(), 1.2) == []                         # retry while inserting: ack follows
    with pytest.raises(CollabProtocolError):
        h.handle(WorkInserted("other", True), 1.3)
    ack = one(h.handle(WorkInserted("1.b.1", True), 1.5), HelpAck)
    assert ack.accepted and ack.epoch == 1 and h.owned[7].epoch == 1 and h.state is State.NORMAL
    again = one(h.handle(award(), 2.0), HelpAck)                # the ack was lost: same answer
    assert again.accepted and again.req_id == ack.req_id


def test_helper_insert_failure_or_timeout_refuses():
    h = helper()
    h.handle(request(), 0.0)
    h.handle(award(), 1.0)
    out = h.handle(WorkInserted("1.b.1", False), 2.0)
    assert one(out, HelpAck).accepted is False and 7 not in h.owned
    h2 = helper()
    h2.handle(request(), 0.0)
    h2.handle(award(), 1.0)
    assert h2.poll(20.9) == []
    out = h2.poll(21.0)
    assert one(out, HelpAck).accepted is False and one(out, RemoveWork).reason == "insert_failed"
    assert h2.state is State.NORMAL


def test_helper_not_chosen_or_expired_refuses_late_awards():
    h = helper()
    h.handle(request(), 0.0)
    assert one(h.handle(award(helper=5), 0.5), Transition).event == "not_chosen"
    assert one(h.handle(award(), 0.6), HelpAck).accepted is False
    h2 = helper()
    h2.handle(request(), 0.0)
    assert h2.poll(2.9) == []
    assert one(h2.poll(3.0), Transition).event == "offer_expired" and h2.state is State.NORMAL
    assert one(h2.handle(award(), 3.5), HelpAck).accepted is False
    assert one(h2.handle(request(), 3.6), HelpDecline).reason == "answered"   # that request is settled for it


def test_unknown_award_is_refused_even_in_other_states():
    h = helper()
    assert one(h.handle(award(req_id="9.z.9"), 0.0), HelpAck).accepted is False
    h.handle(request(), 0.0)
    assert one(h.handle(award(req_id="9.z.9"), 0.1), HelpAck).accepted is False
    assert h.state is State.OFFERED
