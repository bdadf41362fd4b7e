"""The authenticated bus over real Zenoh sessions on 127.0.0.1: sessions without the right TLS client
certificate or password are refused; the access control lets only the ground station publish plans and
commands, and an agent publish only under its own UAV's keys."""
import os
import queue
import stat
import time

import pytest

from swarmlink.bus import keys as bus_keys
from swarmlink.bus import Bus
from secure_router import open_free_router
from swarmlink.bus.config import free_port
from swarmlink.bus.messages import GcsCommand, GcsPlan, UavState
from swarmlink.bus.secure import SecureBusError, SecureDir, generate, open_client

MISSION = "sec"


@pytest.fixture(scope="module")
def secure(tmp_path_factory):
    d = generate(tmp_path_factory.mktemp("pki"), uavs=[1, 2])
    router, ep = open_free_router(d)
    observer = Bus(open_client(d, "observer", ep), name="observer")
    q, _ = observer.inbox(f"swarm/{MISSION}/**", None)
    try:
        yield d, ep, observer, q
    finally:
        observer.close()
        router.close()


def state(uav: int) -> UavState:
    return UavState(uav=uav, time=1.0, position=(0.0, 0.0, 30.0), mode="normal", seq=1)


def received(q, key: str, within: float = 1.5) -> bool:
    end = time.monotonic() + within
    while time.monotonic() < end:
        try:
            k, _ = q.get(timeout=0.1)
        except queue.Empty:
            continue
        if k == key:
            return True
    return False


def publish_as(d, ep, identity, key, msg) -> None:
    bus = Bus(open_client(d, identity, ep), name=identity)
    try:
        time.sleep(0.2)                                   # let the router learn the observer's interest
        bus.publish(key, msg)
        time.sleep(0.2)
    finally:
        bus.close()


def publish_all_as(d, ep, q, identity, keys, msg, until: set) -> list:
    """Publish msg on every key (in order) as `identity`; the keys the observer heard within 1 s, or
    until it heard all of `until` (the genuine ones, published after the forged ones)."""
    bus = Bus(open_client(d, identity, ep), name=identity)
    try:
        time.sleep(0.3)                                   # let the router learn the observer's interest
        for k in keys:
            bus.publish(k, msg)
        got: list = []
        end = time.monotonic() + 1.0
        while time.monotonic() < end and not until <= set(got):
            try:
                got.append(q.get(timeout=0.1)[0])
            except queue.Empty:
                pass
        return got
    finally:
        bus.close()


PLAN = bus_keys.gcs(MISSION, "plan")
CMD = bus_keys.gcs(MISSION, "command", 1)


def test_generated_files_are_private(secure):
    d = secure[0]
    assert stat.S_IMODE(os.stat(d.root).st_mode) == 0o700
    for p in [d.root / "ca.key", d.users, d.root / "uav-1.key", d.root / "identities" / "gcs.json"]:
        assert stat.S_IMODE(os.stat(p).st_mode) == 0o600, p
    with pytest.raises(SecureBusError, match="exists"):
        generate(d.root, uavs=[1])


def test_ground_station_publishes_plans_and_commands(secure):
    d, ep, _, q = secure
    publish_as(d, ep, "gcs", PLAN, GcsPlan(plan={"uav": 1}, time=0.0))
    assert received(q, PLAN)
    publish_as(d, ep, "operator", CMD, GcsCommand(uav=1, command="pause"))
    assert received(q, CMD)


def test_others_cannot_publish_plans_or_commands(secure):
    d, ep, _, q = secure
    buses = [Bus(open_client(d, who, ep), name=who) for who in ("uav-1", "uav-2", "observer", "operator")]
    try:
        time.sleep(0.3)
        for b in buses:
            b.publish(PLAN, GcsPlan(plan={"forged": b.name}, time=0.0))
            if b.name != "operator":
                b.publish(CMD, GcsCommand(uav=1, command="land"))
        got = []
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            try:
                got.append(q.get(timeout=0.1)[0])
            except queue.Empty:
                pass
        assert PLAN not in got and CMD not in got, got
    finally:
        for b in buses:
            b.close()


def test_agent_publishes_only_as_its_own_uav(secure):
    d, ep, _, q = secure
    own, other = bus_keys.uav_state(MISSION, 1), bus_keys.uav_state(MISSION, 2)
    publish_as(d, ep, "uav-1", other, state(2))
    publish_as(d, ep, "uav-1", own, state(1))
    got = []
    while own not in got:                                  # the genuine state, published after the forged one
        got.append(q.get(timeout=3)[0])
    assert other not in got and not received(q, other, 0.3)
    req_own = bus_keys.collab(MISSION, "request", "1.abc.1")
    req_other = bus_keys.collab(MISSION, "request", "2.abc.1")
    offer_other = bus_keys.collab_to(MISSION, 1, "offer", "1.abc.1", 2)       # an offer "from UAV 2"
    done_own, done_other = bus_keys.collab_done(MISSION, 1, 5), bus_keys.collab_done(MISSION, 2, 5)
    from swarmlink.collab.messages import HelpRequest
    msg = HelpRequest(req_id="2.abc.1", requester=2, target=5, activities=3, position=(0.0, 0.0, 30.0),
                      deadline=100.0, epoch=1)
    # requests and awards addressed to a candidate name their sender last, as offers do
    to_own = bus_keys.collab_to(MISSION, 3, "request", "1.abc.1", 1)
    to_other = bus_keys.collab_to(MISSION, 3, "award", "2.abc.1", 2)
    got = publish_all_as(d, ep, q, "uav-1", [req_other, offer_other, done_other, to_other, req_own, done_own, to_own],
                         msg, until={req_own, done_own, to_own})
    assert req_own in got and done_own in got and to_own in got, got
    assert req_other not in got and offer_other not in got and done_other not in got and to_other not in got, got


