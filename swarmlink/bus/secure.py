"""An authenticated Zenoh bus: mutual TLS and user/password on a router's listener, plus access control.

    d = generate("secure/", uavs=range(1, 11))        # CA, router + per-identity certificates, passwords
    router = open_router(d, "tls/127.0.0.1:7447")      # zenoh.Session in mode "router"
    s = open_client(d, "uav-3", "tls/127.0.0.1:7447")  # -> wrap in swarmlink.bus.Bus(s, name=...)

Identities (each a client certificate with that common name, and a user of that name with a random
password): `gcs` (the fleet runtime), `operator` (`swarm command`/`status`), `observer` (recorder,
`swarm status`: subscribe only), `uav-<k>` (the agent of UAV k).  The router (eclipse-zenoh 1.x,
checked with 1.10.2) refuses a session that fails TLS (no client certificate, another CA, plain TCP)
or the user/password handshake (unknown user, wrong password), and its access control (default deny,
ingress "put" checked per key expression; every identity may subscribe to swarm/** and receive):
  gcs        swarm/*/gcs/**                              (plans, commands, status, replies)
             swarm/*/uav/0/**, swarm/*/collab/request/0.$*, swarm/*/collab/award/0.$*
                                                         (it offers added targets to the swarm as UAV 0)
  operator   swarm/*/gcs/command/**
  uav-<k>    swarm/*/uav/<k>/**, swarm/*/collab/to/*/*/*/<k> (what it addresses to one peer: offers,
             declines, acks, and the copies of its requests and awards for the peers they name),
             swarm/*/collab/request/<k>.$*, swarm/*/collab/award/<k>.$* (request ids start "<k>."),
             swarm/*/collab/done/<k>.$* (its done/skipped reports: the key names the publisher)
  observer   nothing
and one more kind of message, the status question: every fixed identity may query swarm/*/gcs/status/**
and hear the reply; only gcs may declare the queryable there and reply (a forged status goes nowhere).
A subject matches on user name AND certificate common name, so a stolen password alone is not enough.
Why a directory of files: Zenoh reads certificates and the password dictionary from paths.
"""
from __future__ import annotations

import datetime
import ipaddress
import json
import os
import re
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from .config import BusConfigError

ENDPOINT = re.compile(r"^tls/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):(\d{1,5})$")
DEFAULT_SECURE_ROUTER = "tls/127.0.0.1:7447"
FIXED = ("gcs", "operator", "observer")
STATUS = "swarm/*/gcs/status/**"      # the run's status, published and served (groundstation.fleet.ops)
ALL = ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token",
       "declare_liveliness_subscriber", "liveliness_query"]


class SecureBusError(BusConfigError):
    """Certificates or credentials that cannot be created or used; the message is for the operator."""


@dataclass(frozen=True)
class Identity:
    name: str
    password: str
    cert: str
    key: str


@dataclass(frozen=True)
class SecureDir:
    root: Path

    @property
    def ca(self) -> Path:
        return self.root / "ca.pem"

    @property
    def users(self) -> Path:
        return self.root / "users.txt"

    def identity(self, name: str) -> Identity:
        path = self.root / "identities" / f"{name}.json"
        try:
            d = json.loads(path.read_text())
            return Identity(name, d["password"], str(self.root / d["cert"]), str(self.root / d["key"]))
        except FileNotFoundError:
            known = sorted(p.stem for p in (self.root / "identities").glob("*.json"))
            raise SecureBusError(f"{self.root}: no identity {name!r} (known: {', '.join(known) or 'none'})") from None
        except (OSError, ValueError, KeyError) as e:
            raise SecureBusError(f"{path}: unreadable identity: {e}") from None

    def uavs(self) -> list[int]:
        return sorted(int(p.stem[4:]) for p in (self.root / "identities").glob("uav-*.json") if p.stem[4:].isdigit())


def _private(path: Path, data: bytes) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, data)
    finally:
        os.close(fd)


DEFAULT_HOSTS = ("127.0.0.1", "localhost")


def _pem_key(k) -> bytes:
    from cryptography.hazmat.primitives import serialization
    return k.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                           serialization.NoEncryption())


