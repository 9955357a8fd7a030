"""The ENS³ loop, p(t+1) = S·E·V p(t) (Pasemann et al., section 2), over two seams.

* a store (``ens3.coordinator.store.records.RunStore``: the SQLite store, or the in-memory fake), which
  holds generations, individuals, jobs and evaluations;
* a job dispatcher (``ens3.coordinator.dispatch.protocol.Dispatcher``: zenoh workers, or
  inline evaluation), which gets a generation's jobs evaluated and returns when the last one
  is in.

E happens in the workers; S and V happen here, seeded by (run seed, generation), so the lineage
depends on nothing but the seed and the DB — not on how many workers ran or when the coordinator
restarted. Finishing generation g and creating g+1 is one store transaction.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np

from ens3.common.errors import Ens3Error
from ens3.common.experiment import Experiment
from ens3.common.live import LiveParams
from ens3.common.manifest import Manifest, ManifestJob, inline_payload
from ens3.common.network import Genome
from ens3.common.seeding import breeding_rng, episode_seed, lamp_seed
from ens3.common.task import TaskConfig
from ens3.common.world import World
from ens3.coordinator.algorithms.registry import make_strategy
from ens3.coordinator.algorithms.strategy import Proposal, Strategy
from ens3.coordinator.champion import select_champion
from ens3.coordinator.dispatch.protocol import Dispatcher
from ens3.coordinator.store.records import (
    EvaluationInfo,
    FinishedGeneration,
    MemberInfo,
    NewIndividual,
    NewJob,
    NewMember,
    RunStore,
)

TRANSFER_EPISODE = 10_000  # robot episodes are numbered apart from the sim ones


@dataclass(frozen=True)
class GenerationReport:
    """What the progress display shows after a generation is scored."""

    generation: int
    stage: int
    stats: dict[str, Any]
    elapsed_s: float


# -- E: scoring -------------------------------------------------------------------------------


def score(
    members: Sequence[MemberInfo], evaluations: Sequence[EvaluationInfo], task: TaskConfig
) -> dict[int, float]:
    """Total fitness per individual: mean over its episodes (``task.worst_share``) − cost terms
    (docs/design.md §3).

    An individual whose every episode was quarantined scores as the worst of the generation.
    """
    by_number: dict[int, list[tuple[int, float]]] = defaultdict(list)
    for e in evaluations:
        by_number[e.number].append((e.episode, e.fitness))
    fitness: dict[int, float] = {}
    for m in members:
        eps = sorted(by_number.get(m.number, []))  # episode order: sums are reproducible
        if eps:
            fitness[m.number] = task.total_fitness([f for _, f in eps], m.hidden, m.synapses)
    worst = min(fitness.values(), default=0.0)
    return {m.number: fitness.get(m.number, worst) for m in members}


def generation_stats(members: Sequence[MemberInfo], fitness: dict[int, float]) -> dict[str, Any]:
    values = np.array([fitness[m.number] for m in members])
    best = members[int(np.argmax(values))]  # first of equals: argmax is stable
    return {
        "size": len(members),
        "best": float(values.max()),
        "mean": float(values.mean()),
        "best_individual": best.number,
        "best_hidden": best.hidden,
        "best_synapses": best.synapses,
        "mean_hidden": float(np.mean([m.hidden for m in members])),
        "mean_synapses": float(np.mean([m.synapses for m in members])),
    }


# -- stages -----------------------------------------------------------------------------------


def next_stage(exp: Experiment, stage: int, generation: int, best: float) -> int:
    """Incremental evolution: leave a stage at its generation or when the best passes its bar."""
    if stage >= len(exp.stages) - 1:
        return stage
    s = exp.stages[stage]
    if s.until_generation is not None and generation >= s.until_generation:
        return stage + 1
    if s.until_fitness is not None and best >= s.until_fitness:
        return stage + 1
    return stage


class Candidate(Protocol):
    """Anything with a number and a genome: a member, a new individual, a stored individual."""

    @property
    def number(self) -> int: ...
    @property
    def genome(self) -> dict[str, Any]: ...


def episode_worlds(worlds: Sequence[dict[str, Any]], run_seed: int, generation: int,
                   episodes: int) -> list[dict[str, Any]]:
    """The stage's world for each episode of a generation's selection jobs: episode k runs in
    ``worlds[k mod n]`` (a stage of several worlds: every evaluation meets each of them). Lamps
    a world draws (a ``region``) are drawn here, once per episode number, so every individual
    of the generation meets the same lamps in its episode k (common random numbers: a lucky
    lamp does not decide selection), and the next generation meets new ones."""
    out = []
    for k in range(episodes):
        world = worlds[k % len(worlds)]  # without a region: the world as checked at the start
        if any(isinstance(lamp, dict) and lamp.get("region") for lamp in world.get("lights", [])):
            world = World.model_validate(world).for_episode(
                lamp_seed(run_seed, generation, k)).model_dump(mode="json")
        out.append(world)
    return out


def transfer_jobs(
    run_id: int, exp: Experiment, ind: Candidate, world: dict[str, Any],
    task: TaskConfig, episodes: int, generation: int,
) -> list[NewJob]:
    """Robot episodes for one individual (a transfer test); never part of selection by default."""
    steps = exp.robot_tests.steps or task.steps
    robot = exp.robot.model_dump(mode="json")
    jobs = []
    for k in range(episodes):
        episode = TRANSFER_EPISODE + k
        seed = episode_seed(exp.seed, generation, ind.number, episode)
        payload = {"genome": ind.genome, "world": world, "robot": robot,
                   "task": task.model_dump(mode="json"), "seed": seed, "steps": steps,
                   "start": None, "trace": True}
        jobs.append(NewJob(run_id, None, ind.number, episode, seed, "robot", "transfer", payload))
    return jobs


# -- proposals into rows ----------------------------------------------------------------------


@dataclass(frozen=True)
class Numbered:
    """A generation's proposals as the loop numbers them: ``numbers[i]`` is proposal ``i``'s
    (a kept one keeps its parent's, new ones count on from ``first``), and the rows to write."""

    numbers: list[int]
    individuals: list[NewIndividual]
    roster: list[NewMember]


def number(proposals: Sequence[Proposal], previous: Sequence[int], first: int,
           generation: int) -> Numbered:
    """Number ``proposals`` of ``generation``; ``previous``: the numbers of the proposals told
    last (parents are indices into it); ``first``: the first free number of the run."""
    numbers: list[int] = []
    individuals: list[NewIndividual] = []
    roster: list[NewMember] = []
    for p in proposals:
        parent = None if p.parent is None else previous[p.parent]
        if p.kept:
            assert parent is not None, "a kept proposal names the member it keeps"
            numbers.append(parent)
            roster.append(NewMember(parent, "elite" if p.elite else "survivor"))
            continue
        n = first + len(individuals)
        numbers.append(n)
        individuals.append(_row(n, p, parent, generation))
        role = "child" if parent is not None or generation > 0 else "initial"
        roster.append(NewMember(n, role))
    return Numbered(numbers, individuals, roster)


def _row(n: int, p: Proposal, parent: int | None, generation: int) -> NewIndividual:
    """The lineage row of a new individual."""
    return NewIndividual(number=n, genome=p.genome.model_dump(exclude_none=True),
                         parent_number=parent, birth_generation=generation,
                         mutations=list(p.mutations), hidden=len(p.genome.hidden_ids),
                         synapses=len(p.genome.synapses))


# -- the loop ---------------------------------------------------------------------------------


class Evolution:
    """Drives one run through its generations; resumes from whatever the store holds."""

    def __init__(
        self,
        store: RunStore,
        dispatcher: Dispatcher,
        run_id: int,
        experiment: Experiment,
        worlds: Sequence[Sequence[dict[str, Any]]],
        params: Callable[[], LiveParams],
        module: Genome | None = None,
        on_generation: Callable[[GenerationReport], None] | None = None,
        clear_stage_request: Callable[[], None] | None = None,
        strategy: Strategy | None = None,
    ):
        self.store, self.dispatcher, self.run_id = store, dispatcher, run_id
        self.exp, self.params = experiment, params
        self.worlds = [list(ws) for ws in worlds]  # per stage, its worlds in episode order
        self.module = module
        self.on_generation = on_generation
        self.clear_stage_request = clear_stage_request
        self.strategy: Strategy[Any] = strategy or make_strategy(experiment, module)
        self.state: Any = None  # the strategy's, of its own type: the loop only hands it on
        self.numbers: list[int] = []  # the numbers of the proposals asked last, in order

    def run(self) -> None:
        """Evaluate, select, vary until the configured number of generations is done."""
        g = self._resume_or_start()
        while g is not None:
            g = self._step(g)
        select_champion(self.store, self.dispatcher, self.run_id, self.exp)  # [champion] only
        self.store.set_run_status(self.run_id, "finished")

    def _resume_or_start(self) -> int | None:
        last = self.store.last_generation(self.run_id)
        if last is None:
            self._create_initial()
            return 0
        if last.completed_at is not None:
            return None
        self.state = self._restore(last.index)
        return last.index

    def _create_initial(self) -> None:
        p = self.params()
        self.state = self.strategy.init(p)
        rows = self._ask(0, p, first=0)
        self.store.start_generation(self.run_id, 0, 0, self._world_name(0), rows.individuals,
                                    rows.roster, self._jobs(0, 0, rows.individuals, p))

    def _ask(self, g: int, p: LiveParams, first: int) -> Numbered:
        proposals, self.state = self.strategy.ask(self.state, p, breeding_rng(self.exp.seed, g))
        rows = number(proposals, self.numbers, first, g)
        self.numbers = rows.numbers
        return rows

    def _tell(self, fitness: dict[int, float]) -> None:
        self.state = self.strategy.tell(self.state, [fitness[n] for n in self.numbers])

    def _restore(self, g: int) -> Any:
        """The strategy state as it was when generation ``g`` was asked for (module docstring
        of ens3/coordinator/algorithms/strategy.py: re-derived from the DB, not pickled)."""
        p = self.params()
        stored = self.store.members(self.run_id, g)
        if not self.strategy.replays:
            self.numbers = [m.number for m in stored]
            return self.strategy.restore(p, [Genome.model_validate(m.genome) for m in stored])
        self.state, first = self.strategy.init(p), 0
        for h in range(g + 1):
            rows = self._ask(h, p, first)
            first += len(rows.individuals)
            stored = self.store.members(self.run_id, h)
            if sorted(rows.numbers) != sorted(m.number for m in stored):
                raise Ens3Error(f"run {self.run_id}: replaying {self.strategy.name} does not give "
                                f"the stored generation {h}; the DB was made by other code")
            if h < g:
                self._tell({m.number: float(m.fitness) for m in stored if m.fitness is not None})
        return self.state

    def _step(self, g: int) -> int | None:
        started = time.monotonic()
        self.dispatcher.wait(self.run_id, g)
        waited = time.monotonic() - started
        p = self.params()
        members = self.store.members(self.run_id, g)
        fitness = score(members, self.store.evaluations(self.run_id, g), p.task)
        stats = generation_stats(members, fitness)
        info = self.store.last_generation(self.run_id)
        stage = info.stage if info else 0
        timings = {"evaluate_s": round(waited, 3)}
        transfer = self._transfer_jobs(g, stage, members, stats, p)
        if g + 1 >= p.generations:
            self.store.finish_generation(self.run_id, g, stats, fitness, timings)
            self.store.create_jobs(transfer)
            self._report(g, stage, stats, started)
            return None
        self._create_next(g, stage, members, fitness, stats, timings, p, transfer)
        self._report(g, stage, stats, started)
        return g + 1

    def _create_next(
        self, g: int, stage: int, members: list[MemberInfo], fitness: dict[int, float],
        stats: dict[str, Any], timings: dict[str, Any], p: LiveParams, transfer: list[NewJob],
    ) -> None:
        new_stage = next_stage(self.exp, stage, g + 1, stats["best"])
        if p.stage is not None:  # a stage asked for with `ens3 set stage=K`
            new_stage = min(max(p.stage, 0), len(self.exp.stages) - 1)
        self._tell(fitness)
        rows = self._ask(g + 1, p, self.store.next_number(self.run_id))
        children, roster = rows.individuals, rows.roster
        genomes: dict[int, MemberInfo | NewIndividual] = {m.number: m for m in members}
        genomes.update((c.number, c) for c in children)
        evaluated = [genomes[r.number] for r in roster]
        jobs = self._jobs(g + 1, new_stage, evaluated, p)
        if self.exp.robot_tests.in_selection:  # robot episodes count like sim ones
            alive = {m.number for m in roster}
            jobs += [replace(j, generation=g + 1, purpose="selection") for j in transfer
                     if j.number in alive]
        else:
            jobs += transfer
        finish = FinishedGeneration(g, stats, fitness, timings)
        self.store.start_generation(self.run_id, g + 1, new_stage, self._world_name(new_stage),
                                    children, roster, jobs, finish)
        if p.stage is not None and self.clear_stage_request:
            self.clear_stage_request()

    def _jobs(
        self, g: int, stage: int, individuals: Sequence[MemberInfo | NewIndividual], p: LiveParams
    ) -> list[NewJob]:
        worlds = episode_worlds(self.worlds[stage], self.exp.seed, g, p.task.episodes)
        manifest = Manifest(worlds=[World.model_validate(w) for w in worlds],
                            robot=self.exp.robot, task=self.exp.stages[stage].task_for(p.task),
                            steps=p.task.steps)
        digest, jobs = manifest.digest(), []
        for ind in sorted(individuals, key=lambda i: i.number):
            genome = Genome.model_validate(ind.genome)
            for ep in range(len(worlds)):  # episode k runs in the manifest's world k
                seed = episode_seed(self.exp.seed, g, ind.number, ep)
                job = ManifestJob(manifest=digest, genome=genome, seed=seed, episode=ep, world=ep)
                jobs.append(NewJob(self.run_id, g, ind.number, ep, seed, "sim", "selection",
                                   inline_payload(manifest, job)))
        return jobs

    def _transfer_jobs(
        self, g: int, stage: int, members: list[MemberInfo], stats: dict[str, Any], p: LiveParams
    ) -> list[NewJob]:
        """Robot jobs for the champion of generation g, every ``evaluate_best_every`` generations."""
        every = self.exp.robot_tests.evaluate_best_every
        if not every or (g + 1) % every:
            return []
        best = next(m for m in members if m.number == stats["best_individual"])
        return transfer_jobs(self.run_id, self.exp, best, self.worlds[stage][0],
                             self.exp.stages[stage].task_for(p.task),
                             self.exp.robot_tests.episodes, g)

    def _world_name(self, stage: int) -> str:
        names = zip(self.worlds[stage], self.exp.stages[stage].world_names, strict=True)
        return " + ".join(str(w.get("name", name)) for w, name in names)

    def _report(self, g: int, stage: int, stats: dict[str, Any], started: float) -> None:
        if self.on_generation:
            self.on_generation(GenerationReport(g, stage, stats, time.monotonic() - started))
