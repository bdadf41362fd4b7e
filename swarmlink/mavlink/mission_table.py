"""The vehicle side of the MAVLink mission protocol as a table (swarmlink.mavlink.mission_server
runs it): its states, the events a message is (EVENTS) and every (state, event) it accepts with the
states that event may lead to and its handler.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from swarmlink.transitions import Row

__all__ = ["State", "Event", "EVENTS", "TRANSITIONS", "UploadRules", "ATOMIC"]


@dataclass(frozen=True)
class UploadRules:
    """How a vehicle's store takes an upload: the part that differs between autopilots (each one's
    storage names its rules; the defaults are the atomic store of the MAVLink mission guide).

    in_place: MISSION_COUNT truncates the stored mission to the count and every item is written as
    it arrives (ArduPilot), so an upload that ends early leaves the new items 0..k-1 followed by the
    old ones up to the count; False: the new mission replaces the old one only when complete (PX4).
    stray: an item that is not the one expected - "request" (ask again for the expected one at once),
    "ignore" (drop it: the item timer re-asks; PX4) or "nack" (MISSION_ACK INVALID_SEQUENCE, the
    upload goes on; ArduPilot, also for a seq beyond the count).
    busy_read: the MISSION_ACK that answers REQUEST_LIST and REQUEST_INT while an upload runs
    (ArduPilot: DENIED; its handler of the float REQUEST does not check), None: answered from the store.
    busy_clear: the MISSION_ACK that answers CLEAR_ALL from anyone while an upload runs (ArduPilot:
    ERROR), None: the uploader's clear abandons its upload, anyone else's is DENIED.
    ack_cancels: an error MISSION_ACK from the uploader ends its upload (False: ignored, ArduPilot's
    MissionItemProtocol has no MISSION_ACK handler; only its own 8 s timeout ends it).
    idle_item: the MISSION_ACK that answers every MISSION_ITEM(_INT) arriving while no upload runs, a
    repeated last item whose final ACK was lost included (ArduPilot: ERROR, GCS_MAVLINK::handle_mission_item
    `!prot->receiving`), so the stored mission is known only by reading it back; None: the uploader's
    repeat of the last item of its completed upload is ACKed ACCEPTED again, any other item is dropped (PX4:
    handle_mission_item_both, `_transfer_seq == wp.seq + 1` "the GCS did not receive the last ack").
    """
    in_place: bool = False
    stray: str = "request"
    busy_read: int | None = None
    busy_clear: int | None = None
    ack_cancels: bool = True
    idle_item: int | None = None


ATOMIC = UploadRules()


class State(StrEnum):
    IDLE = "idle"
    RECEIVING = "receiving"       # an upload runs (one partner)


class Event(StrEnum):
    """What the server is fed: a mission message (see EVENTS), or its item timer (TIMEOUT)."""
    COUNT = "count"
    ITEM = "item"
    REQUEST_LIST = "request_list"
    REQUEST = "request"
    CLEAR = "clear"
    SET_CURRENT = "set_current"
    ACK = "ack"
    TIMEOUT = "timeout"


# Message type -> protocol event.
EVENTS = {
    "MISSION_COUNT": Event.COUNT, "MISSION_ITEM_INT": Event.ITEM, "MISSION_ITEM": Event.ITEM,
    "MISSION_REQUEST_LIST": Event.REQUEST_LIST, "MISSION_REQUEST_INT": Event.REQUEST, "MISSION_REQUEST": Event.REQUEST,
    "MISSION_CLEAR_ALL": Event.CLEAR, "MISSION_SET_CURRENT": Event.SET_CURRENT, "MISSION_ACK": Event.ACK,
}

# Every transition in one place: (state, event) -> Row(states it may lead to, handler). Handlers return
# the messages to send and move only through _goto, checked against their row (TransitionError: a bug
# here); a pair missing from the table is a protocol violation by the peer (counted in `violations`,
# answered with nothing).
ID, RX = State.IDLE, State.RECEIVING
TRANSITIONS: dict[tuple[State, Event], Row] = {
    (ID, Event.COUNT): Row((ID, RX), "_start_upload"),          # receiving; refused, or empty: committed at once
    (ID, Event.ITEM): Row((ID,), "_item_when_idle"),           # a repeated last item: re-ACK, or rules.idle_item
    (ID, Event.REQUEST_LIST): Row((ID,), "_send_count"),
    (ID, Event.REQUEST): Row((ID,), "_send_item"),
    (ID, Event.CLEAR): Row((ID,), "_clear"),
    (ID, Event.SET_CURRENT): Row((ID,), "_set_current_msg"),
    (ID, Event.ACK): Row((ID,), "_ignore"),                    # end of a download (MAVProxy never sends it)
    (RX, Event.COUNT): Row((RX, ID), "_restart_upload"),        # partner: restart from 0; anyone else: DENIED
    (RX, Event.ITEM): Row((RX, ID), "_receive_item"),           # the last one commits; a bad one aborts
    (RX, Event.REQUEST_LIST): Row((RX,), "_send_count"),
    (RX, Event.REQUEST): Row((RX,), "_send_item"),
    (RX, Event.CLEAR): Row((RX, ID), "_clear"),                 # partner: abandons its upload; anyone else: DENIED
    (RX, Event.SET_CURRENT): Row((RX,), "_set_current_msg"),
    (RX, Event.ACK): Row((RX, ID), "_partner_ack"),             # partner cancels (OPERATION_CANCELLED) or errors
    (RX, Event.TIMEOUT): Row((RX, ID), "_timeout"),             # request again, or give up after `retries`
}
