"""Hosts for a cluster test: network namespaces on one LAN, each with its own files, and TLS certificates.

:class:`Lan` makes a network namespace holding a bridge (the LAN, ``10.A.B.0/24`` with ``A.B`` chosen
per run) and, per host, a namespace of its own joined to the bridge by a veth pair, with one address;
the test process (the client) joins it by one veth end in this namespace. No route leads anywhere else.
A host's processes start under ``unshare -m``: its own folder bound over ``/tmp`` (``TMPDIR``,
``HOME``, Dask's scratch), a tmpfs over ``/dev/shm``, and the client's folders hidden under tmpfs, so a
host reads no file of the client's but the installed project. Everything is removed by
:meth:`Lan.close` (processes by their session's id, then the namespaces and the link), also when the
test failed. Names carry a per-run token: runs in parallel do not collide.

:func:`make_ca` and :func:`issue` write a CA and certificates signed by it (``cryptography``), with
the host's address as subject alternative name.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
import secrets
import signal
import subprocess
import time
from pathlib import Path

TIERS = {"cluster"}
IP = "/usr/sbin/ip" if Path("/usr/sbin/ip").exists() else "ip"


def _ip(*args: str, check=True) -> subprocess.CompletedProcess:
    p = subprocess.run([IP, *args], capture_output=True, text=True, timeout=30)
    if check and p.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {p.stderr.strip()}")
    return p


def _free_subnet() -> str:
    """``10.A.B`` whose /24 no route of this namespace covers."""
    used = _ip("-4", "route", "show").stdout
    for _ in range(200):
        prefix = f"10.{secrets.choice(range(200, 250))}.{secrets.choice(range(1, 250))}"
        if f"{prefix}." not in used:
            return prefix
    raise RuntimeError("no free 10.x.y.0/24 subnet")


class Lan:
    """The LAN and its hosts (module doc); ``with Lan(folder) as lan: lan.add_host("sched")``."""

    def __init__(self, folder: Path, hide: tuple = ()):
        self.folder = Path(folder)
        self.token = secrets.token_hex(3)
        self.prefix = _free_subnet()
        self.hide = [Path(h) for h in hide]  # the client's folders, hidden from every host
        self.lan = f"pa-{self.token}-lan"
        self.link = f"pa{self.token}c"  # this namespace's end (at most 15 characters)
        self.namespaces: list[str] = []
        self.hosts: dict[str, dict] = {}
        self.procs: list[subprocess.Popen] = []
        self.client_ip = f"{self.prefix}.254"

    def __enter__(self):
        try:
            self._make_lan()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def _make_lan(self):
        _ip("netns", "add", self.lan)
        self.namespaces.append(self.lan)
        _ip("-n", self.lan, "link", "add", "br0", "type", "bridge")
        _ip("-n", self.lan, "link", "set", "br0", "up")
        _ip("link", "add", self.link, "type", "veth", "peer", "name", "client", "netns", self.lan)
        _ip("-n", self.lan, "link", "set", "client", "master", "br0", "up")
        _ip("addr", "add", f"{self.client_ip}/24", "dev", self.link)
        _ip("link", "set", self.link, "up")

    def add_host(self, name: str) -> dict:
        """A host: its namespace, address and private folder."""
        n = len(self.hosts) + 1
        ns = f"pa-{self.token}-{name}"
        _ip("netns", "add", ns)
        self.namespaces.append(ns)
        _ip("-n", ns, "link", "set", "lo", "up")
        _ip("-n", self.lan, "link", "add", f"h{n}", "type", "veth", "peer", "name", "eth0", "netns", ns)
        _ip("-n", self.lan, "link", "set", f"h{n}", "master", "br0", "up")
        addr = f"{self.prefix}.{n}"
        _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", "eth0")
        _ip("-n", ns, "link", "set", "eth0", "up")
        folder = self.folder / "hosts" / name
        folder.mkdir(parents=True)
        self.hosts[name] = {"ns": ns, "ip": addr, "folder": folder}
        return self.hosts[name]

    def start(self, name: str, argv: list, log: Path, env: dict | None = None) -> subprocess.Popen:
        """``argv`` on host ``name``, its own session (its PID is the program's: every step execs).
        Inside, the host's folder is ``/tmp``."""
        h = self.hosts[name]
        hide = " ".join(f'[ -d "{d}" ] && mount -t tmpfs -o size=1m,mode=700 tmpfs "{d}";' for d in self.hide)
        script = (f'set -e; mount --make-rprivate /; mount --bind "$0" /tmp; '
                  f'mount -t tmpfs -o size=256m,mode=1777 tmpfs /dev/shm; {hide} cd /tmp; exec "$@"')
        e = dict(env or os.environ)
        e.update(TMPDIR="/tmp", HOME="/tmp")
        e.pop("PHONG_APPROX_SCHEDULER", None)
        out = open(log, "w")
        p = subprocess.Popen([IP, "netns", "exec", h["ns"], "unshare", "-m", "sh", "-c", script, str(h["folder"]),
                              *map(str, argv)], stdout=out, stderr=subprocess.STDOUT, env=e, cwd="/",
                             start_new_session=True)
        out.close()
        self.procs.append(p)
        return p

    def close(self):
        for p in self.procs:
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                pass
        # a killed worker's children (its bpy host) leave by themselves; a namespace is only gone
        # once no process is in it
        deadline = time.monotonic() + 30
        for ns in self.namespaces:
            while time.monotonic() < deadline:
                pids = _ip("netns", "pids", ns, check=False).stdout.split()
                if not pids:
                    break
                for pid in pids:
                    try:
                        os.kill(int(pid), signal.SIGKILL)
                    except (ProcessLookupError, ValueError):
                        pass
                time.sleep(0.2)
        _ip("link", "del", self.link, check=False)
        for ns in reversed(self.namespaces):
            _ip("netns", "del", ns, check=False)
        self.namespaces.clear()


# --- certificates ---------------------------------------------------------------------------------

def _key():
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.generate_private_key(ec.SECP256R1())


def _write(folder: Path, name: str, cert, key) -> dict:
    from cryptography.hazmat.primitives import serialization

    folder.mkdir(parents=True, exist_ok=True)
    c, k = folder / f"{name}.pem", folder / f"{name}.key"
    c.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    k.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                    serialization.NoEncryption()))
    k.chmod(0o600)
    return {"cert": c, "key": k}


def _builder(subject, issuer, public_key, days=2):
    from cryptography import x509

    now = datetime.datetime.now(datetime.UTC)
    return (x509.CertificateBuilder().subject_name(subject).issuer_name(issuer).public_key(public_key)
            .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=days)))


def make_ca(folder: Path, name: str) -> dict:
    """A self-signed CA: ``{"cert", "key"}`` paths, and its objects (``_cert``, ``_key``) to sign with."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import NameOID

    key = _key()
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    cert = (_builder(subject, subject, key.public_key())
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                         content_commitment=False, key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False, decipher_only=False), critical=True)
            .sign(key, hashes.SHA256()))
    return {**_write(Path(folder), name, cert, key), "_cert": cert, "_key": key}


def issue(ca: dict, folder: Path, name: str, ip: str | None = None) -> dict:
    """A key and a certificate for ``name`` signed by ``ca`` (server and client use), ``ip`` its SAN."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    key = _key()
    b = (_builder(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]), ca["_cert"].subject, key.public_key())
         .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
         .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                        critical=False))
    if ip:
        b = b.add_extension(x509.SubjectAlternativeName([x509.IPAddress(ipaddress.ip_address(ip))]), critical=False)
    return _write(Path(folder), name, b.sign(ca["_key"], hashes.SHA256()), key)
