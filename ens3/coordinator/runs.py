"""A stored run: an experiment prepared from its files, created in the store, resumed,
interrupted.

Starting a run records everything it needs in the DB (the experiment with the worlds and
the seed module resolved), so ``--resume DB`` needs no file but the DB.
"""

from __future__ import annotations

import contextlib
import re
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ens3.common.errors import Ens3Error
from ens3.common.experiment import Experiment
from ens3.common.live import LiveParams
from ens3.common.network import Genome, load_genome
from ens3.common.version import __version__
from ens3.common.world import load_world, resolve_world_ref
from ens3.coordinator.algorithms.registry import load_experiment, parse_experiment
from ens3.coordinator.champion import prepare_champion
from ens3.coordinator.store.records import RunStore

CODE_VERSION = __version__
# A run to drive: its id, or how to create it (called when its turn comes, so ids follow the
# order runs start in).
RunRef = int | Callable[[], int]


@dataclass(frozen=True)
class Prepared:
    """An experiment with its worlds and module read from disk, ready to store."""

    experiment: Experiment
    stage_worlds: list[list[dict[str, Any]]]  # per stage, its worlds in episode order
    module: Genome | None
    champion_worlds: list[dict[str, Any]] = field(default_factory=list)  # [champion]'s

    @property
    def worlds(self) -> list[dict[str, Any]]:
        """Each stage's first world: the one a transfer test or a display uses."""
        return [ws[0] for ws in self.stage_worlds]

    def record(self, key: str) -> dict[str, Any]:
        module = self.module.model_dump(exclude_none=True) if self.module else None
        rec: dict[str, Any] = {"experiment": self.experiment.model_dump(mode="json"),
                               "worlds": self.worlds, "module": module, "key": key}
        if any(len(ws) > 1 for ws in self.stage_worlds):  # else stored as before stages had several
            rec["stage_worlds"] = self.stage_worlds
        if self.champion_worlds:
            rec["champion_worlds"] = self.champion_worlds
        return rec

    @classmethod
    def from_record(cls, rec: dict[str, Any]) -> Prepared:
        module = Genome.model_validate(rec["module"]) if rec.get("module") else None
        return cls(parse_experiment(rec["experiment"], "stored experiment"),
                   stored_stage_worlds(rec), module, rec.get("champion_worlds") or [])


def stored_stage_worlds(rec: dict[str, Any]) -> list[list[dict[str, Any]]]:
    """A stored run's worlds per stage; a run stored with one world per stage has only ``worlds``."""
    return rec.get("stage_worlds") or [[w] for w in rec["worlds"]]


def prepare(path: str | Path, seed: int | None = None) -> Prepared:
    """Read an experiment file; world and module paths are relative to the file."""
    p = Path(path)
    return prepare_experiment(load_experiment(p), p.parent, seed)


def prepare_experiment(exp: Experiment, base: Path, seed: int | None = None) -> Prepared:
    """An experiment read or built in Python (``ens3.api.run_experiment``), its worlds and
    module loaded; their file names are relative to ``base``."""
    if seed is not None:
        exp = exp.model_copy(update={"seed": seed})
    worlds = [[_world(name, base).model_dump(mode="json") for name in s.world_names]
              for s in exp.stages]
    module = None
    if exp.module is not None:
        module = load_genome(_relative(exp.module.network, base))
    return Prepared(exp, worlds, module, prepare_champion(exp, base, worlds))


def _world(name: str, base: Path) -> Any:
    return load_world(resolve_world_ref(name, base))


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


def mark_interrupted(store: RunStore, run_id: int) -> None:
    """The one place a run becomes 'interrupted': stopped before its end (Ctrl-C, SIGTERM, an
    error, a campaign stopping). A finished run stays finished; a failure to write this is not
    what the user must see (the failure that stopped the run is), so it is swallowed."""
    with contextlib.suppress(Exception):
        if store.run(run_id).status != "finished":
            store.set_run_status(run_id, "interrupted")
