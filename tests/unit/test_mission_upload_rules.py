"""How each autopilot's store takes an upload (mission_table.UploadRules), rule by rule, each pinned to
the source it comes from (tests/fixtures/autopilot_rules.py: AP_UPLOAD, PX4_UPLOAD): the shared
MissionServer driven message by message, then the emulated vehicles, whose answers must be their
autopilot's (a test here fails if the emulator keeps an old mission that ArduPilot would have
half-overwritten, or answers a download ArduPilot refuses)."""
from __future__ import annotations

import pytest

from emulator import EmulatorConfig, VehicleSpec
from emulator.harness import Harness, simple_mission
from swarmlink.mavlink.autopilots import ArduCopter, PX4Multicopter, by_name, readback_difference
from swarmlink.mavlink.autopilots.holding import holding
from swarmlink.mavlink.codec import over_the_wire
from swarmlink.mavlink.items import MissionItem, mavlink as M
from swarmlink.mavlink.mission_server import MissionReplaced, MissionServer
from swarmlink.mavlink.mission_table import State

from autopilot_rules import AP_UPLOAD, PX4_UPLOAD

GCS, OTHER = (255, 190), (254, 190)
AP_RULES, PX4_RULES = ArduCopter().storage.upload_rules, PX4Multicopter().storage.upload_rules
ORIGIN = (47.397742, 8.545594, 488.0)


def w(msg, src=GCS):
    return over_the_wire(msg, *src)


def item(seq, tag=0):
    return MissionItem(seq=seq, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=M.MAV_CMD_NAV_WAYPOINT,
                       x=470000000 + 1000 * tag + seq, y=80000000, z=30.0)


def count(n, src=GCS):
    return w(M.MAVLink_mission_count_message(1, 1, n, 0), src)


def send(it, src=GCS):
    return w(it.to_int_msg(1, 1), src)


def acks(out):
    return [m.type for m in out if m.get_type() == "MISSION_ACK"]


def loaded(rules, n_old=6):
    srv = MissionServer(1, rules=rules, item_timeout=1.0, retries=7)
    srv.load(0, [item(k, tag=1) for k in range(n_old)])
    return srv


def test_the_rules_are_the_autopilots_own():
    """The storage seam names the rules transcribed from each source (a lenient change fails here)."""
    for rules, src in ((AP_RULES, AP_UPLOAD), (PX4_RULES, PX4_UPLOAD)):
        assert {k: getattr(rules, k) for k in src["rules"]} == src["rules"], src["source"]


@pytest.mark.parametrize("n_new, k, kept", [(4, 2, 4), (8, 3, 6), (8, 7, 7), (3, 0, 3)])
def test_ardupilot_in_place_a_cut_upload_leaves_new_items_then_old_ones(n_new, k, kept):
    """AP_Mission::truncate(count) only shortens; replace_cmd / add_cmd write each item as it comes:
    a cut after k items holds new 0..k-1 then old k..min(old, count)-1."""
    srv = loaded(AP_RULES)
    new = [item(j, tag=2) for j in range(n_new)]
    srv.handle(count(n_new), 0.0)
    for it in new[:k]:
        srv.handle(send(it), 0.0)
    assert srv.state is State.RECEIVING
    out = []
    for t in range(1, 12):                         # the link is dead: its own timer ends the upload
        out += srv.poll(float(t))
    assert acks(out) == [M.MAV_MISSION_OPERATION_CANCELLED] and srv.state is State.IDLE
    held = srv.items()
    assert len(held) == kept
    assert list(held[:k]) == new[:k] and list(held[k:]) == [item(j, tag=1) for j in range(k, kept)]
    ev = srv.pop_events()
    assert len(ev) == 1 and isinstance(ev[0], MissionReplaced) and not ev[0].complete


def test_ardupilot_a_refused_item_ends_the_upload_leaving_what_was_written():
    srv = loaded(AP_RULES)
    bad = MissionItem(seq=2, frame=99, command=16)            # no such frame: refused by the server
    srv.handle(count(5), 0.0)
    srv.handle(send(item(0, 2)), 0.0)
    srv.handle(send(item(1, 2)), 0.0)
    out = srv.handle(send(bad), 0.0)
    assert acks(out) == [M.MAV_MISSION_UNSUPPORTED_FRAME] and srv.state is State.IDLE
    assert list(srv.items()) == [item(0, 2), item(1, 2)] + [item(j, 1) for j in range(2, 5)]


