"""Campaign files (TOML): a grid of arms × seeds, run by ``ens3 campaign`` into one DB.

```toml
name = "peers"
seeds = 10                      # seeds 1..10; or a list: seeds = [3, 5, 8]
concurrent = 4                  # runs driven at a time by the one coordinator
threshold = 1500.0              # best fitness that counts as "solved" (ens3 compare)

[[arms]]
name = "ens3"
experiment = "obstacle.toml"    # relative to this file

[[arms]]
name = "neat"
experiment = "obstacle.toml"
overrides = { algorithm = "neat", neat = { pop_size = 30 } }   # merged into the experiment

suites = ["../suites/obstacle_sealed.toml"]   # behaviour suites ens3 compare judges champions on

[reevaluate]                    # "reached the threshold": each generation's best re-evaluated
episodes = 5                    # on these fixed episodes, not its one training episode
seed = 5101

[held_out]                      # where ens3 compare re-tests each run's final champion
worlds = ["held_out_a.toml"]    # never used in evolution
episodes = 20
```

Every field is checked here; every error names the field. Docs: docs/campaigns.md.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ens3.common.errors import parse_toml, read_text, validated

MAX_SEEDS = 1000
MAX_ARMS = 100
MAX_HELD_OUT_WORLDS, MAX_HELD_OUT_EPISODES, MAX_HELD_OUT_STEPS = 20, 1000, 100_000
MAX_SUITES, MAX_REEVALUATE_EPISODES = 20, 100
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


class Arm(BaseModel):
    """One arm: an experiment file, optionally with overrides merged into it."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(description="letters, digits, _ . -")
    experiment: str = Field(description="experiment TOML, relative to the campaign file")
    overrides: dict[str, Any] = Field(default_factory=dict,
                                      description="merged into the experiment (tables deeply)")

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:
        if not _NAME.match(v):
            raise ValueError(f"{v!r}: use 1–64 letters, digits, '_', '.' or '-'")
        return v


class HeldOut(BaseModel):
    """Worlds for re-testing champions, none of them used in evolution."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    worlds: list[str] = Field(default_factory=list, max_length=MAX_HELD_OUT_WORLDS)
    episodes: int = Field(20, ge=1, le=MAX_HELD_OUT_EPISODES, description="fresh episodes per world")
    steps: int | None = Field(None, ge=1, le=MAX_HELD_OUT_STEPS,
                              description="default: the task's steps")


class Reevaluate(BaseModel):
    """How ``ens3 compare`` decides that a generation's best reached the threshold: its mean
    total fitness on ``episodes`` fixed episodes (the same seeds for every generation, run and
    arm, from ``seed``) in the generation's own stage world."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    episodes: int = Field(5, ge=1, le=MAX_REEVALUATE_EPISODES)
    seed: int = Field(0, ge=0, lt=2**62)


class Campaign(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    name: str
    seeds: int | list[int] = Field(10, description="N (seeds 1..N) or a list of seeds")
    concurrent: int = Field(4, ge=1, le=256, description="runs at a time")
    threshold: float | None = Field(None, description="best fitness that counts as solved")
    arms: list[Arm] = Field(min_length=1, max_length=MAX_ARMS)
    held_out: HeldOut = HeldOut()
    suites: list[str] = Field(default_factory=list, max_length=MAX_SUITES,
                              description="suite files (relative to this file) for ens3 compare")
    reevaluate: Reevaluate = Reevaluate()
    sealed: list[str] = Field(default_factory=list, max_length=1000,
                              description="sealed suite files (relative to this file) no arm may "
                              "train or validate on (docs/suites.md)")

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:
        return Arm._name(v)

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: int | list[int]) -> int | list[int]:
        if not 1 <= (v if isinstance(v, int) else len(v)) <= MAX_SEEDS:  # before any list
            raise ValueError(f"need 1 to {MAX_SEEDS} seeds")
        values = list(range(1, v + 1)) if isinstance(v, int) else v
        if len(set(values)) != len(values) or any(not 0 <= s < 2**62 for s in values):
            raise ValueError("seeds must be distinct integers in 0..2^62")
        return v

    @model_validator(mode="after")
    def _arms(self) -> Campaign:
        names = [a.name for a in self.arms]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"arms: name {sorted(dup)[0]!r} is used twice")
        return self

    @property
    def seed_list(self) -> list[int]:
        return list(range(1, self.seeds + 1)) if isinstance(self.seeds, int) else self.seeds

    def grid(self) -> list[tuple[Arm, int]]:
        """Every (arm, seed), seed-major: a campaign cut short has every arm on the same seeds."""
        return [(arm, seed) for seed in self.seed_list for arm in self.arms]


def load_campaign(path: str | Path) -> Campaign:
    p = Path(path)
    return validated(Campaign, parse_toml(read_text(p), str(p)), str(p))


def merged(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``overrides`` laid over it; tables merge key by key, anything else replaces."""
    out = dict(base)
    for k, v in overrides.items():
        out[k] = merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
