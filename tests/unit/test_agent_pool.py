"""vehicle_agent.pool over a real loopback Zenoh hub: SharedInboxes declares one subscriber per key
expression (per-agent inboxes share one `P/*/**`) and hands each agent only its own messages;
AgentPool steps an agent when its socket has data or its inbox has mail, not by spinning."""
from __future__ import annotations

import socket
import time

import pytest

from swarmlink import bus_keys as K
from swarmlink.bus import Bus
from swarmlink.bus_config import open_hub
from swarmlink.bus_messages import GcsPlan, UavState
from vehicle_agent.pool import AgentPool, SharedInboxes

TIMEOUT = 15.0          # safety net only: loopback delivery takes well under a millisecond


def wait_until(pred, timeout=TIMEOUT):
    end = time.monotonic() + timeout
    while not pred() and time.monotonic() < end:
        time.sleep(0.01)
    return pred()


def drain(q):
    out = []
    while not q.empty():
        out.append(q.get_nowait())
    return out


@pytest.fixture
def hub():
    session, _ = open_hub()
    yield session
    session.close()


def test_each_agent_gets_its_own_and_the_shared_messages_from_one_subscriber_per_key(hub):
    shared, gcs = SharedInboxes(hub), Bus(hub, owns_session=False, name="gcs")
    buses = {u: shared.bus(f"agent-{u}") for u in (1, 2, 3)}
    inbox = {u: b.inbox(K.collab_inbox("m", u))[0] for u, b in buses.items()}
    plans = {u: b.inbox(K.gcs("m", "plan"), (GcsPlan,))[0] for u, b in buses.items()}
    assert len(shared._groups) == 2                       # not 6 subscribers: one per key expression
    offer = UavState(uav=3, time=1.0, position=(0.0, 0.0, 0.0), mode="normal")
    gcs.publish(K.collab_to("m", 2, "offer", "1.a.1", 3), offer)
    gcs.publish(K.gcs("m", "plan"), GcsPlan(plan={"x": 1}))
    gcs.publish(K.gcs("m", "plan"), offer)                 # wrong type for that inbox: not delivered
    assert wait_until(lambda: all(p.qsize() >= 1 for p in plans.values()) and inbox[2].qsize() >= 1)
    time.sleep(0.1)
    assert [m for _, m in drain(inbox[2])] == [offer]
    assert drain(inbox[1]) == [] and drain(inbox[3]) == []
    assert all([m for _, m in drain(p)] == [GcsPlan(plan={"x": 1})] for p in plans.values())

    buses[2].close()                                       # a lost vehicle's agent leaves the fan-out
    gcs.publish(K.gcs("m", "plan"), GcsPlan(plan={"x": 2}))
    assert wait_until(lambda: plans[1].qsize() == 1 and plans[3].qsize() == 1)
    assert plans[2].qsize() == 0
    for b in buses.values():
        b.close()
    assert shared._groups == {}
    shared.close()


class FakeAgent:
    """What the pool needs of a VehicleAgent: step(wait), its connection's socket, its bus and queues."""

    class _Conn:
        def __init__(self, sock):
            self.conn = type("C", (), {"fd": sock.fileno()})()

    def __init__(self, uav, bus):
        self.uav, self.errors, self.bus, self.steps = uav, 0, bus, 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.conn = self._Conn(self.sock)
        q, _ = bus.inbox(K.collab_inbox("m", uav))
        self._queues = (q,)

    def step(self, wait):
        self.steps += 1
        try:
            while self.sock.recv(2048):
                pass
        except BlockingIOError:
            pass
        for q in self._queues:
            drain(q)

    def stop(self):
        self.sock.close()


def test_pool_steps_an_agent_on_its_socket_and_on_its_mail_not_otherwise(hub):
    shared, gcs = SharedInboxes(hub), Bus(hub, owns_session=False, name="gcs")
    agents = [FakeAgent(u, shared.bus(f"agent-{u}")) for u in (1, 2)]
    pool = AgentPool(agents, period=3600.0).start()       # one sweep at start, then only on events
    try:
        assert wait_until(lambda: pool.sweeps == 1 and all(a.steps == 1 for a in agents))
        out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        out.sendto(b"frame", agents[0].sock.getsockname())
        out.close()
        assert wait_until(lambda: agents[0].steps >= 2)
        gcs.publish(K.collab_to("m", 2, "ack", "1.a.1", 1), UavState(uav=1, time=0.0, position=(0, 0, 0),
                                                                      mode="normal"))
        assert wait_until(lambda: agents[1].steps >= 2)
        time.sleep(0.2)
        assert agents[0].steps == 2 and agents[1].steps == 2 and pool.sweeps == 1   # asleep in between
    finally:
        pool.stop()
        for a in agents:
            a.bus.close()
        shared.close()
