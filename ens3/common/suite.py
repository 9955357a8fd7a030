"""Behaviour suites (TOML): worlds, episodes, steps, a seed and a criterion — a fixed test a
network passes or fails, re-run the same way by ``ens3 retest`` and a campaign's report.

```toml
name = "phototaxis"
sealed = true                   # test only: no training stage or validation world may use its worlds
worlds = ["worlds/a.toml", "worlds/b.toml"]   # relative to this file
episodes = 20
steps = 2000
seed = 501
bar = 0.7                       # share of a world's episodes that must succeed

[criterion]
kind = "reach_and_stay"
radius_mm = 100
facing_deg = 45
deadline_s = 100
```

Pure models and one reader; every field and criterion is described in docs/suites.md, every
error names the file and the field. Criteria are judged on an episode's trace by
``ens3.worker.criteria``; a world's geometry is hashed by :func:`geometry_hash` (sealing,
``ens3.common.sealing``).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ens3.common import limits as L
from ens3.common.errors import Ens3Error, parse_toml, read_text, validated
from ens3.common.world import World, load_world

MAX_SUITE_WORLDS = 100
MAX_SUITE_EPISODES = 1000  # per world
_CONFIG = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ReachAndStay(BaseModel):
    """Reach a lamp (centre within ``radius_mm``, the lamp within ±``facing_deg`` of the
    heading) by ``deadline_s``, then stay within ``radius_mm`` of it — for the rest of the
    episode (``stay_fraction`` unset) or for at least that share of the steps after arriving —
    without a bump, running the whole episode."""

    model_config = _CONFIG
    kind: Literal["reach_and_stay"]
    radius_mm: float = Field(100.0, gt=0, le=L.MAX_COORDINATE_MM)
    facing_deg: float | None = Field(45.0, ge=0, le=180, description="None: any heading")
    deadline_s: float = Field(gt=0, le=L.MAX_STEPS, description="a lamp first reached later fails")
    stay_fraction: float | None = Field(None, gt=0, le=1,
                                        description="None: never leave the disc after arriving")


class Survive(BaseModel):
    """Run the whole episode without a bump (obstacle avoidance)."""

    model_config = _CONFIG
    kind: Literal["survive"]


class Follow(BaseModel):
    """Reach a lamp (within ``reach_radius_mm``, facing it) by ``deadline_s`` (unset: any time),
    then keep within ``radius_mm`` of it — a moving lamp: follow it — for at least ``bar`` of the
    episode's planned steps: the steps before arriving count as away, so arriving late costs."""

    model_config = _CONFIG
    kind: Literal["follow"]
    bar: float = Field(gt=0, le=1, description="share of the whole episode spent with the lamp")
    radius_mm: float = Field(150.0, gt=0, le=L.MAX_COORDINATE_MM)
    reach_radius_mm: float = Field(100.0, gt=0, le=L.MAX_COORDINATE_MM)
    facing_deg: float | None = Field(45.0, ge=0, le=180)
    deadline_s: float | None = Field(None, gt=0, le=L.MAX_STEPS)


# One class per criterion, told apart by ``kind``: a new criterion is a new class here and a
# judge in ens3/worker/criteria.py.
Criterion = Annotated[ReachAndStay | Survive | Follow, Field(discriminator="kind")]
LAMP_CRITERIA = ("reach_and_stay", "follow")


class Suite(BaseModel):
    """A suite file, validated. ``worlds`` are as the file writes them; :func:`load_suite`
    resolves them against the file's folder into ``paths``."""

    model_config = _CONFIG
    name: str = Field(min_length=1, max_length=200)
    sealed: bool = Field(False, description="a test suite: never a training or validation world")
    worlds: list[str] = Field(min_length=1, max_length=MAX_SUITE_WORLDS)
    episodes: int = Field(ge=1, le=MAX_SUITE_EPISODES, description="per world")
    steps: int = Field(ge=1, le=L.MAX_STEPS, description="planned steps of every episode")
    seed: int = Field(ge=0, le=L.MAX_ID, description="episode k of every world: seed (seed, k)")
    criterion: Criterion
    bar: float = Field(gt=0, le=1, description="share of a world's episodes that must succeed")
    task: Literal["obstacle", "phototaxis"] | None = Field(
        None, description="default: from the network's inputs (8 obstacle, 16 phototaxis)")
    paths: list[str] = Field(default_factory=list, exclude=True,
                             description="the worlds resolved against the suite's folder")

    @model_validator(mode="after")
    def _paths(self) -> Suite:
        if self.paths and len(self.paths) != len(self.worlds):
            raise ValueError("paths: one per world")
        return self

    def world_paths(self) -> list[str]:
        return self.paths or list(self.worlds)

    def load_worlds(self) -> list[World]:
        """The suite's worlds, in file order (a built-in name works too)."""
        return [load_world(p) for p in self.world_paths()]


def load_suite(path: str | Path) -> Suite:
    """Read and validate a suite file, its worlds resolved and read: every problem is one line
    naming the file (and the field or world)."""
    p = Path(path)
    data = parse_toml(read_text(p), str(p))
    suite = validated(Suite, data, str(p))
    if "paths" in data:
        raise Ens3Error(f"{p}: paths: not a field of a suite file (write worlds)")
    paths = [str(w if Path(w).is_absolute() else p.parent / w) for w in suite.worlds]
    suite = suite.model_copy(update={"paths": paths})
    for written, world in zip(suite.worlds, _read_worlds(suite, p), strict=True):
        if suite.criterion.kind in LAMP_CRITERIA and not world.lights:
            raise Ens3Error(f"{p}: worlds: {written} has no lamp; criterion "
                            f"{suite.criterion.kind} needs one")
    return suite


def _read_worlds(suite: Suite, origin: Path) -> list[World]:
    out = []
    for written, path in zip(suite.worlds, suite.world_paths(), strict=True):
        try:
            out.append(load_world(path))
        except Ens3Error as exc:
            raise Ens3Error(f"{origin}: worlds: {written}: {exc}") from None
    return out


def geometry_hash(world: World) -> str:
    """A canonical hash of what a world *is* — arena, walls, obstacles, lamps, starts — not of
    its name, its file or how the file orders keys or lists: two files that put the robot in the
    same room give the same hash (sealing, docs/suites.md)."""
    data = world.model_dump(mode="json", exclude={"name"})
    for key, value in data.items():  # a list of shapes is a set of shapes
        if isinstance(value, list):
            data[key] = sorted(value, key=_canonical)
    return hashlib.sha256(_canonical(data).encode()).hexdigest()


def suite_hash(suite: Suite) -> str:
    """A hash of the test a suite sets: its worlds' geometry (in order), episodes, steps, seed,
    criterion, bar and task — not its name or where its files are."""
    doc = {"worlds": [geometry_hash(w) for w in suite.load_worlds()],
           **suite.model_dump(mode="json", include={"episodes", "steps", "seed", "criterion",
                                                    "bar", "task"})}
    return hashlib.sha256(_canonical(doc).encode()).hexdigest()


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))
