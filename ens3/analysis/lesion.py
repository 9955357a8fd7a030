"""Lesion experiments: how much of the behaviour each synapse carries.

The paper explains its best obstacle avoider by the output neuron's self-excitation w^s > 1
(a hysteresis element) and checked it "by changing the positive self-excitation w^s > 1 by
hand, and loading the manipulated network again" (section 3.1). This module does that
systematically: every synapse removed in turn, and every self-connection scaled by 0, 0.5 and
1.5 (0 is its removal). Each variant, and the intact network, is run on the SAME episode seeds
(``common.seeding.cli_episode_seed(seed, k)``: same start poses, same sensor and wheel noise
draws as far as the runs agree), so a difference in fitness is the lesion's doing, not luck.
Fitness is the task's total (mean over episodes minus the network cost), as selection sees it.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context

from ens3.analysis.edit import Edge, delete_synapse, find_synapse, scale_weight
from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import World
from ens3.worker.evaluate import check_fits, evaluate_episodes
from ens3.worker.fitness import total_fitness

SELF_SCALES = (0.0, 0.5, 1.5)


@dataclass(frozen=True)
class Lesion:
    """One manipulated copy of the network."""

    name: str  # "3->9 removed" or "9->9 x0.5" (scaled)
    source: int
    target: int
    weight: float  # before
    new_weight: float | None  # after; None = removed
    genome: Genome


@dataclass(frozen=True)
class Score:
    """A network's fitness over the episodes of the study."""

    fitness: float
    episodes: list[float]
    bumped: int


@dataclass(frozen=True)
class LesionResult:
    """One row of the table: a lesion and what it did to the fitness."""

    lesion: str
    source: int
    target: int
    weight: float
    new_weight: float | None
    fitness: float
    delta: float  # fitness − intact fitness
    bumped: int


@dataclass(frozen=True)
class Setting:
    """Where and how every variant is run (picklable, for worker processes)."""

    world: World
    robot: RobotConfig
    task: TaskConfig
    seeds: list[int]


def lesions(
    genome: Genome, only: Sequence[Edge] = (), scales: Sequence[float] = SELF_SCALES
) -> list[Lesion]:
    """Every synapse (or those in ``only``) removed in turn; every self-connection scaled by each
    of ``scales``. A synapse in ``only`` that the network lacks is an Ens3Error."""
    for edge in only:
        find_synapse(genome, edge)
    out = []
    for s in genome.synapses:
        edge = (s.source, s.target)
        if only and edge not in only:
            continue
        if s.source != s.target:
            out.append(Lesion(f"{s.source}->{s.target} removed", *edge, s.weight, None,
                              delete_synapse(genome, edge)))
            continue
        for f in scales:
            out.append(Lesion(f"{s.source}->{s.target} x{f:g}", *edge, s.weight, s.weight * f + 0.0,
                              scale_weight(genome, edge, f)))
    return out


def episode_seeds(seed: int, episodes: int) -> list[int]:
    """The seeds of ``ens3 evaluate --seed S --episodes K``: the same for every variant."""
    return [cli_episode_seed(seed, k) for k in range(episodes)]


def score(genome: Genome, setting: Setting) -> Score:
    """Run ``genome`` once per seed; its total fitness and how many episodes ended in a bump."""
    return scores([genome], setting)[0]


def scores(genomes: Sequence[Genome], setting: Setting) -> list[Score]:
    """:func:`score` of every genome, all their episodes in one lockstep batch."""
    seeds = list(setting.seeds)
    n = len(seeds)
    results = evaluate_episodes([g for g in genomes for _ in seeds], [setting.world] * n * len(genomes),
                                setting.robot, setting.task, seeds * len(genomes))
    out = []
    for i, genome in enumerate(genomes):
        mine = results[i * n : (i + 1) * n]
        raw = [r.fitness for r in mine]
        out.append(Score(total_fitness(raw, genome, setting.task), raw, sum(r.bumped for r in mine)))
    return out


def _score_chunk(args: tuple[list[Genome], Setting]) -> list[Score]:
    return scores(*args)


def study(
    genome: Genome, setting: Setting, jobs: int = 1, only: Sequence[Edge] = ()
) -> tuple[Score, list[LesionResult]]:
    """The intact network's score and one result per lesion, largest effect (|Δ|) first.

    ``only`` restricts the study to those synapses; ``jobs`` > 1 spreads the variants over
    that many (spawned: no state shared with this process) processes; the numbers do not
    change.
    """
    check_fits(genome, setting.task)
    variants = lesions(genome, only)
    work = [genome] + [v.genome for v in variants]
    if jobs > 1 and len(work) > 1:  # a lockstep batch per process
        chunks = [(work[i::jobs], setting) for i in range(min(jobs, len(work)))]
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
            parts = list(pool.map(_score_chunk, chunks))
        got = [s for part in parts for s in part]
        order = [i for c in range(len(chunks)) for i in range(c, len(work), jobs)]
        found = [got[order.index(i)] for i in range(len(work))]
    else:
        found = scores(work, setting)
    intact = found[0]
    rows = [LesionResult(v.name, v.source, v.target, v.weight, v.new_weight, s.fitness,
                         s.fitness - intact.fitness, s.bumped)
            for v, s in zip(variants, found[1:], strict=True)]
    rows.sort(key=lambda r: (-abs(r.delta), r.lesion))
    return intact, rows
