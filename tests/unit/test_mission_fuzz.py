"""Property tests: arbitrary streams of mission-protocol messages from two ground stations never crash the
server or client, every reply packs, and a stored mission is always complete (seq 0..n-1, as counted)."""
import math

from hypothesis import given, settings, strategies as st

from swarmlink.mavlink.codec import over_the_wire
from swarmlink.mavlink.items import mavlink as M
from swarmlink.mavlink.mission_client import MissionClient
from swarmlink.mavlink.mission_server import MissionReplaced, MissionServer

SRC = st.sampled_from([(255, 190), (254, 190)])
SEQ = st.integers(0, 12)
TYPE = st.sampled_from([0, 1, 2, 7])
FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32), st.just(47.5), st.just(3e12))
FRAME = st.sampled_from([0, 2, 3, 6, 12, 99])

MSG = st.one_of(
    st.builds(lambda n, t: M.MAVLink_mission_count_message(1, 1, n, t), st.integers(0, 8), TYPE),
    st.builds(lambda s, f, p, x, t: M.MAVLink_mission_item_int_message(1, 1, s, f, 16, 0, 1, p, 0, 0, p, x, 85000000,
                                                                        30.0, t),
              SEQ, FRAME, FLOAT, st.integers(-2**31, 2**31 - 1), TYPE),
    st.builds(lambda s, f, x, z, t: M.MAVLink_mission_item_message(1, 1, s, f, 16, 0, 1, 0, 0, 0, 0, x, 8.5, z, t),
              SEQ, FRAME, FLOAT, FLOAT, TYPE),
    st.builds(lambda s, t: M.MAVLink_mission_request_int_message(1, 1, s, t), SEQ, TYPE),
    st.builds(lambda s, t: M.MAVLink_mission_request_message(1, 1, s, t), SEQ, TYPE),
    st.builds(lambda t: M.MAVLink_mission_request_list_message(1, 1, t), TYPE),
    st.builds(lambda t: M.MAVLink_mission_clear_all_message(1, 1, t), st.sampled_from([0, 1, 2, 255])),
    st.builds(lambda s: M.MAVLink_mission_set_current_message(1, 1, s), SEQ),
    st.builds(lambda r, t: M.MAVLink_mission_ack_message(1, 1, r, t), st.sampled_from([0, 1, 15]), TYPE),
)
STEP = st.tuples(MSG, SRC, st.floats(0, 0.5))


@settings(max_examples=150, deadline=None)
@given(st.lists(STEP, max_size=60))
def test_server_survives_anything(steps):
    srv = MissionServer(1, capacity=6, item_timeout=0.25, retries=2)
    pack = M.MAVLink(None, 1, 1)
    now = 0.0
    for msg, src, dt in steps:
        now += dt
        for out in srv.handle(over_the_wire(msg, *src), now) + srv.poll(now):
            out.pack(pack)
        for ev in srv.pop_events():
            if isinstance(ev, MissionReplaced):
                assert [i.seq for i in ev.items] == list(range(len(ev.items)))
                assert all(i.mission_type == ev.mission_type for i in ev.items)
        for t in (0, 1, 2):
            items = srv.items(t)
            assert [i.seq for i in items] == list(range(len(items))) and len(items) <= 6
            for i in items:
                assert math.isfinite(i.z) and abs(i.x) < 2**31 and abs(i.y) < 2**31
                i.to_int_msg(255, 190).pack(pack)   # whatever is stored can be downloaded


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(MSG, st.floats(0, 0.5)), max_size=60), st.sampled_from(["upload", "download", "clear"]))
def test_client_survives_anything(steps, kind):
    from swarmlink.mavlink.items import MissionItem
    c = MissionClient((1, 1), timeout=0.5, item_timeout=0.25, retries=2)
    its = [MissionItem(k, 3, 16, x=470000000, y=80000000, z=10.0) for k in range(5)]
    op = {"upload": lambda: c.upload(its), "download": c.download, "clear": c.clear}[kind]()
    pack = M.MAVLink(None, 255, 190)
    now = 0.0
    for msg, dt in steps:
        now += dt
        for out in c.poll(now) + c.handle(over_the_wire(_to_gcs(msg), 1, 1), now):
            out.pack(pack)
    for k in range(1, 6):   # silence from now on: every operation must end (retries=2)
        c.poll(now + 100 * k)
    assert op.done
    if op.result.ok and kind == "download":
        assert [i.seq for i in op.items] == list(range(len(op.items)))


def _to_gcs(msg):
    if hasattr(msg, "target_system"):
        msg.target_system, msg.target_component = 255, 190
    return msg
