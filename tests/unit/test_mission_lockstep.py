"""Our client against our server in lockstep with fake time over a seeded faulty channel (drop, duplicate,
reorder both ways): transfers complete, and at no step is a partial mission stored."""
import random

import pytest

from swarmlink.mavlink.codec import over_the_wire
from swarmlink.mavlink.items import MissionItem, mavlink as M
from swarmlink.mavlink.mission_client import MissionClient
from swarmlink.mavlink.mission_server import MissionServer

GCS, VEH = (255, 190), (1, 1)


def items(n, tag=0, t=0):
    return [MissionItem(seq=k, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=16, x=470000000 + k * 10 + tag,
                        y=80000000, z=20.0 + tag, mission_type=t) for k in range(n)]


class Channel:
    """Delivers each message after a delay; drops, duplicates and reorders them, seeded."""

    def __init__(self, rng, loss, dup=0.05, jitter=0.004):
        self.rng, self.loss, self.dup, self.jitter = rng, loss, dup, jitter
        self.q = []

    def send(self, msg, src, now):
        copies = 0 if self.rng.random() < self.loss else (2 if self.rng.random() < self.dup else 1)
        for _ in range(copies):
            self.q.append((now + 0.001 + self.rng.random() * self.jitter, over_the_wire(msg, *src)))

    def due(self, now):
        ready = [m for t, m in self.q if t <= now]
        self.q = [(t, m) for t, m in self.q if t > now]
        return ready


def run(client, server, op, rng, loss, check=lambda: None, limit=120.0, dt=0.002):
    up, down = Channel(rng, loss), Channel(rng, loss)
    now = 0.0
    while not op.done and now < limit:
        for m in client.poll(now):
            up.send(m, GCS, now)
        for m in server.poll(now):
            down.send(m, VEH, now)
        for m in up.due(now):
            for r in server.handle(m, now):
                down.send(r, VEH, now)
            check()
        for m in down.due(now):
            for r in client.handle(m, now):
                up.send(r, GCS, now)
        now += dt
    return now


@pytest.mark.parametrize("seed", range(6))
def test_upload_download_under_30_percent_loss(seed):
    rng = random.Random(seed)
    srv = MissionServer(1, item_timeout=0.05, retries=20)
    old, new = tuple(items(100, tag=1)), tuple(items(100, tag=2))
    srv.load(0, old)
    cli = MissionClient(VEH, timeout=0.1, item_timeout=0.05, retries=20)

    def never_partial():
        assert srv.items() in (old, new)

    op = cli.upload(new)
    run(cli, srv, op, rng, 0.3, never_partial)
    assert op.result.ok, op.result
    assert srv.items() == new
    op = cli.download()
    run(cli, srv, op, rng, 0.3)
    assert op.result.ok and op.items == new


@pytest.mark.parametrize("seed", range(4))
def test_failed_upload_never_leaves_partial_mission(seed):
    rng = random.Random(100 + seed)
    srv = MissionServer(1, item_timeout=0.05, retries=2)
    old, new = tuple(items(30, tag=1)), tuple(items(30, tag=2))
    srv.load(0, old)
    cli = MissionClient(VEH, timeout=0.1, item_timeout=0.05, retries=2)
    op = cli.upload(new)
    run(cli, srv, op, rng, 0.6, lambda: None)
    assert op.done
    for t in range(200):  # let the server time out too
        srv.poll(1000 + t)
    assert srv.items() in (old, new)
    if op.result.ok:
        assert srv.items() == new


@pytest.mark.parametrize("t", [0, 1, 2])
def test_clean_roundtrip_each_type_and_clear(t):
    rng = random.Random(1)
    srv = MissionServer(1)
    cli = MissionClient(VEH)
    its = tuple(items(7, t=t))
    op = cli.upload(its, mission_type=t)
    run(cli, srv, op, rng, 0.0)
    assert op.result.ok and srv.items(t) == its
    op = cli.download(t)
    run(cli, srv, op, rng, 0.0)
    assert op.items == its
    op = cli.clear(t)
    run(cli, srv, op, rng, 0.0)
    assert op.result.ok and srv.items(t) == ()
