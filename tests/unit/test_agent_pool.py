"""vehicle_agent.pool over a real loopback Zenoh hub: SharedInboxes declares one subscriber per key
expression (per-agent inboxes share one `P/*/**`) and hands each agent only its own messages;
AgentPool steps an agent when its socket has data or its inbox has mail, not by spinning."""
from __future__ import annotations

import socket
import time

import pytest

from swarmlink.bus import keys as K
from swarmlink.bus import Bus
from swarmlink.bus.config import open_hub
from swarmlink.bus.messages import GcsPlan, UavState
from vehicle_agent.pool import AgentPool, SharedInboxes
from waiting import wait_until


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
    """What the pool needs of a VehicleAgent: step(wait, mail_only), has_mail(), its connection's socket and bus."""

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

    def step(self, wait, mail_only=False):
        self.steps += 1
        try:
            while self.sock.recv(2048):
                pass
        except BlockingIOError:
            pass
        for q in self._queues:
            drain(q)

    def has_mail(self):
        return any(not q.empty() for q in self._queues)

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


@pytest.fixture
def hub_at():
    session, cfg = open_hub()
    yield session, cfg.endpoint
    session.close()


def test_puts_on_the_shared_session_reach_its_inboxes_in_the_senders_thread_once_and_remote_ones_too(hub_at):
    """In-process hops skip Zenoh's delivery thread (SharedInboxes subscribes remote-only, every Bus on
    the session hands its puts over itself); a sample from another session still comes through Zenoh."""
    from swarmlink.bus.config import BusConfig, open_session

    hub, endpoint = hub_at
    shared, gcs = SharedInboxes(hub), Bus(hub, owns_session=False, name="gcs")
    a1, a2 = shared.bus("agent-1"), shared.bus("agent-2")
    inbox2, _ = a2.inbox(K.collab_inbox("m", 2))
    claims1, _ = a1.inbox(K.all_claims("m"), wake=False)
    woken = []
    a2.on_mail = woken.append
    a1.on_mail = woken.append
    offer = UavState(uav=1, time=1.0, position=(0.0, 0.0, 0.0), mode="normal")
    a1.publish(K.collab_to("m", 2, "offer", "1.a.1", 1), offer)
    assert [m for _, m in drain(inbox2)] == [offer] and woken == [a2]       # already there: no wait
    gcs.publish(K.collab_to("m", 2, "ack", "1.a.1", 1), offer)             # a plain Bus on the session too
    assert [m for _, m in drain(inbox2)] == [offer]
    a2.publish(K.uav_claims("m", 2), offer)
    assert claims1.qsize() == 1 and woken == [a2, a2]                       # queued, woke nobody

    other = Bus(open_session(BusConfig.client(endpoint)), name="remote")
    try:
        probe = UavState(uav=9, time=2.0, position=(0.0, 0.0, 0.0), mode="normal")
        assert wait_until(lambda: (other.publish(K.collab_to("m", 2, "ack", "9.a.1", 9), probe),
                                   inbox2.qsize() > 0)[1])                  # the hub routes to us now
        time.sleep(0.2)
        assert {m for _, m in drain(inbox2)} == {probe}
        other.publish(K.collab_to("m", 2, "ack", "9.a.2", 9), offer)
        assert wait_until(lambda: inbox2.qsize() > 0)
        gcs.publish(K.collab_to("m", 2, "ack", "1.a.2", 1), probe)
        time.sleep(0.2)
        assert [m for _, m in drain(inbox2)] == [offer, probe]               # each once
    finally:
        other.close()
    for b in (a1, a2):
        b.close()
    shared.close()


class ChatAgent(FakeAgent):
    """Answers every message in its inbox with one to `peer`, and records how the pool stepped it."""

    class _Outbox:
        def __init__(self):
            self.deferred, self.flushes = False, 0

        def flush(self):
            self.flushes += 1

    def __init__(self, uav, bus, peer, replies):
        super().__init__(uav, bus)
        self.peer, self.replies, self.heard, self.modes = peer, replies, [], []
        self.outbox = self._Outbox()

    def step(self, wait, mail_only=False):
        self.steps += 1
        self.modes.append(mail_only)
        for _, m in drain(self._queues[0]):
            self.heard.append(m.time)
            if m.time < self.replies:
                self.bus.publish(K.collab_to("m", self.peer, "ack", "1.a.1", self.uav),
                                 UavState(uav=self.uav, time=m.time + 1, position=(0, 0, 0), mode="normal"))


def test_pool_steps_again_an_agent_its_mail_reached_after_its_step_and_flushes_what_they_kept_back(hub):
    """A conversation between two agents of one pool runs to its end on one wake-up (no sweep in
    between: period 1 h): a requester answered by a peer stepped after it is stepped again."""
    shared, gcs = SharedInboxes(hub), Bus(hub, owns_session=False, name="gcs")
    a = ChatAgent(1, shared.bus("agent-1"), 2, replies=5)
    b = ChatAgent(2, shared.bus("agent-2"), 1, replies=5)
    pool = AgentPool([a, b], period=3600.0).start()
    try:
        assert wait_until(lambda: pool.sweeps == 1 and a.steps == 1 and b.steps == 1)
        assert a.outbox.deferred and b.outbox.deferred and a.outbox.flushes >= 1
        gcs.publish(K.collab_to("m", 1, "ack", "0.a.1", 0), UavState(uav=0, time=0.0, position=(0, 0, 0),
                                                                      mode="normal"))
        assert wait_until(lambda: len(a.heard) + len(b.heard) == 6)
        assert a.heard == [0.0, 2.0, 4.0] and b.heard == [1.0, 3.0, 5.0] and pool.sweeps == 1
        assert all(a.modes[1:]) and all(b.modes[1:])      # stepped for mail: mail_only
        assert wait_until(lambda: a.outbox.flushes >= 2 and b.outbox.flushes >= 2)
    finally:
        pool.stop()
        for x in (a, b):
            x.bus.close()
        shared.close()


class _HookedSocket:
    """The pool's wake-up socket, running `hook` once inside recv: mail arriving from another
    thread while the pool reads its wake-ups, at the worst moment, deterministically."""

    def __init__(self, sock, hook):
        self.sock, self.hook = sock, hook

    def fileno(self):
        return self.sock.fileno()

    def recv(self, n):
        hook, self.hook = self.hook, None
        if hook is not None:
            hook()
        return self.sock.recv(n)

    def close(self):
        self.sock.close()


def test_mail_arriving_while_the_pool_reads_its_wake_ups_still_wakes_it_for_the_next(hub):
    """A wake-up sent while the pool reads the earlier ones must not leave its flag set with no byte
    behind it: all later mail then waited for the next sweep (never, at period 1 h)."""
    shared, gcs = SharedInboxes(hub), Bus(hub, owns_session=False, name="gcs")
    agent = FakeAgent(1, shared.bus("agent-1"))
    got = []
    agent.step = lambda wait, mail_only=False: got.extend(m.time for _, m in drain(agent._queues[0]))
    pool = AgentPool([agent], period=3600.0)
    pool._wake_r = _HookedSocket(pool._wake_r, lambda: pool._mail(agent))
    pool.start()
    try:
        assert wait_until(lambda: pool.sweeps == 1)
        key = K.collab_to("m", 1, "ack", "2.a.1", 2)
        for t in (1.0, 2.0):
            gcs.publish(key, UavState(uav=2, time=t, position=(0, 0, 0), mode="normal"))
            assert wait_until(lambda: t in got, timeout=5.0), got
        assert pool.sweeps == 1
    finally:
        pool.stop()
        agent.bus.close()
        shared.close()
