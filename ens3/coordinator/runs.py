"""A stored run: an experiment prepared (worlds and seed module read), the run created from it,
and the run to resume found again (docs/design.md §6).

Starting a run records everything it needs in the DB (the experiment with the worlds and the
seed module resolved), so ``--resume DB`` needs no file but the DB.
"""

from __future__ import annotations

import re
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ens3 import __version__
from ens3.common.errors import Ens3Error
from ens3.common.experiment import Experiment, load_experiment, parse_experiment
from ens3.common.live import LiveParams
from ens3.common.network import Genome, load_genome
from ens3.common.world import load_world
from ens3.coordinator.store.records import RunStore

CODE_VERSION = __version__


@dataclass(frozen=True)
class Prepared:
    """An experiment with its worlds and module read from disk, ready to store."""

    experiment: Experiment
    worlds: list[dict[str, Any]]
    module: Genome | None

    def record(self, key: str) -> dict[str, Any]:
        return {"experiment": self.experiment.model_dump(mode="json"), "worlds": self.worlds,
                "module": self.module.model_dump(exclude_none=True) if self.module else None,
                "key": key}

    @classmethod
    def from_record(cls, rec: dict[str, Any]) -> Prepared:
        module = Genome.model_validate(rec["module"]) if rec.get("module") else None
        return cls(parse_experiment(rec["experiment"], "stored experiment"), rec["worlds"],
                   module)


def prepare(path: str | Path, seed: int | None = None) -> Prepared:
    """Read an experiment file; world and module paths are relative to the file."""
    p = Path(path)
    exp = load_experiment(p)
    if seed is not None:
        exp = exp.model_copy(update={"seed": seed})
    worlds = [_world(s.world, p.parent).model_dump(mode="json") for s in exp.stages]
    module = None
    if exp.module is not None:
        module = load_genome(_relative(exp.module.network, p.parent))
    return Prepared(exp, worlds, module)


def _world(name: str, base: Path) -> Any:
    candidate = _relative(name, base)
    return load_world(str(candidate) if candidate.exists() else name)


def _relative(name: str, base: Path) -> Path:
    p = Path(name)
    return p if p.is_absolute() else base / p


def run_key(name: str) -> str:
    """The run's zenoh key segment: readable, and unique across DBs on one zenoh network."""
    slug = re.sub(r"[^A-Za-z0-9_-]+", "-", name).strip("-") or "run"
    return f"{slug}-{uuid.uuid4().hex[:8]}"


def create_run(store: RunStore, prepared: Prepared, generations: int | None = None) -> int:
    exp = prepared.experiment
    params = LiveParams.initial(exp, generations).to_dict()
    record = prepared.record(run_key(exp.name))
    return store.create_run(exp.name, record, exp.seed, CODE_VERSION, params)


def resumable_run(store: RunStore) -> int:
    """The newest run of the file that is not finished; Ens3Error if there is none."""
    runs = [r for r in store.runs() if r.status != "finished"]
    if not runs:
        raise Ens3Error(f"{store.path}: no unfinished run to resume")
    tag = runs[-1].experiment.get("campaign")
    if tag:  # its campaign goes on with all its runs, in the one process that holds the DB
        raise Ens3Error(f"{store.path}: run {runs[-1].id} belongs to campaign {tag['name']!r}: "
                        f"go on with `ens3 campaign CAMPAIGN.toml --db {store.path} --resume`")
    return runs[-1].id