def test_ardupilot_stray_item_gets_invalid_sequence_and_the_upload_goes_on():
    """MissionItemProtocol::handle_mission_item: cmd.seq != request_i -> INVALID_SEQUENCE, nothing else
    (checked before the sender: another GCS's stray gets it too); beyond the count as well."""
    srv = loaded(AP_RULES)
    srv.handle(count(3), 0.0)
    srv.handle(send(item(0, 2)), 0.0)
    for stray, src in ((item(0, 2), GCS), (item(2, 2), GCS), (item(7, 2), GCS), (item(0, 2), OTHER)):
        out = srv.handle(send(stray, src), 0.1)
        assert acks(out) == [M.MAV_MISSION_INVALID_SEQUENCE] and len(out) == 1
    assert srv.state is State.RECEIVING
    assert acks(srv.handle(send(item(1, 2), OTHER), 0.2)) == [M.MAV_MISSION_DENIED]     # right seq, wrong GCS
    srv.handle(send(item(1, 2)), 0.3)
    assert acks(srv.handle(send(item(2, 2)), 0.4)) == [M.MAV_MISSION_ACCEPTED]
    assert list(srv.items()) == [item(j, 2) for j in range(3)]
    ev = srv.pop_events()
    assert len(ev) == 1 and ev[0].complete


def test_ardupilot_refuses_reads_and_clears_and_ignores_the_uploaders_ack_while_receiving():
    srv = loaded(AP_RULES)
    srv.handle(count(3), 0.0)
    assert acks(srv.handle(w(M.MAVLink_mission_request_list_message(1, 1, 0)), 0.0)) == [M.MAV_MISSION_DENIED]
    assert acks(srv.handle(w(M.MAVLink_mission_request_int_message(1, 1, 0, 0)), 0.0)) == [M.MAV_MISSION_DENIED]
    assert acks(srv.handle(w(M.MAVLink_mission_clear_all_message(1, 1, 0)), 0.0)) == [M.MAV_MISSION_ERROR]
    srv.handle(w(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_OPERATION_CANCELLED, 0)), 0.0)
    assert srv.state is State.RECEIVING                    # no MISSION_ACK handler: only its 8 s timer


def test_ardupilot_no_space_is_answered_before_truncating():
    srv = MissionServer(1, capacity=5, rules=AP_RULES)
    srv.load(0, [item(k, 1) for k in range(4)])
    assert acks(srv.handle(count(6), 0.0)) == [M.MAV_MISSION_NO_SPACE]
    assert len(srv.items()) == 4 and srv.state is State.IDLE


def test_px4_keeps_the_old_mission_until_the_new_one_is_complete():
    """MavlinkMissionManager writes into the inactive dataman slot and switches at the last item."""
    srv = loaded(PX4_RULES)
    srv.handle(count(4), 0.0)
    srv.handle(send(item(0, 2)), 0.0)
    srv.handle(send(item(1, 2)), 0.0)
    for t in range(1, 30):
        srv.poll(t * 0.5)
    assert srv.state is State.IDLE and list(srv.items()) == [item(j, 1) for j in range(6)]
    assert srv.pop_events() == []


def test_px4_drops_a_stray_item_and_lets_its_timer_ask_again():
    srv = MissionServer(1, rules=PX4_RULES, item_timeout=0.25, retries=16)
    srv.handle(count(3), 0.0)
    srv.handle(send(item(0)), 0.0)
    assert srv.handle(send(item(2)), 0.05) == []            # "performed in eventloop after timeout"
    again = srv.poll(0.3)
    assert [(m.get_type(), m.seq) for m in again] == [("MISSION_REQUEST_INT", 1)]


# -- the emulated vehicles, through their whole stack ---------------------------------------------------
def harness(family):
    return Harness(EmulatorConfig(vehicles=(VehicleSpec(1, family=family),), origin=ORIGIN))


