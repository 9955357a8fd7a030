"""A campaign: arms × seeds as runs in one DB, several driven at a time by one coordinator.

Each run is an ordinary run (``runs`` row, its own run key, its own seed-determined lineage),
tagged in its stored record with ``campaign`` = {name, arm, seed, threshold, held_out}: that
tag is how ``--resume`` finds it again and how ``ens3 compare`` groups the runs. The one
coordinator process runs up to ``concurrent`` runs at once, one thread per run, each a
:class:`~ens3.coordinator.service.Coordinator` with its own dispatcher on the one zenoh
session; workers (local or on any host) serve whichever run announces work, so while one run
waits for its generation's last episode the others keep them busy. Runs start in grid order
(seed-major) and get their ids in that order.

Why threads: each ``Coordinator`` already is a complete, tested serving loop; the work between
zenoh messages is small, and SQLite serialises the writers (BEGIN IMMEDIATE, busy timeout). A
run's lineage depends on its seed only, so it cannot depend on which runs share the process.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from ens3.common.campaign import Arm, Campaign, merged
from ens3.common.errors import Ens3Error, parse_toml, read_text
from ens3.common.experiment import parse_experiment
from ens3.common.network import load_genome
from ens3.common.world import load_world
from ens3.coordinator.dispatcher import DispatchSettings
from ens3.coordinator.evolution import GenerationReport, LiveParams
from ens3.coordinator.records import RunInfo
from ens3.coordinator.service import CODE_VERSION, Coordinator, Prepared, run_key
from ens3.coordinator.store import Store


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


def _resolve(name: str, base: Path) -> str:
    p = Path(name)
    candidate = p if p.is_absolute() else base / p
    return str(candidate) if candidate.exists() else name  # else: a built-in world name


def prepare_arm(path: Path, campaign: Campaign, arm: Arm, seed: int) -> Prepared:
    """The arm's experiment with its overrides and this seed, worlds and module resolved."""
    exp_path = path.parent / arm.experiment
    data = merged(parse_toml(read_text(exp_path), str(exp_path)), arm.overrides)
    data["seed"] = seed
    data["name"] = f"{campaign.name}-{arm.name}-s{seed}"
    exp = parse_experiment(data, f"{path}: arm {arm.name} ({exp_path} with its overrides)")
    base = exp_path.parent
    worlds = [load_world(_resolve(s.world, base)).model_dump(mode="json") for s in exp.stages]
    module = None
    if exp.module is not None:
        module = load_genome(Path(_resolve(exp.module.network, base)))
    return Prepared(exp, worlds, module)


def campaign_tag(path: Path, campaign: Campaign, arm: Arm, seed: int) -> dict[str, Any]:
    held = campaign.held_out
    worlds = [load_world(_resolve(w, path.parent)).model_dump(mode="json") for w in held.worlds]
    return {"name": campaign.name, "arm": arm.name, "seed": seed,
            "arms": [a.name for a in campaign.arms], "threshold": campaign.threshold,
            "held_out": {"worlds": worlds, "episodes": held.episodes, "steps": held.steps}}


def campaign_runs(store: Store, name: str | None = None) -> dict[Slot, RunInfo]:
    """The DB's campaign runs (of campaign ``name``, if given), by grid cell."""
    out: dict[Slot, RunInfo] = {}
    for r in store.runs():
        tag = r.experiment.get("campaign")
        if tag and (name is None or tag["name"] == name):
            out[Slot(tag["arm"], int(tag["seed"]))] = r
    return out


class CampaignRunner:
    """Drives a campaign's unfinished runs to their end, ``concurrent`` at a time."""

    def __init__(
        self, store: Store, path: Path, campaign: Campaign, session: zenoh.Session,
        on_generation: Callable[[Slot, GenerationReport], None] | None = None,
        on_run_done: Callable[[Slot, int], None] | None = None,
        settings: DispatchSettings = DispatchSettings(),
    ):
        self.store, self.path, self.campaign, self.session = store, path, campaign, session
        self.on_generation, self.on_run_done, self.settings = on_generation, on_run_done, settings
        self.stopping = threading.Event()
        self._lock = threading.Lock()
        self._errors: list[BaseException] = []
        self.run_ids: dict[Slot, int] = {}

    def plan(self, resume: bool) -> list[tuple[Arm, int]]:
        """The cells still to run; refuses to start over a DB that already holds the campaign."""
        existing = campaign_runs(self.store, self.campaign.name)
        if existing and not resume:
            raise Ens3Error(f"{self.store.path} already holds campaign {self.campaign.name!r} "
                            f"({len(existing)} runs): go on with --resume")
        todo = []
        for arm, seed in self.campaign.grid():
            run = existing.get(Slot(arm.name, seed))
            prepared = prepare_arm(self.path, self.campaign, arm, seed)  # checks every arm now
            if run is not None:
                self._check_unchanged(run, prepared, arm, seed)
                self.run_ids[Slot(arm.name, seed)] = run.id
            if run is None or run.status != "finished":
                todo.append((arm, seed))
        return todo

    def _check_unchanged(self, run: RunInfo, prepared: Prepared, arm: Arm, seed: int) -> None:
        stored = run.experiment["experiment"]
        if stored != prepared.experiment.model_dump(mode="json"):
            raise Ens3Error(f"{self.path}: arm {arm.name} seed {seed} differs from run {run.id} "
                            "already in the DB (the campaign or experiment file changed); "
                            "use a new --db")

    def run(self, todo: list[tuple[Arm, int]]) -> None:
        """Run the cells; Ctrl-C/SIGTERM (KeyboardInterrupt here) stops every run as
        'interrupted' and re-raises. The first failing run stops the campaign and re-raises."""
        cells = iter(todo)
        threads = [threading.Thread(target=self._drive, args=(cells,), daemon=True,
                                    name=f"campaign-{i}")
                   for i in range(min(self.campaign.concurrent, len(todo)))]
        for t in threads:
            t.start()
        try:
            for t in threads:
                while t.is_alive():
                    t.join(0.2)
        except KeyboardInterrupt:
            self.stopping.set()
            for t in threads:
                t.join(30)
            raise
        if self._errors:
            raise self._errors[0]

    def _drive(self, cells: Iterator[tuple[Arm, int]]) -> None:
        while not self.stopping.is_set():
            with self._lock:  # ids in grid order: creation happens in the order cells are taken
                cell = next(cells, None)
                if cell is None:
                    return
                slot = Slot(cell[0].name, cell[1])
                run_id = self.run_ids.get(slot) or self._create(*cell)
                self.run_ids[slot] = run_id
            try:
                self._serve(slot, run_id)
            except Stopped:
                return
            except BaseException as exc:  # a failing run stops the campaign, loudly
                self._errors.append(exc)
                self.stopping.set()
                return
            if self.on_run_done:
                self.on_run_done(slot, run_id)

    def _create(self, arm: Arm, seed: int) -> int:
        prepared = prepare_arm(self.path, self.campaign, arm, seed)
        exp = prepared.experiment
        record = {**prepared.record(run_key(exp.name)),
                  "campaign": campaign_tag(self.path, self.campaign, arm, seed)}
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
