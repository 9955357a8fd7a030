"""Exposure decided by address (ens3/deployment/locators.py): an endpoint is loopback only if
its host is a literal loopback address or a name that resolves to loopback addresses only;
a name that does not resolve is not. The resolver is a fake here (a hostile DNS answers what
it likes); `localhost` goes through the real one."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from typing import Any

import pytest

from ens3.deployment import locators
from ens3.deployment.secrets import is_loopback

# what a DNS server answers (None: no such name); names not here go to the real resolver
FAKE_DNS: dict[str, list[str] | None] = {
    "127.example.net": ["203.0.113.7"],
    "localhost.example.com": ["203.0.113.8"],
    "127.0.0.1.nip.io": ["198.51.100.9"],  # a hostile wildcard DNS's answer
    "box.lan": ["127.0.0.1", "::1"],  # an honest name of this host
    "half.lan": ["127.0.0.1", "203.0.113.9"],  # one address elsewhere: not loopback
    "nowhere.invalid": None,
}


def fake_getaddrinfo(host: str, *args: Any, **kw: Any) -> list[Any]:
    if host.lower() not in FAKE_DNS:
        return real_getaddrinfo(host, *args, **kw)
    answer = FAKE_DNS[host.lower()]
    if answer is None:
        raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")
    return [(socket.AF_INET6 if ":" in a else socket.AF_INET, socket.SOCK_STREAM, 6, "",
             (a, 0)) for a in answer]


real_getaddrinfo = socket.getaddrinfo


@pytest.fixture
def dns(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """The fake DNS for this test (and the resolver's cache emptied before and after)."""
    locators.resolves_to_loopback.cache_clear()
    monkeypatch.setattr(socket, "getaddrinfo", fake_getaddrinfo)
    yield
    locators.resolves_to_loopback.cache_clear()


LOOPBACK = ["tcp/127.0.0.1:7447", "tcp/127.3.2.1:7447", "tcp/127.0.0.1", "tcp/[::1]:7447",
            "tcp/[::1]", "tcp/::1", "TCP/LOCALHOST:7447", "tcp/localhost", "tcp/localhost.:7447",
            "tcp/[::ffff:127.0.0.1]:7447", "tcp/127.0.0.1:7447#iface=lo",
            "tcp/127.0.0.1:7447?prio=1", "udp/127.0.0.1:7447", "tcp/box.lan:7447",
            "unixsock-stream//tmp/ens3.sock"]
ELSEWHERE = ["tcp/127.example.net:7447", "tcp/localhost.example.com:7447",
             "tcp/127.0.0.1.nip.io:7447", "TCP/127.EXAMPLE.NET:7447", "tcp/127.example.net",
             "tcp/[127.example.net]:7447", "tcp/[::1.example.net]:7447", "tcp/[::1:7447",
             "tcp/[2001:db8::1]:7447", "tcp/2001:db8::1", "tcp/[::ffff:203.0.113.7]:7447",
             "tcp/127.0.0.1@203.0.113.7:7447", "tcp/0.0.0.0:7447", "tcp/[::]:7447",
             "tcp/:7447", "tcp/", "tcp", "", "tcp/half.lan:7447", "tcp/nowhere.invalid:7447",
             "serial//dev/ttyUSB0", "tcp/localhost.localdomain.example.org:7447"]


@pytest.mark.parametrize("endpoint", LOOPBACK)
def test_loopback_addresses_and_names_resolving_only_to_loopback_are_loopback(
        dns: None, endpoint: str) -> None:
    """A literal loopback address in any spelling zenoh takes (brackets, no port, upper case,
    metadata), a name resolving to loopback addresses only, a Unix socket: loopback."""
    assert is_loopback(endpoint)


@pytest.mark.parametrize("endpoint", ELSEWHERE)
def test_names_that_look_local_are_judged_by_where_they_resolve(
        dns: None, endpoint: str) -> None:
    """A name spelled like a loopback address is what DNS says it is; one that does not
    resolve, or resolves to one address elsewhere, is not loopback; nor is the wildcard
    address, an empty host, garbage or an unknown protocol."""
    assert not is_loopback(endpoint)


def test_a_resolver_that_hangs_means_not_loopback(monkeypatch: pytest.MonkeyPatch) -> None:
    """getaddrinfo has no timeout: the answer is awaited a bounded time, then it is no."""
    import threading

    release = threading.Event()

    def hang(*args: Any, **kw: Any) -> list[Any]:
        release.wait(5)
        return [(socket.AF_INET, socket.SOCK_STREAM, 6, "", ("127.0.0.1", 0))]

    locators.resolves_to_loopback.cache_clear()
    monkeypatch.setattr(socket, "getaddrinfo", hang)
    try:
        assert not locators.resolves_to_loopback("slow.lan", timeout=0.05)
    finally:
        release.set()
        locators.resolves_to_loopback.cache_clear()