def test_emulated_ardupilot_holds_a_partial_mission_after_a_cut_and_says_nothing_of_a_plan_received():
    h = harness("ardupilot")
    old = simple_mission(ORIGIN, [(10.0 * j, 0.0) for j in range(1, 7)])
    assert h.upload(0, old) == M.MAV_MISSION_ACCEPTED
    new = simple_mission(ORIGIN, [(0.0, 15.0 * j) for j in range(1, 9)])
    got_old = h.download(0)
    texts = len(h.texts(0))
    out = h.send(0, M.MAVLink_mission_count_message(1, 1, len(new), 0))
    for _ in range(4):                                 # home, take-off, two waypoints, then silence
        req = [m for m in out if m.get_type() == "MISSION_REQUEST"][-1]
        out = h.send(0, new[req.seq].to_int_msg(1, 1))
    assert [m.type for m in h.send(0, M.MAVLink_mission_request_list_message(1, 1, 0))
            if m.get_type() == "MISSION_ACK"] == [M.MAV_MISSION_DENIED]
    h.run(9.0)                                         # upload_timeout_ms: 8 s without an item
    got = h.download(0)
    st = ArduCopter().storage
    assert len(got) == len(old) < len(new)
    assert readback_difference(st.expected_download(new)[1:4], got[1:4]) == ""
    assert readback_difference(got_old[4:], got[4:]) == ""
    assert "Flight plan received" not in h.texts(0)[texts:]
    said = holding(new, got_old, got, st).describe()
    assert said == f"partial mission: items 0..3 of the new one, then items 4..{len(old) - 1} of the old one " \
                   f"({len(old)} items)"


def test_emulated_px4_keeps_the_old_mission_after_a_cut():
    h = harness("px4")
    old = simple_mission(ORIGIN, [(10.0 * j, 0.0) for j in range(1, 5)])[1:]
    old = [it.with_seq(k) for k, it in enumerate(old)]
    assert h.upload(0, old) == M.MAV_MISSION_ACCEPTED
    got_old = h.download(0)
    new = [it.with_seq(k) for k, it in enumerate(simple_mission(ORIGIN, [(0.0, 9.0 * j) for j in range(1, 9)])[1:])]
    out = h.send(0, M.MAVLink_mission_count_message(1, 1, len(new), 0))
    for _ in range(3):
        req = [m for m in out if m.get_type() == "MISSION_REQUEST_INT"][-1]
        out = h.send(0, new[req.seq].to_int_msg(1, 1))
    h.run(7.0)
    assert h.download(0) == got_old
    assert holding(new, got_old, got_old, by_name("px4").storage).describe() == f"old mission intact ({len(old)} items)"


def test_holding_names_each_case():
    st = by_name("unknown").storage
    new, old = [item(j, 2) for j in range(5)], [item(j, 1) for j in range(7)]
    assert holding(new, old, new, st).kind == "new"
    assert holding(new, old, old, st).kind == "old"
    assert holding(new, old, [], st).kind == "empty"
    h = holding(new, old, new[:2] + old[2:5], st)
    assert (h.kind, h.written, h.old_after) == ("partial", 2, True)
    assert h.describe() == "partial mission: items 0..1 of the new one, then items 2..4 of the old one (5 items)"
    assert holding(new, None, new[:3], st).describe() == "partial mission: items 0..2 of the new one (3 items)"
    assert holding(new, old, [item(0, 9)], st).kind == "other"


def upload_all(srv, its, now=0.0):
    """A complete upload, message by message: the last answer (the final ACK)."""
    out = srv.handle(count(len(its)), now)
    for it in its:
        out = srv.handle(send(it), now)
    return out


def test_ardupilot_answers_a_repeated_last_item_with_error_though_the_mission_is_stored():
    """GCS_MAVLINK::handle_mission_item (libraries/GCS_MAVLink/GCS_Common.cpp): `if (!prot->receiving)`
    send_mission_ack(msg, type, MAV_MISSION_ERROR) - a re-sent last item whose final ACK was lost
    included; an unknown mission type is UNSUPPORTED (no protocol for it) before that (AP_UPLOAD)."""
    srv = loaded(AP_RULES)
    new = [item(k, tag=2) for k in range(4)]
    assert acks(upload_all(srv, new)) == [M.MAV_MISSION_ACCEPTED]
    assert acks(srv.handle(send(new[-1]), 1.0)) == [M.MAV_MISSION_ERROR]        # the repeat: an error
    assert acks(srv.handle(send(new[1], OTHER), 1.0)) == [M.MAV_MISSION_ERROR]  # any item, anyone
    stray = w(M.MAVLink_mission_item_int_message(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0.0, 7))
    assert acks(MissionServer(1, rules=AP_RULES, mission_types=(0,)).handle(stray, 0.0)) == [M.MAV_MISSION_UNSUPPORTED]
    assert list(srv.items()) == new and srv.state is State.IDLE and not srv.pop_events()[1:]