def test_ground_station_offers_as_requester_zero_only(secure):
    """`swarm target add` offers a target to the swarm as UAV 0: the gcs identity may request and award
    under id 0 and publish uav/0/**, but not as a UAV of the fleet."""
    d, ep, _, q = secure
    from swarmlink.collab.messages import HelpRequest
    msg = HelpRequest(req_id="0.gcs.1", requester=0, target=9, activities=3, position=(0.0, 0.0, 30.0),
                      deadline=100.0, epoch=1)
    req0, award0 = bus_keys.collab(MISSION, "request", "0.gcs.1"), bus_keys.collab(MISSION, "award", "0.gcs.1")
    forged = [bus_keys.collab(MISSION, "request", "1.gcs.1"), bus_keys.uav_state(MISSION, 1)]
    got = publish_all_as(d, ep, q, "gcs", [*forged, req0, award0], msg, until={req0, award0})
    assert req0 in got and award0 in got and not set(forged) & set(got), got


def test_unauthenticated_sessions_are_refused(secure, tmp_path):
    d, ep, _, _ = secure
    import json

    import zenoh
    # plain TCP to the TLS listener
    c = zenoh.Config()
    for k, v in [("mode", '"client"'), ("scouting/multicast/enabled", "false"), ("listen/endpoints", "[]"),
                 ("connect/endpoints", json.dumps([ep.replace("tls/", "tcp/")])), ("connect/timeout_ms", "1000"),
                 ("connect/exit_on_failure", "true")]:
        c.insert_json5(k, v)
    with pytest.raises(Exception):
        zenoh.open(c).close()
    # the right certificate with a wrong password
    ident = tmp_path / "wrong"
    (ident / "identities").mkdir(parents=True)
    for f in ["ca.pem", "uav-1.pem", "uav-1.key"]:
        (ident / f).write_bytes((d.root / f).read_bytes())
    (ident / "identities" / "uav-1.json").write_text(json.dumps({"password": "guess", "cert": "uav-1.pem",
                                                                 "key": "uav-1.key"}))
    with pytest.raises(SecureBusError):
        open_client(SecureDir(ident), "uav-1", ep, timeout_ms=1000).close()
    # the right password without a client certificate from our CA (another CA's)
    other = generate(tmp_path / "other", uavs=[1])
    (ident / "identities" / "uav-1.json").write_text((d.root / "identities" / "uav-1.json").read_text())
    for f in ["uav-1.pem", "uav-1.key"]:
        (ident / f).write_bytes((other.root / f).read_bytes())
    with pytest.raises(SecureBusError):
        open_client(SecureDir(ident), "uav-1", ep, timeout_ms=1000).close()


def test_password_of_one_identity_with_certificate_of_another(secure, tmp_path):
    """user 'gcs' (stolen password) on uav-1's certificate: the session opens, the ACL subject does not match."""
    d, ep, _, q = secure
    import json
    mixed = tmp_path / "mixed"
    (mixed / "identities").mkdir(parents=True)
    (mixed / "ca.pem").write_bytes(d.ca.read_bytes())
    for f in ["uav-1.pem", "uav-1.key"]:
        (mixed / f).write_bytes((d.root / f).read_bytes())
    gcs = json.loads((d.root / "identities" / "gcs.json").read_text())
    (mixed / "identities" / "gcs.json").write_text(json.dumps({**gcs, "cert": "uav-1.pem", "key": "uav-1.key"}))
    try:
        publish_as(SecureDir(mixed), ep, "gcs", PLAN, GcsPlan(plan={"mixed": True}, time=0.0))
    except SecureBusError:
        return                                             # refused outright: fine too
    publish_as(d, ep, "gcs", CMD, GcsCommand(uav=1, command="pause"))   # the real gcs, right after
    got = []
    while CMD not in got:
        got.append(q.get(timeout=3)[0])
    assert PLAN not in got


def test_swarm_router_secure_creates_credentials_and_serves(tmp_path):
    import signal
    import subprocess
    import sys
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "groundstation", "router", "--secure", str(tmp_path / "pki"),
                             "--uavs", "3", "--listen", f"tcp/127.0.0.1:{port}"],
                            stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        for line in proc.stderr:
            lines.append(line)
            if "listening on" in line:
                break
        text = "".join(lines)
        assert f"tls/127.0.0.1:{port}" in text and "uav-1..uav-3" in text and "open_client" in text
        d = SecureDir(tmp_path / "pki")
        assert d.uavs() == [1, 2, 3]
        for name in ("gcs", "uav-3"):
            assert d.identity(name).password not in text            # passwords are never printed
        open_client(d, "uav-3", f"tls/127.0.0.1:{port}").close()
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(10)
    assert proc.returncode == 0
