"""A campaign: arms × seeds as runs in one DB, several driven at a time by one coordinator.

Each run is an ordinary run (``runs`` row, its own run key, its own seed-determined lineage),
tagged in its stored record with ``campaign`` = {name, arm, seed, threshold, held_out}: that
tag is how ``--resume`` finds it again and how ``ens3 compare`` groups the runs. The one
coordinator process runs up to ``concurrent`` runs at once, one thread per run, each a
:class:`~ens3.coordinator.runner.Coordinator` with its own dispatcher on the one zenoh
session; workers (local or on any host) serve whichever run announces work, so while one run
waits for its generation's last episode the others keep them busy. Runs start in grid order
(seed-major) and get their ids in that order.

Why threads: each ``Coordinator`` already is a complete, tested serving loop; the work between
zenoh messages is small, and SQLite serialises the writers (BEGIN IMMEDIATE, busy timeout). A
run's lineage depends on its seed only, so it cannot depend on which runs share the process.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import zenoh

from ens3.common.campaign import Arm, Campaign, merged
from ens3.common.errors import Ens3Error, parse_toml, read_text
from ens3.common.experiment import parse_experiment
from ens3.common.live import LiveParams
from ens3.common.network import load_genome
from ens3.common.world import load_world
from ens3.coordinator.dispatch.dispatcher import DispatchSettings
from ens3.coordinator.evolution import GenerationReport
from ens3.coordinator.runner import CODE_VERSION, Coordinator, Prepared, run_key
from ens3.coordinator.store.records import RunInfo, RunStore
from ens3.coordinator.store.sqlite import Store

T = TypeVar("T")


class Stopped(Exception):
    """Raised inside a run's serving loop when the campaign is asked to stop."""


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
    worlds = [_in(where, partial(load_world, _resolve(s.world, base))).model_dump(mode="json")
              for s in exp.stages]
    module = None
    if exp.module is not None:
        network = Path(_resolve(exp.module.network, base))
        module = _in(f"{where}: module", lambda: load_genome(network))
    return Prepared(exp, worlds, module)


def _in(where: str, read: Callable[[], T]) -> T:
    """``read()``, its error saying which part of the campaign it is about."""
    try:
        return read()
    except Ens3Error as exc:
        raise Ens3Error(f"{where}: {exc}") from None


def comparison(path: Path, campaign: Campaign) -> dict[str, Any]:
    """What every run of the campaign is tagged with, whatever its cell (held-out worlds read)."""
    held = campaign.held_out
    worlds = [_in("held_out", partial(load_world, _resolve(w, path.parent)))
              .model_dump(mode="json") for w in held.worlds]
    return {"name": campaign.name, "arms": [a.name for a in campaign.arms],
            "threshold": campaign.threshold,
            "held_out": {"worlds": worlds, "episodes": held.episodes, "steps": held.steps}}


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


def _check_unchanged(path: Path, run: RunInfo, cell: Cell) -> None:
    """A resumed cell must be the one its run started as; the comparison settings too."""
    stored = run.experiment
    label = f"{cell.slot.label} (run {run.id})"
    if stored["experiment"] != cell.prepared.experiment.model_dump(mode="json"):
        raise Ens3Error(f"{path}: {label} differs from the run already in the DB (the campaign "
                        "or experiment file changed); use a new --db")
    if stored["worlds"] != cell.prepared.worlds:
        raise Ens3Error(f"{path}: {label}: a world file changed since the run started; "
                        "use a new --db")
    tag = stored["campaign"]
    for key in ("threshold", "held_out"):
        if tag.get(key) != cell.tag[key]:
            raise Ens3Error(f"{path}: {key} differs from the one the campaign in the DB started "
                            f"with ({label}); use a new --db")


class CampaignRunner:
    """Drives a campaign's cells to their end, ``concurrent`` at a time (``plan`` says which
    cells and which of them already have a run)."""

    def __init__(
        self, store: Store, cells: list[Cell], run_ids: dict[Slot, int], concurrent: int,
        session: zenoh.Session | None,
        on_generation: Callable[[Slot, GenerationReport], None] | None = None,
        on_run_done: Callable[[Slot, int], None] | None = None,
        settings: DispatchSettings = DispatchSettings(),
    ):
        self.store, self.cells, self.concurrent, self.session = store, cells, concurrent, session
        self.on_generation, self.on_run_done, self.settings = on_generation, on_run_done, settings
        self.stopping = threading.Event()
        self._lock = threading.Lock()
        self._errors: list[BaseException] = []
        self.run_ids = dict(run_ids)

    def run(self, stop_s: float = 10.0) -> None:
        """Run the cells. Ctrl-C/SIGTERM (KeyboardInterrupt here) stops dispatching at once:
        each run stops at its next tick (a tenth of a second) as 'interrupted', and this waits
        for them up to ``stop_s`` in all before re-raising (a run not stopped by then is marked
        'interrupted' here). The first failing run stops the campaign and re-raises."""
        cells = iter(self.cells)
        threads = [threading.Thread(target=self._drive, args=(cells,), daemon=True,
                                    name=f"campaign-{i}")
                   for i in range(min(self.concurrent, len(self.cells)))]
        for t in threads:
            t.start()
        try:
            for t in threads:
                while t.is_alive():
                    t.join(0.2)
        except KeyboardInterrupt:
            self.stop(threads, stop_s)
            raise
        if self._errors:
            raise self._errors[0]

    def stop(self, threads: list[threading.Thread], stop_s: float) -> None:
        self.stopping.set()
        deadline = time.monotonic() + stop_s
        for t in threads:
            t.join(max(0.0, deadline - time.monotonic()))
        with self._lock:
            for run_id in self.run_ids.values():
                with contextlib.suppress(Exception):
                    if self.store.run(run_id).status == "running":
                        self.store.set_run_status(run_id, "interrupted")

    def _drive(self, cells: Iterator[Cell]) -> None:
        while not self.stopping.is_set():
            with self._lock:  # ids in grid order: creation happens in the order cells are taken
                cell = next(cells, None)
                if cell is None or self.stopping.is_set():
                    return
                run_id = self.run_ids.get(cell.slot) or self._create(cell)
                self.run_ids[cell.slot] = run_id
            try:
                self._serve(cell.slot, run_id)
            except Stopped:
                return
            except BaseException as exc:  # a failing run stops the campaign, loudly
                self._errors.append(exc)
                self.stopping.set()
                return
            if self.on_run_done:
                self.on_run_done(cell.slot, run_id)

    def _create(self, cell: Cell) -> int:
        exp = cell.prepared.experiment
        record = {**cell.prepared.record(run_key(exp.name)), "campaign": cell.tag}
        return self.store.create_run(exp.name, record, exp.seed, CODE_VERSION,
                                     LiveParams.initial(exp).to_dict())

    def _serve(self, slot: Slot, run_id: int) -> None:
        def tick(_: Coordinator) -> None:
            if self.stopping.is_set():
                raise Stopped

        def report(r: GenerationReport) -> None:
            if self.on_generation:
                self.on_generation(slot, r)

        coord = Coordinator(self.store, run_id, self.session, self.settings,
                            on_generation=report, on_tick=tick)
        coord.run()
