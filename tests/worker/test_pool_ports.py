"""The loopback port a local coordinator listens on: free, and outside the kernel's ephemeral
range, where another process's outgoing connection could take it before zenoh binds it."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from ens3.worker import pool


def test_the_port_is_free_and_outside_the_ephemeral_range() -> None:
    """Every pick binds, and none falls in the range the kernel hands out itself."""
    low, high = pool._ephemeral_range()
    for _ in range(50):
        port = pool.free_loopback_port()
        assert not low <= port <= high and 10000 <= port <= 65535
        with socket.socket() as s:
            s.bind(("127.0.0.1", port))


def test_the_range_is_read_from_the_kernel(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A narrowed ephemeral range moves the picks; an unreadable file means Linux's default."""
    ranges = tmp_path / "range"
    ranges.write_text("20000\t65535\n")
    monkeypatch.setattr(pool, "EPHEMERAL", ranges)
    assert pool._ephemeral_range() == (20000, 65535)
    assert all(10000 <= pool.free_loopback_port() < 20000 for _ in range(20))
    ranges.write_text("garbage")
    assert pool._ephemeral_range() == (32768, 60999)


def test_no_room_outside_the_range_falls_back_to_the_kernel(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A range covering every port leaves bind(0), which still gives a free port."""
    ranges = tmp_path / "range"
    ranges.write_text("1024 65535")
    monkeypatch.setattr(pool, "EPHEMERAL", ranges)
    port = pool.free_loopback_port()
    assert 1024 <= port <= 65535  # the kernel's own pick, never port 0
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))


def test_a_taken_port_is_skipped(monkeypatch: pytest.MonkeyPatch) -> None:
    """A port someone listens on is never returned: drawn twice, the picker draws again."""
    real = pool.random.SystemRandom.randrange
    draws: list[int] = []

    def rigged(self: object, a: int, b: int) -> int:
        draws.append(busy if len(draws) < 2 else real(self, a, b))  # type: ignore[arg-type]
        return draws[-1]

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", pool.free_loopback_port()))
        taken.listen(1)
        busy = taken.getsockname()[1]
        monkeypatch.setattr(pool.random.SystemRandom, "randrange", rigged)
        port = pool.free_loopback_port()
    assert draws[:2] == [busy, busy] and len(draws) >= 3 and port == draws[-1] != busy
