"""An agent's PX4 mission sidecar on the bus: its Outbox publishes the Sidecar of a mission it uploaded
(MissionSidecar on swarm/<mission>/uav/<id>/sidecar), and the ground station's inbox on every UAV's
sidecar key gets back a Sidecar equal to the one sent, bound to the same mission."""
from __future__ import annotations


import pytest

from swarmlink.bus import Bus
from swarmlink.bus import keys as K
from swarmlink.bus.config import BusConfig, open_hub
from swarmlink.bus.messages import DecodeError, MissionSidecar, decode, encode
from swarmlink.mavlink.autopilots import PX4Multicopter
from swarmlink.mavlink.carriers import Sidecar, mission_identity
from swarmlink.mavlink.slackmeta import PX4_SIDECAR, MissionSchedule, MissionVisit, TargetMeta, encode_with_sidecar
from vehicle_agent.outbox import RESEND_EVERY, Outbox
from waiting import wait_until

ORIGIN = (47.397742, 8.545594, 488.0)


def px4_mission():
    visits = tuple(MissionVisit(TargetMeta(target=t, deadline=90.0 + t, slack=4.5, latest_start=30.0, start=20.0,
                                           arrival=19.0, version=3), (30.0, 5.0 * t, 20.0), hold=7.5) for t in (2, 5))
    items, sidecar = encode_with_sidecar(MissionSchedule(start=(0.0, 0.0, 20.0), visits=visits), ORIGIN, PX4_SIDECAR,
                                         PX4Multicopter().storage)
    return PX4Multicopter().storage.expected_download(items), sidecar


def test_message_round_trip_keeps_the_sidecar_and_its_binding():
    stored, sidecar = px4_mission()
    m = MissionSidecar(uav=4, sidecar=sidecar.to_json(), time=31.5)
    back = decode(encode(m))
    assert back == m
    again = Sidecar.from_json(back.sidecar)
    assert again == sidecar
    again.check(mission_identity(stored))                   # still bound to the mission as PX4 stores it
    with pytest.raises(DecodeError):
        decode(b'{"type": "mission_sidecar", "v": 1, "uav": 4, "sidecar": 7}')


def test_agent_outbox_to_ground_station_inbox_over_zenoh():
    hub, cfg = open_hub()
    gcs = Bus(hub, name="gcs")
    agent = Bus.open(BusConfig.client(cfg.endpoint), name="agent-4")
    try:
        inbox, _ = gcs.inbox(K.all_sidecars("m"), (MissionSidecar,))
        _, sidecar = px4_mission()
        out = Outbox(agent, "m")
        # the subscription reaches the client session some time after it is declared: send until heard
        assert wait_until(lambda: (out.sidecar(4, sidecar, 31.5), inbox.qsize() > 0)[1])
        key, m = inbox.get_nowait()
        assert key == K.uav_sidecar("m", 4) and m.uav == 4 and m.time == 31.5
        assert Sidecar.from_json(m.sidecar) == sidecar
    finally:
        agent.close()
        gcs.close()


def test_a_sidecar_lost_on_the_bus_is_sent_again_until_the_ground_station_has_it():
    """The first put is lost for sure: it goes through a router the ground station is not on (an
    agent whose link to the ground station's router is down). Once the agent's bus reaches the
    ground station's router again, the Outbox's next due flush sends the sidecar again, and it
    arrives; a flush before it is due sends nothing."""
    hub, cfg = open_hub()
    other, other_cfg = open_hub()
    gcs = Bus(hub, name="gcs")
    agent = Bus.open(BusConfig.client(cfg.endpoint), name="agent-4")
    cut_off = Bus.open(BusConfig.client(other_cfg.endpoint), name="agent-4-cut-off")
    w = [100.0]
    try:
        _, sidecar = px4_mission()
        inbox, _ = gcs.inbox(K.all_sidecars("m"), (MissionSidecar,))
        probe = Outbox(agent, "m", wall=lambda: 0.0)
        assert wait_until(lambda: (probe.sidecar(9, sidecar, 0.0), inbox.qsize() > 0)[1])   # subscription live
        out = Outbox(cut_off, "m", wall=lambda: w[0])
        out.sidecar(4, sidecar, 31.5)                        # to a router nobody of ours is on: lost
        out.bus = agent                                      # the agent's link is back
        out.flush()                                          # not due yet: nothing sent
        w[0] += RESEND_EVERY
        out.flush()
        heard = []

        def take():
            while inbox.qsize():
                heard.append(inbox.get_nowait()[1])
            return any(m.uav == 4 for m in heard)
        assert wait_until(take)
        got = [m for m in heard if m.uav == 4]
        assert len(got) == 1 and got[0].time == 31.5 and Sidecar.from_json(got[0].sidecar) == sidecar
    finally:
        cut_off.close()
        agent.close()
        gcs.close()
        other.close()
