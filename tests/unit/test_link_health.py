"""Link: 1 Hz heartbeat cadence, peer table, link lost / regained, sequence-gap loss with wrap-around."""
from swarmlink.mavlink.codec import over_the_wire
from swarmlink.mavlink.items import mavlink as M
from swarmlink.mavlink.link import Link, PeerFound, PeerLost, PeerRegained


def hb(src=(1, 1), seq=0, base_mode=0):
    return over_the_wire(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode,
                                                     4, M.MAV_STATE_STANDBY, 3), *src, seq=seq)


def test_heartbeat_every_second_steady_cadence():
    link = Link(255, 190)
    times = [t / 10 for t in range(0, 35)]
    sent = [t for t in times if link.poll(t)]
    assert sent == [0.0, 1.0, 2.0, 3.0]
    m = Link(1, 1, mav_type=M.MAV_TYPE_QUADROTOR, autopilot=M.MAV_AUTOPILOT_ARDUPILOTMEGA).poll(0)[0]
    assert m.get_type() == "HEARTBEAT" and m.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA


def test_stalled_loop_does_not_burst():
    link = Link(255, 190)
    link.poll(0)
    assert len(link.poll(10.0)) == 1 and link.poll(10.5) == [] and len(link.poll(11.0)) == 1


def test_peer_found_lost_regained():
    link = Link(255, 190, lost_after=3.0)
    link.handle(hb(seq=0, base_mode=M.MAV_MODE_FLAG_SAFETY_ARMED), 0.0)
    ev = link.pop_events()
    assert isinstance(ev[0], PeerFound) and ev[0].peer.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert link.peer(1, 1).armed and link.alive(1, 1, 2.9)
    link.poll(3.0)
    assert link.pop_events() == []
    link.poll(3.1)
    assert isinstance(link.pop_events()[0], PeerLost) and not link.alive(1, 1, 3.1)
    link.handle(hb(seq=1), 4.0)
    assert isinstance(link.pop_events()[0], PeerRegained) and link.alive(1, 1, 4.0)


def test_peers_by_sysid_and_compid_and_own_echo_ignored():
    link = Link(255, 190)
    link.handle(hb((1, 1)), 0)
    link.handle(hb((1, 100)), 0)
    link.handle(hb((2, 1)), 0)
    link.handle(hb((255, 190)), 0)
    assert sorted((p.sysid, p.compid) for p in link.peers()) == [(1, 1), (1, 100), (2, 1)]


def test_loss_from_sequence_gaps_with_wraparound():
    link = Link(255, 190)
    seqs = [250, 251, 253, 254, 255, 0, 3, 4]           # lost: 252, 1, 2
    for s in seqs:
        link.handle(hb(seq=s), 0)
    p = link.peer(1, 1)
    assert (p.received, p.lost) == (8, 3) and abs(link.loss(1, 1) - 3 / 11) < 1e-9


def test_duplicates_and_reordering():
    link = Link(255, 190)
    for s in [10, 11, 11, 13, 12, 14]:                   # 11 duplicated, 12 late
        link.handle(hb(seq=s), 0)
    p = link.peer(1, 1)
    assert (p.received, p.lost, p.duplicates) == (5, 0, 1)