def _leaf(d: SecureDir, ca, ca_key, name: str, server: bool, hosts: Iterable[str], start, end) -> tuple[str, str]:
    """A certificate for `name` signed by the CA; a server's names every host in its subjectAltName (an IP
    address as an IP entry, anything else as a DNS name: what a client's name check compares)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
    k = ec.generate_private_key(ec.SECP256R1())
    b = (x509.CertificateBuilder().subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
         .issuer_name(ca.subject).public_key(k.public_key()).serial_number(x509.random_serial_number())
         .not_valid_before(start).not_valid_after(end)
         .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
         .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH if server
                                               else ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False))
    if server:
        sans = []
        for h in dict.fromkeys(hosts):
            try:
                sans.append(x509.IPAddress(ipaddress.ip_address(h)))
            except ValueError:
                sans.append(x509.DNSName(h))
        b = b.add_extension(x509.SubjectAlternativeName(sans), critical=False)
    cert = b.sign(ca_key, hashes.SHA256())
    (d.root / f"{name}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    _private(d.root / f"{name}.key", _pem_key(k))
    return f"{name}.pem", f"{name}.key"


def check_host(h: str) -> str:
    """A name or address for the router's certificate: an IP address, or a DNS name."""
    try:
        return str(ipaddress.ip_address(h.strip("[]")))
    except ValueError:
        pass
    if not re.fullmatch(r"(?=.{1,253}$)[A-Za-z0-9_]([A-Za-z0-9_-]{0,62})(\.[A-Za-z0-9_]([A-Za-z0-9_-]{0,62}))*\.?", h):
        raise SecureBusError(f"--host {h!r}: expected a host name or an IP address")
    return h.rstrip(".").lower()


def router_hosts(d: SecureDir) -> list[str]:
    """The names and addresses the router's certificate holds (what clients may connect to it by)."""
    from cryptography import x509
    try:
        cert = x509.load_pem_x509_certificate((d.root / "router.pem").read_bytes())
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except (OSError, ValueError, x509.ExtensionNotFound) as e:
        raise SecureBusError(f"{d.root}/router.pem: unreadable router certificate: {e}") from None
    return [str(v) for v in san.get_values_for_type(x509.IPAddress)] + san.get_values_for_type(x509.DNSName)


def add_router_hosts(d: SecureDir, hosts: Iterable[str], days: int = 365) -> list[str]:
    """Re-issue the router's certificate (same CA) so that it also names `hosts`; the new host list.
    Nothing is written when it names them already. Needs the CA's key (ca.key) in the directory."""
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization
    have = router_hosts(d)
    want = list(dict.fromkeys([*have, *(check_host(h) for h in hosts)]))
    if set(want) == set(have):
        return have
    try:
        ca = x509.load_pem_x509_certificate(d.ca.read_bytes())
        ca_key = serialization.load_pem_private_key((d.root / "ca.key").read_bytes(), password=None)
    except (OSError, ValueError) as e:
        raise SecureBusError(f"{d.root}: cannot re-issue the router certificate for {', '.join(want)} without the "
                             f"CA key: {e}") from None
    now = datetime.datetime.now(datetime.timezone.utc)
    _leaf(d, ca, ca_key, "router", True, want, now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days))
    return router_hosts(d)


