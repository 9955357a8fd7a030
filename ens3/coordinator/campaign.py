"""A campaign: arms × seeds as runs in one DB, several driven at a time by one coordinator.

Each run is an ordinary run (``runs`` row, its own run key, its own seed-determined lineage),
tagged in its stored record with ``campaign`` = {name, arm, seed, threshold, held_out}: that
tag is how ``--resume`` finds it again and how ``ens3 compare`` groups the runs. The runs go
through the one run path, ``ens3.coordinator.runner.coordinate``: up to ``concurrent`` at
once, each a :class:`~ens3.coordinator.runner.Coordinator` with its own dispatcher on the one
zenoh session; workers (local or on any host) serve whichever run announces work, so while one
run waits for its generation's last episode the others keep them busy. Runs start in grid
order (seed-major) and get their ids in that order (:func:`runs_to_drive`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

from ens3.common.campaign import Arm, Campaign, merged
from ens3.common.errors import Ens3Error, parse_toml, read_text
from ens3.common.live import LiveParams
from ens3.common.network import load_genome
from ens3.common.suite import load_suite, suite_hash
from ens3.common.world import load_world, resolve_world_ref
from ens3.coordinator.algorithms.registry import parse_experiment
from ens3.coordinator.champion import prepare_champion
from ens3.coordinator.runs import CODE_VERSION, Prepared, RunRef, run_key, stored_stage_worlds
from ens3.coordinator.store.records import Registration, RunInfo, RunStore

T = TypeVar("T")


@dataclass(frozen=True)
class Slot:
    """One cell of the grid."""

    arm: str
    seed: int

    @property
    def label(self) -> str:
        return f"{self.arm}/s{self.seed}"


@dataclass(frozen=True)
class Cell:
    """One cell, read and checked: what its run is made of."""

    slot: Slot
    prepared: Prepared
    tag: dict[str, Any]


def _resolve(name: str, base: Path) -> str:
    p = Path(name)
    candidate = p if p.is_absolute() else base / p
    return str(candidate) if candidate.exists() else name  # else: a built-in world name


def prepare_arm(path: Path, campaign: Campaign, arm: Arm, seed: int) -> Prepared:
    """The arm's experiment with its overrides and this seed, worlds and module resolved."""
    exp_path = path.parent / arm.experiment
    where = f"arm {arm.name}"
    data = merged(_in(where, lambda: parse_toml(read_text(exp_path), str(exp_path))),
                  arm.overrides)
    data["seed"] = seed
    data["name"] = f"{campaign.name}-{arm.name}-s{seed}"
    exp = parse_experiment(data, f"arm {arm.name} ({exp_path} with its overrides)")
    base = exp_path.parent
    worlds = [[_in(where, partial(load_world, resolve_world_ref(name, base))).model_dump(mode="json")
               for name in s.world_names] for s in exp.stages]
    module = None
    if exp.module is not None:
        network = Path(_resolve(exp.module.network, base))
        module = _in(f"{where}: module", lambda: load_genome(network))
    # a sealed suite the report judges on seals its worlds like one the campaign lists
    # (absolute: prepare_champion reads a relative path against the experiment's folder)
    judged = [(path.parent / s).resolve() for s in campaign.suites]
    sealed = [(path.parent / s).resolve() for s in campaign.sealed]
    sealed += [p for p in judged if _in("suites", partial(load_suite, p)).sealed]
    return Prepared(exp, worlds, module,
                    _in(where, lambda: prepare_champion(exp, base, worlds, sealed)))


def _in(where: str, read: Callable[[], T]) -> T:
    """``read()``, its error saying which part of the campaign it is about."""
    try:
        return read()
    except Ens3Error as exc:
        raise Ens3Error(f"{where}: {exc}") from None


def comparison(path: Path, campaign: Campaign) -> dict[str, Any]:
    """What every run of the campaign is tagged with, whatever its cell (held-out worlds read;
    each suite by its resolved path and its hash, so that the report can tell the suite it
    judges on is the one that was there before the runs)."""
    held = campaign.held_out
    worlds = [_in("held_out", partial(load_world, resolve_world_ref(w, path.parent)))
              .model_dump(mode="json") for w in held.worlds]
    return {"name": campaign.name, "arms": [a.name for a in campaign.arms],
            "threshold": campaign.threshold,
            "held_out": {"worlds": worlds, "episodes": held.episodes, "steps": held.steps},
            "suites": [_suite_ref(path.parent / s) for s in campaign.suites],
            "reevaluate": campaign.reevaluate.model_dump(mode="json")}


def _suite_ref(path: Path) -> dict[str, str]:
    suite = _in("suites", partial(load_suite, path))
    return {"path": str(path.resolve()), "name": suite.name, "hash": suite_hash(suite)}


def read_cells(path: Path, campaign: Campaign) -> list[Cell]:
    """Every cell of the grid, in grid order, with every file it needs read and checked: the
    whole campaign fails here, before anything is stored, or not at all."""
    common = comparison(path, campaign)
    return [Cell(Slot(arm.name, seed), prepare_arm(path, campaign, arm, seed),
                 {**common, "arm": arm.name, "seed": seed})
            for arm, seed in campaign.grid()]


def campaign_runs(store: RunStore, name: str | None = None) -> dict[Slot, RunInfo]:
    """The DB's campaign runs (of campaign ``name``, if given), by grid cell."""
    out: dict[Slot, RunInfo] = {}
    for r in store.runs():
        tag = r.experiment.get("campaign")
        if tag and (name is None or tag["name"] == name):
            out[Slot(tag["arm"], int(tag["seed"]))] = r
    return out


