"""Sealed suites: a test set no training stage or validation world may touch (docs/suites.md).

Which suites seal an experiment's worlds:

* every suite file its ``sealed = [...]`` list names (relative to the experiment; a campaign's
  own ``sealed`` list, relative to the campaign, is added for each of its arms) — listed means
  sealed for this experiment, whatever the file's own ``sealed`` flag says;
* every suite file with ``sealed = true`` under a ``suites/`` folder beside the experiment
  (any depth; a ``.toml`` there is a suite file when it has a ``criterion`` table — world files
  kept beside the suites are not).

A world is matched by its geometry (``ens3.common.suite.geometry_hash``: arena, walls,
obstacles, lamps, starts), never by its name or file: a sealed world copied, renamed, with its
keys reordered, is still refused.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ens3.common.errors import Ens3Error, parse_toml, read_text
from ens3.common.suite import Suite, geometry_hash, load_suite
from ens3.common.world import World

SUITES_DIR = "suites"
MAX_SUITE_FILES = 1000  # under one suites/ folder: a stray huge tree fails at once


@dataclass(frozen=True)
class SealedWorld:
    suite: str  # the suite file, as found
    world: str  # the world as the suite names it


def sealed_suites(base: Path, listed: Iterable[str | Path] = ()) -> list[tuple[Path, Suite]]:
    """The suites that seal worlds for an experiment in folder ``base``: ``listed`` (relative
    to ``base`` unless absolute) and the sealed suite files under ``base/suites``."""
    found: dict[Path, Suite] = {}
    for item in listed:
        p = Path(item) if Path(item).is_absolute() else base / item
        found.setdefault(p.resolve(), load_suite(p))
    for p in _suite_files(base / SUITES_DIR):
        if p.resolve() not in found:
            suite = load_suite(p)
            if suite.sealed:
                found[p.resolve()] = suite
    return sorted(found.items())


def _suite_files(folder: Path) -> list[Path]:
    if not folder.is_dir():
        return []
    files = sorted(folder.rglob("*.toml"))
    if len(files) > MAX_SUITE_FILES:
        raise Ens3Error(f"{folder}: {len(files)} .toml files; at most {MAX_SUITE_FILES} searched")
    return [p for p in files if _is_suite(p)]


def _is_suite(path: Path) -> bool:
    data = parse_toml(read_text(path), str(path))
    return isinstance(data.get("criterion"), dict)


def sealed_index(suites: Sequence[tuple[Path, Suite]]) -> dict[str, SealedWorld]:
    """Geometry hash → the sealed suite and world it belongs to."""
    index: dict[str, SealedWorld] = {}
    for path, suite in suites:
        for written, world in zip(suite.worlds, suite.load_worlds(), strict=True):
            index.setdefault(geometry_hash(world), SealedWorld(str(path), written))
    return index


def check_unsealed(uses: Iterable[tuple[str, World | dict[str, Any]]],
                   index: dict[str, SealedWorld]) -> None:
    """Refuse, in one line naming both, the first world of ``uses`` (where it is used, the
    world) that is a sealed suite's world."""
    if not index:
        return
    for where, world in uses:
        w = world if isinstance(world, World) else World.model_validate(world)
        hit = index.get(geometry_hash(w))
        if hit is not None:
            raise Ens3Error(f"{where}: world {w.name!r} is sealed world {hit.world} of suite "
                            f"{hit.suite} (same geometry): a sealed suite is for retest and "
                            "a campaign's final report only")
