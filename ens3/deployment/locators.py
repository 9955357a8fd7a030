"""Where a zenoh endpoint points: loopback or not, decided by the address, never by spelling.

An endpoint is ``PROTO/ADDRESS[?METADATA][#CONFIG]`` and, for the network protocols, the
address is ``HOST:PORT``, ``[IPV6]:PORT``, or a host without a port. The host is loopback
only if it is a literal loopback address (127.0.0.0/8, ::1, or an IPv4-mapped 127.x) or a name
every address of which is one (resolved with a short timeout: a name that does not resolve,
or not in time, is not loopback). So ``tcp/127.example.net:7447`` and
``tcp/localhost.example.com:7447`` are what they are — names somebody else's DNS answers
for — while ``tcp/localhost:7447`` and ``tcp/[::1]:7447`` stay local. A Unix socket is local
by nature. Everything else (an unknown protocol, an empty host, garbage) is not loopback.
"""

from __future__ import annotations

import functools
import ipaddress
import socket
import threading

RESOLVE_TIMEOUT_S = 1.0
LOCAL_PROTOCOLS = ("unixsock-stream", "unixpipe")  # never leave this host
NETWORK_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")


def host_of(endpoint: str) -> str | None:
    """The host an endpoint names (lower case, no brackets, no trailing dot), None if it has
    no network host (a local socket, an unknown protocol, no host at all)."""
    proto, sep, address = endpoint.strip().partition("/")
    if not sep or proto.lower() not in NETWORK_PROTOCOLS:
        return None
    address = address.split("#", 1)[0].split("?", 1)[0]
    if address.startswith("["):
        host, close, _ = address[1:].partition("]")
        if not close:
            return None
    elif address.count(":") > 1:  # a bare IPv6 address (zenoh wants brackets; be strict)
        host = address
    else:
        host = address.partition(":")[0]
    host = host.strip().lower().rstrip(".")
    return host or None


def _literal(host: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address | None:
    try:
        return ipaddress.ip_address(host.split("%", 1)[0])  # an IPv6 zone names no host
    except ValueError:
        return None


def _loopback_ip(ip: ipaddress.IPv4Address | ipaddress.IPv6Address) -> bool:
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        return ip.ipv4_mapped.is_loopback
    return ip.is_loopback


@functools.lru_cache(maxsize=256)
def resolves_to_loopback(host: str, timeout: float = RESOLVE_TIMEOUT_S) -> bool:
    """True if ``host`` resolves, within ``timeout``, to loopback addresses only."""
    found: list[set[str]] = []

    def resolve() -> None:
        try:
            found.append({str(info[4][0]) for info in socket.getaddrinfo(host, None)})
        except (OSError, UnicodeError):
            found.append(set())

    # getaddrinfo has no timeout of its own; a resolver that hangs must not hang the command
    worker = threading.Thread(target=resolve, daemon=True, name="ens3-resolve")
    worker.start()
    worker.join(timeout)
    if not found or not found[0]:
        return False
    ips = [_literal(a) for a in found[0]]
    return all(ip is not None and _loopback_ip(ip) for ip in ips)


def is_loopback(endpoint: str) -> bool:
    """True if ``endpoint`` can only reach this host (module docstring)."""
    proto = endpoint.strip().partition("/")[0].lower()
    if proto in LOCAL_PROTOCOLS:
        return True
    host = host_of(endpoint)
    if host is None:
        return False
    ip = _literal(host)
    if ip is not None:
        return _loopback_ip(ip)
    return resolves_to_loopback(host)