def plan(store: RunStore, path: Path, cells: list[Cell], resume: bool
         ) -> tuple[list[Cell], dict[Slot, int]]:
    """The cells still to run and the runs the DB already has for cells, or an Ens3Error if
    the DB and the campaign file disagree. Only reads ``store`` (a read-only one will do)."""
    name = cells[0].tag["name"]
    existing = campaign_runs(store, name)
    if existing and not resume:
        raise Ens3Error(f"{store.path} already holds campaign {name!r} "
                        f"({len(existing)} runs): go on with --resume")
    others = sorted({t["name"] for t in map(_tag, store.runs()) if t and t["name"] != name})
    if others:
        raise Ens3Error(f"{store.path} holds campaign {others[0]!r}, not {name!r}: "
                        "one campaign per DB (give another --db)")
    by_slot = {c.slot: c for c in cells}
    for slot, run in existing.items():
        if slot not in by_slot:
            raise Ens3Error(f"{path}: run {run.id} ({slot.label}) in {store.path} is not in "
                            "the campaign's grid (arms or seeds were removed); use a new --db")
        _check_unchanged(path, run, by_slot[slot])
    todo = [c for c in cells if c.slot not in existing or existing[c.slot].status != "finished"]
    return todo, {slot: run.id for slot, run in existing.items()}


def _tag(run: RunInfo) -> dict[str, Any] | None:
    tag: dict[str, Any] | None = run.experiment.get("campaign")
    return tag


def _as_read_now(stored: dict[str, Any]) -> dict[str, Any] | None:
    """A stored experiment as this version reads it: a field added since the run started (a
    new ``[task]`` term, say) takes its default, so the run stays resumable; None if it no
    longer reads at all."""
    try:
        return parse_experiment(stored).model_dump(mode="json")
    except Ens3Error:
        return None


def _check_unchanged(path: Path, run: RunInfo, cell: Cell) -> None:
    """A resumed cell must be the one its run started as; the comparison settings too."""
    stored = run.experiment
    label = f"{cell.slot.label} (run {run.id})"
    if _as_read_now(stored["experiment"]) != cell.prepared.experiment.model_dump(mode="json"):
        raise Ens3Error(f"{path}: {label} differs from the run already in the DB (the campaign "
                        "or experiment file changed); use a new --db")
    if stored_stage_worlds(stored) != cell.prepared.stage_worlds \
            or (stored.get("champion_worlds") or []) != cell.prepared.champion_worlds:
        raise Ens3Error(f"{path}: {label}: a world file changed since the run started; "
                        "use a new --db")
    tag = stored["campaign"]
    for key in ("threshold", "held_out"):
        if tag.get(key) != cell.tag[key]:
            raise Ens3Error(f"{path}: {key} differs from the one the campaign in the DB started "
                            f"with ({label}); use a new --db")


def campaign_run(store: RunStore, cell: Cell) -> int:
    """A new run for ``cell``, tagged with its campaign; its id."""
    exp = cell.prepared.experiment
    record = {**cell.prepared.record(run_key(exp.name)), "campaign": cell.tag}
    return store.create_run(exp.name, record, exp.seed, CODE_VERSION,
                            LiveParams.initial(exp).to_dict())


def runs_to_drive(store: RunStore, todo: list[Cell], run_ids: dict[Slot, int]) -> list[RunRef]:
    """The cells still to run, in grid order, as ``coordinate`` takes them: a cell's stored
    run, or its creation (when its turn comes, so run ids follow the grid order)."""
    return [run_ids[c.slot] if c.slot in run_ids else partial(campaign_run, store, c)
            for c in todo]


# -- pre-registration ---------------------------------------------------------------------------


@dataclass(frozen=True)
class PreRegistration:
    """What ``ens3 campaign`` stores before the first run: the campaign file's bytes and their
    SHA-256, its seeds and arms (docs/campaigns.md, "Pre-registration")."""

    name: str
    sha256: str
    text: str
    seeds: list[int]
    arms: list[str]


def pre_registration(path: Path, campaign: Campaign) -> PreRegistration:
    """The pre-registration of the campaign read from ``path`` (the file as it is now)."""
    data = _in("campaign file", lambda: read_text(path)).encode()
    return PreRegistration(campaign.name, hashlib.sha256(data).hexdigest(), data.decode(),
                           campaign.seed_list, [a.name for a in campaign.arms])


def check_registered(stored: Registration | None, now: PreRegistration, db: Path) -> None:
    """A resumed campaign must be the one pre-registered in the DB: same file (by hash), same
    seeds. Nothing stored (a DB made before pre-registration existed) passes."""
    if stored is None:
        return
    if stored.seeds != now.seeds:
        raise Ens3Error(f"{db}: campaign {now.name!r} was pre-registered with seeds "
                        f"{_seeds(stored.seeds)}, the file now gives {_seeds(now.seeds)}: "
                        "refused (use a new --db)")
    if stored.file_sha256 != now.sha256:
        raise Ens3Error(f"{db}: the campaign file changed since campaign {now.name!r} was "
                        f"pre-registered (sha256 {stored.file_sha256[:12]}…, now "
                        f"{now.sha256[:12]}…): refused (use a new --db)")


def _seeds(seeds: list[int]) -> str:
    shown = ", ".join(map(str, seeds[:6]))
    return f"[{shown}{', …' if len(seeds) > 6 else ''}] ({len(seeds)})"
