"""The worker's manifest cache: each manifest fetched once while held, bounded, checked."""

from __future__ import annotations

import pytest

from ens3.common.errors import Ens3Error
from ens3.common.manifest import Manifest
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.worker.manifests import Manifests


def _by_steps(*steps: int) -> dict[str, Manifest]:
    world = load_world("simple")
    ms = [Manifest(worlds=[world], robot=RobotConfig(), task=TaskConfig(steps=s), steps=s)
          for s in steps]
    return {m.digest(): m for m in ms}


def test_fetched_once_then_held_least_recently_used_dropped() -> None:
    """A manifest is fetched once however many jobs name it; past ``entries`` the least
    recently used is dropped (and fetched again if named again)."""
    held = _by_steps(10, 20, 30)
    a, b, c = held
    asked: list[str] = []

    def fetch(digest: str) -> bytes:
        asked.append(digest)
        return held[digest].canonical()

    cache = Manifests(fetch, entries=2)
    assert [cache.get(d).steps for d in (a, a, b, a, c)] == [10, 10, 20, 10, 30]
    assert asked == [a, b, c] and len(cache) == 2
    cache.get(b)  # dropped for c (a was used after b)
    assert asked == [a, b, c, b]


def test_a_body_of_another_hash_is_refused_and_not_held() -> None:
    """A fetch answering with another manifest is refused, and nothing is cached for it."""
    held = _by_steps(10, 20)
    a, b = held
    cache = Manifests(lambda _d: held[b].canonical())
    with pytest.raises(Ens3Error, match="does not hash"):
        cache.get(a)
    assert len(cache) == 0