def generate(root: str | os.PathLike, uavs: Iterable[int], *, hosts: Iterable[str] = DEFAULT_HOSTS,
             days: int = 365, force: bool = False) -> SecureDir:
    """A self-signed CA, the router's server certificate (for `hosts`), one client certificate and password
    per identity, the router's password dictionary. Private keys and passwords are written mode 0600."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    d = SecureDir(Path(root))
    if d.ca.exists() and not force:
        raise SecureBusError(f"{d.ca} exists (refusing to replace a CA; use another directory or --force)")
    uav_ids = sorted({int(u) for u in uavs})
    if any(not 1 <= u <= 255 for u in uav_ids):
        raise SecureBusError("UAV ids must be 1..255")
    hosts = [check_host(h) for h in hosts]
    (d.root / "identities").mkdir(parents=True, exist_ok=True)
    os.chmod(d.root, 0o700)
    now = datetime.datetime.now(datetime.timezone.utc)
    start, end = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days)

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "swarm-bridge bus CA")])
    ca = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name).public_key(ca_key.public_key())
          .serial_number(x509.random_serial_number()).not_valid_before(start).not_valid_after(end)
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                       content_commitment=False, key_encipherment=False, data_encipherment=False,
                                       key_agreement=False, encipher_only=False, decipher_only=False), critical=True)
          .sign(ca_key, hashes.SHA256()))
    d.ca.write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    _private(d.root / "ca.key", _pem_key(ca_key))
    _leaf(d, ca, ca_key, "router", True, hosts, start, end)
    users = []
    for name in [*FIXED, *(f"uav-{u}" for u in uav_ids)]:
        cert, key = _leaf(d, ca, ca_key, name, False, (), start, end)
        password = secrets.token_urlsafe(24)
        users.append(f"{name}:{password}")
        _private(d.root / "identities" / f"{name}.json",
                 json.dumps({"password": password, "cert": cert, "key": key}).encode())
    _private(d.users, ("\n".join(users) + "\n").encode())
    (d.root / "acl.json").write_text(json.dumps(access_control(uav_ids), indent=1))
    return d


def access_control(uavs: Iterable[int]) -> dict:
    """The router's `access_control` section: default deny, puts allowed per identity (module docstring)."""
    def rule(rid, keys, messages=("put", "delete"), flows=("ingress",)):
        return {"id": rid, "messages": list(messages), "flows": list(flows), "permission": "allow",
                "key_exprs": list(keys)}
    subjects = [{"id": n, "usernames": [n], "cert_common_names": [n]} for n in FIXED]
    rules = [rule("listen", ["swarm/**"], messages=("declare_subscriber",)),
             rule("receive", ["swarm/**"], messages=("put", "delete"), flows=("egress",)),
             rule("gcs", ["swarm/*/gcs/**", "swarm/*/uav/0/**", "swarm/*/collab/request/0.$*",
                          "swarm/*/collab/award/0.$*"]),
             rule("operator", ["swarm/*/gcs/command/**"]),
             # the run's last status, served to a get (`swarm status`): anyone may ask, only gcs answers
             rule("ask_status", [STATUS], messages=("query",), flows=("ingress",)),
             rule("hear_status", [STATUS], messages=("reply",), flows=("egress",)),
             rule("serve_status", [STATUS], messages=("declare_queryable", "reply"), flows=("ingress",)),
             rule("asked_status", [STATUS], messages=("query",), flows=("egress",))]
    policies = [{"rules": ["listen", "receive", "ask_status", "hear_status"], "subjects": [*FIXED]},
                {"rules": ["gcs", "serve_status", "asked_status"], "subjects": ["gcs"]},
                {"rules": ["operator"], "subjects": ["operator"]}]
    for u in uavs:
        n = f"uav-{u}"
        subjects.append({"id": n, "usernames": [n], "cert_common_names": [n]})
        rules.append(rule(n, [f"swarm/*/uav/{u}/**", f"swarm/*/collab/to/*/*/*/{u}",
                              f"swarm/*/collab/request/{u}.$*", f"swarm/*/collab/award/{u}.$*",
                              f"swarm/*/collab/done/{u}.$*"]))
        policies.append({"rules": ["listen", "receive", n], "subjects": [n]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def check_endpoint(ep: str) -> str:
    m = ENDPOINT.match(ep or "")
    if not m or not 0 < int(m.group(2)) <= 65535:
        raise SecureBusError(f"bad secure Zenoh endpoint {ep!r}: expected tls/HOST:PORT, e.g. {DEFAULT_SECURE_ROUTER}")
    return ep


def _base(mode: str):
    import zenoh
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/gossip/enabled", "false")
    return c


def router_config(d: SecureDir, listen: str = DEFAULT_SECURE_ROUTER):
    c = _base("router")
    c.insert_json5("listen/endpoints", json.dumps([check_endpoint(listen)]))
    c.insert_json5("connect/endpoints", "[]")
    c.insert_json5("transport/link/tls", json.dumps({
        "root_ca_certificate": str(d.ca), "listen_certificate": str(d.root / "router.pem"),
        "listen_private_key": str(d.root / "router.key"), "enable_mtls": True}))
    router_pw = secrets.token_urlsafe(24)        # the router never connects out: its own password is unused
    c.insert_json5("transport/auth/usrpwd", json.dumps({"user": "router", "password": router_pw,
                                                        "dictionary_file": str(d.users)}))
    c.insert_json5("access_control", json.dumps(access_control(d.uavs())))
    return c


def client_config(d: SecureDir, identity: str, connect: str, timeout_ms: int = 5000):
    ident = d.identity(identity)
    c = _base("client")
    c.insert_json5("connect/endpoints", json.dumps([check_endpoint(connect)]))
    c.insert_json5("listen/endpoints", "[]")
    c.insert_json5("connect/timeout_ms", str(int(timeout_ms)))
    c.insert_json5("connect/exit_on_failure", "true")
    c.insert_json5("transport/link/tls", json.dumps({
        "root_ca_certificate": str(d.ca), "enable_mtls": True, "connect_certificate": ident.cert,
        "connect_private_key": ident.key, "verify_name_on_connect": True}))
    c.insert_json5("transport/auth/usrpwd", json.dumps({"user": ident.name, "password": ident.password}))
    return c


def _open(config, what: str):
    import zenoh
    try:
        return zenoh.open(config)
    except Exception as e:  # noqa: BLE001  zenoh.ZError: one operator-facing line
        reason = re.sub(r"\s*at \S+\.rs:\d+\.?", "", str(e)).strip()
        raise SecureBusError(f"cannot open {what}: {reason} (TLS or user/password refused, or nobody listening)") \
            from None


def open_router(root: str | os.PathLike | SecureDir, listen: str = DEFAULT_SECURE_ROUTER):
    d = root if isinstance(root, SecureDir) else SecureDir(Path(root))
    if not d.ca.exists():
        raise SecureBusError(f"{d.root}: no ca.pem (create it with `swarm router --secure {d.root}`)")
    return _open(router_config(d, listen), f"a secure Zenoh router on {listen}")


def open_client(root: str | os.PathLike | SecureDir, identity: str, connect: str = DEFAULT_SECURE_ROUTER,
                timeout_ms: int = 5000):
    d = root if isinstance(root, SecureDir) else SecureDir(Path(root))
    return _open(client_config(d, identity, connect, timeout_ms),
                 f"a secure Zenoh session as {identity!r} to {connect}")


def how_to_connect(d: SecureDir, endpoint: str) -> str:
    """What `swarm router --secure` prints: which identity each process uses and how it opens the bus."""
    uavs = d.uavs()
    span = f"uav-{uavs[0]}..uav-{uavs[-1]}" if uavs else "(no UAV identities)"
    return "\n".join([
        f"secure Zenoh router on {endpoint} (mutual TLS + user/password + access control)",
        f"  credentials in {d.root}: ca.pem, <identity>.pem/.key, identities/<identity>.json (keep them 0600)",
        f"  the router's certificate names {', '.join(router_hosts(d))}: other machines connect by one of them "
        "(`swarm router --host NAME` adds more)",
        f"  identities: gcs (plans, commands), operator (commands), observer (read only), {span}",
        "  each process opens its session with (Python):",
        "    from swarmlink.bus import Bus; from swarmlink.bus.secure import open_client",
        f"    bus = Bus(open_client({str(d.root)!r}, 'uav-1', {endpoint!r}), name='agent-1')",
        f"  the ground station uses identity 'gcs', `swarm status` 'observer'; copy {d.root}/ca.pem and only",
        "  that process's identity files to each machine; keep ca.key offline (it can issue identities).",
    ])


def prepare(root: str | os.PathLike, uavs: int = 10, hosts: Iterable[str] = ()) -> tuple[SecureDir, bool]:
    """(directory, created): reuse the credentials in `root`, or create them for UAVs 1..uavs. The router's
    certificate names 127.0.0.1, localhost and `hosts` (an existing one is re-issued to add missing hosts)."""
    d = SecureDir(Path(root))
    if d.ca.exists():
        if hosts:
            add_router_hosts(d, hosts)
        return d, False
    return generate(d.root, range(1, uavs + 1), hosts=[*DEFAULT_HOSTS, *hosts]), True


def listen_host(listen: str) -> str | None:
    """The host of a tls/HOST:PORT endpoint when clients can reach it by that (not 0.0.0.0 / ::)."""
    m = ENDPOINT.match(listen or "")
    if not m:
        return None
    h = m.group(1).strip("[]")
    return None if h in ("0.0.0.0", "::") else h


def secure_listen(listen: str) -> str:
    """`swarm router --listen` given as tcp/HOST:PORT becomes tls/HOST:PORT under --secure."""
    return check_endpoint("tls/" + listen[4:] if listen.startswith("tcp/") else listen)