def test_px4_acks_a_repeated_last_item_again():
    """handle_mission_item_both (src/modules/mavlink/mavlink_mission.cpp), MAVLINK_WPM_STATE_IDLE:
    `_transfer_seq == wp.seq + 1` -> MAV_MISSION_ACCEPTED, "the GCS did not receive the last ack and
    sent the same item again" (PX4_UPLOAD)."""
    srv = loaded(PX4_RULES)
    new = [item(k, tag=2) for k in range(4)]
    assert acks(upload_all(srv, new)) == [M.MAV_MISSION_ACCEPTED]
    assert acks(srv.handle(send(new[-1]), 1.0)) == [M.MAV_MISSION_ACCEPTED]
    assert list(srv.items()) == new


def client_against(rules, new, *, drop_final_ack, validate=None, old=6):
    """A MissionClient uploading `new` to a MissionServer with `rules`, fake time, the server's first
    MISSION_ACK ACCEPTED lost when `drop_final_ack`: (the client's Result, the server)."""
    from swarmlink.mavlink.mission_client import MissionClient
    srv = MissionServer(1, rules=rules, item_timeout=1.0, retries=7, validate=validate)
    srv.load(0, [item(k, tag=1) for k in range(old)])
    cli = MissionClient(target=(1, 1), sysid=GCS[0], compid=GCS[1], timeout=0.5, item_timeout=0.25)
    op = cli.upload(new)
    now, to_vehicle, dropped = 0.0, [], False
    while not op.done and now < 60.0:
        to_vehicle += cli.poll(now)
        back = []
        for m in to_vehicle:
            back += srv.handle(w(m), now)
        to_vehicle = []
        back += srv.poll(now)
        for m in back:
            if drop_final_ack and not dropped and m.get_type() == "MISSION_ACK" and m.type == M.MAV_MISSION_ACCEPTED:
                dropped = True
                continue
            to_vehicle += cli.handle(over_the_wire(m, 1, 1), now)
        now += 0.05
    return op.result, srv


def test_the_client_marks_an_error_after_the_last_item_for_the_read_back_to_decide():
    """ArduPilot (GCS_Common.cpp, as above): the final ACK lost, the client re-sends the last item and
    gets MAV_MISSION_ERROR: a failure "after_last", while the vehicle holds the whole new mission - the
    read-back (holding) says "new". PX4 re-ACKs: a plain success."""
    new = [item(k, tag=2) for k in range(5)]
    res, srv = client_against(AP_RULES, new, drop_final_ack=True)
    assert (res.status, res.mission_result, res.after_last) == ("nack", M.MAV_MISSION_ERROR, True), res
    assert "after the last item was sent" in res.message
    got = list(srv.items())
    assert got == new and holding(new, None, got, by_name("unknown").storage).kind == "new"
    res, _ = client_against(PX4_RULES, new, drop_final_ack=True)
    assert res.ok and not res.after_last, res
    res, _ = client_against(AP_RULES, new, drop_final_ack=False)
    assert res.ok and not res.after_last, res


def test_a_refused_last_item_is_after_last_but_its_read_back_is_not_the_new_mission():
    """Never a false success: ArduPilot refusing the last item itself (MissionItemProtocol::handle_mission_item
    ends the transfer, keeping what was written) is an error after the last item too, but the read-back
    holds the old item there, so it is not "new"."""
    new = [item(k, tag=2) for k in range(5)]
    res, srv = client_against(AP_RULES, new, drop_final_ack=False,
                              validate=lambda it: M.MAV_MISSION_UNSUPPORTED if it.seq == 4 else None)
    assert (res.status, res.mission_result, res.after_last) == ("nack", M.MAV_MISSION_UNSUPPORTED, True), res
    h = holding(new, [item(k, tag=1) for k in range(6)], list(srv.items()), by_name("unknown").storage)
    assert h.kind == "partial" and h.written == 4, h
