"""Whether a ``--scheduler`` address carries tasks in the clear off this machine. No Dask.

Whoever can reach a Dask scheduler over plain TCP can send it pickles (code it runs) and read the
.blend files and images crossing the network. An unencrypted address (``tcp://``, ``ws://``, ``ucx://``, or one
without a scheme: Dask's default is tcp) whose host is not loopback is refused (:func:`refusal`: exit 2 before any work)
unless ``--insecure-transport``, which turns it into a warning on the first line
(:func:`plain_tcp_warning`). A host name counts as loopback only if every address it resolves to is
one; a name that does not resolve is not.
"""

from __future__ import annotations

import ipaddress
import socket

OPTION = "--insecure-transport"
UNENCRYPTED = "unencrypted: anyone who can reach it can run code; use tls://"


def scheme_and_host(address: str) -> tuple[str, str]:
    """(scheme, host) of a Dask address; no scheme is Dask's default, tcp."""
    scheme, sep, rest = address.partition("://")
    if not sep:
        scheme, rest = "tcp", address
    if rest.startswith("["):  # [IPv6] or [IPv6]:port
        host = rest[1:].partition("]")[0]
    else:
        host = rest.rsplit(":", 1)[0] if rest.count(":") == 1 else rest
    return scheme.lower(), host


def is_loopback(host: str) -> bool:
    """True if every address ``host`` names is a loopback one (127.0.0.0/8, ::1)."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(host, None)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(i[4][0].split("%")[0]).is_loopback for i in infos)


ENCRYPTED = ("tls", "wss", "inproc")  # Dask's schemes whose traffic is encrypted or never leaves the process


def plain_off_machine(address: str) -> bool:
    """True for an unencrypted address (tcp, ws, ucx, …: every scheme but :data:`ENCRYPTED`) whose host is
    not this machine's loopback."""
    scheme, host = scheme_and_host(address)
    return scheme not in ENCRYPTED and not is_loopback(host)


def plain_tcp_warning(address: str) -> str | None:
    """The warning for a ``--scheduler`` address that carries tasks unencrypted off this machine."""
    if plain_off_machine(address):
        return f"warning: --scheduler {address}: {UNENCRYPTED}"
    return None


def refusal(address: str, insecure: bool) -> str | None:
    """The usage error for such an address without ``--insecure-transport``, else None."""
    if insecure or not plain_off_machine(address):
        return None
    scheme = scheme_and_host(address)[0]
    kind = "plain TCP" if scheme == "tcp" else f"unencrypted {scheme}://"
    return (f"--scheduler {address}: {kind} to another machine is refused ({UNENCRYPTED}, and the "
            f".blend files and images cross the network in the clear). Start the scheduler and workers with "
            f"TLS and give a tls:// address (--tls-ca-file, --tls-cert, --tls-key), or pass {OPTION} "
            "to use it anyway")
