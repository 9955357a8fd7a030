"""ens3 from Python: the functions behind the CLI, for notebooks and scripts (docs/python.md).

Everything here is re-exported by ``ens3`` itself (``ens3.evaluate``, ``ens3.open_db``, …);
the CLI's ``evaluate`` and ``replay`` are built on these very functions, so a number printed
by ``ens3 evaluate`` is the number :func:`evaluate` returns. The simulator, the store and the
coordinator are imported only when a function needs them: ``import ens3`` stays cheap.

Errors in what a caller gives (a file, a world name, a seed) raise
:class:`ens3.Ens3Error` with a one-line message naming it, as the CLI prints them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

from ens3.common import limits as L
from ens3.common.errors import Ens3Error, validated
from ens3.common.experiment import Experiment, load_experiment, parse_experiment
from ens3.common.network import Genome, save_genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import World, builtin_worlds
from ens3.common.world import load_world as _load_world

if TYPE_CHECKING:
    from ens3.coordinator.store.lineage import LineageStep
    from ens3.coordinator.store.queries import GenerationPoint, Ranked, RunSummary
    from ens3.coordinator.store.records import ChampionRecord, IndividualInfo, RunInfo
    from ens3.coordinator.store.sqlite import Store
    from ens3.worker.episode import EpisodeResult

__all__ = [
    "Evaluation", "RunDB", "RunResult", "evaluate", "load_experiment", "load_network",
    "load_world", "open_db", "replay", "resume_run", "run_experiment", "save_network", "worlds",
]

NetworkArg = Genome | str | Path
WorldArg = World | str | Path
TaskArg = TaskConfig | str | None
Start = tuple[float, float, float]  # x mm, y mm, theta degrees
MAX_EPISODES = 100_000  # of one evaluate call, as ``ens3 evaluate --episodes``


# ---- networks and worlds ------------------------------------------------------------------------


def load_network(source: str | Path) -> Genome:
    """A network: an ``ens3.network/1`` JSON file, or an individual of a run database named
    ``DB:ID``, ``DB:RUN/ID``, ``DB:best`` or ``DB:RUN/best`` (read-only)."""
    from ens3.coordinator.netref import resolve_network

    return resolve_network(source)


def save_network(network: Genome, path: str | Path) -> None:
    """Write ``network`` as an ``ens3.network/1`` JSON file (what :func:`load_network` reads)."""
    save_genome(network, path)


def load_world(world: WorldArg) -> World:
    """A built-in world by name (:func:`worlds` lists them) or a world TOML file."""
    return world if isinstance(world, World) else _load_world(str(world))


def worlds() -> list[str]:
    """The names of the built-in worlds."""
    return builtin_worlds()


def _network(network: NetworkArg) -> Genome:
    return network if isinstance(network, Genome) else load_network(network)


def _task(task: TaskArg, genome: Genome, steps: int | None) -> TaskConfig:
    """The task: a config, a kind, or (None) the one the network's input count implies."""
    from ens3.coordinator.netref import task_for

    length = None if steps is None else _count("steps", steps, L.MAX_STEPS)
    if not isinstance(task, TaskConfig):
        return task_for(task, genome, length)
    return task if length is None else validated(TaskConfig, {**task.model_dump(),
                                                               "steps": length}, "task")


def _count(name: str, value: Any, top: int, low: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= top:
        raise Ens3Error(f"{name}: expected an integer in {low}..{top}, got {value!r}")
    return value


def _start(start: Sequence[float] | None) -> Start | None:
    if start is None:
        return None
    try:
        x, y, theta = (float(v) for v in start)
    except (TypeError, ValueError):
        raise Ens3Error(f"start: expected (x mm, y mm, theta degrees), got {start!r}") from None
    if not all(math.isfinite(v) for v in (x, y, theta)):
        raise Ens3Error(f"start: expected finite numbers, got {start!r}")
    return x, y, theta


# ---- episodes -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Evaluation:
    """A network's episodes in one world: ``episodes[k]`` ran with ``seeds[k]``."""

    network: Genome
    world: World
    task: TaskConfig
    seeds: list[int]
    episodes: list[EpisodeResult]

    @property
    def mean_fitness(self) -> float:
        """The mean of the episodes' fitness (what ``ens3 evaluate`` prints as ``mean``)."""
        return sum(r.fitness for r in self.episodes) / len(self.episodes)

    @property
    def fitness(self) -> float:
        """ens3's fitness of the network over these episodes: their mean minus the task's
        network cost, as the coordinator scores an individual."""
        return self.task.total_fitness([r.fitness for r in self.episodes],
                                       len(self.network.hidden_ids), len(self.network.synapses))


def evaluate(
    network: NetworkArg, world: WorldArg, *, episodes: int = 1, seed: int = 0,
    task: TaskArg = None, steps: int | None = None, start: Sequence[float] | None = None,
    trace: bool = False, robot: RobotConfig | None = None,
) -> Evaluation:
    """Run ``network`` for ``episodes`` episodes in ``world`` (in lockstep batches), exactly
    ``ens3 evaluate NET --world W --episodes N --seed S``: episode k uses the seed
    ``cli_episode_seed(seed, k)``.

    ``task`` is ``"obstacle"``, ``"phototaxis"``, a :class:`TaskConfig`, or None (from the
    network's 8 or 16 inputs); ``steps`` sets the episode length (default 2000); ``start`` is
    ``(x mm, y mm, theta degrees)`` for every episode (default: drawn from the world);
    ``trace`` keeps each episode's step-by-step record.
    """
    from ens3.worker.evaluate import evaluate_episodes

    genome, w = _network(network), load_world(world)
    n = _count("episodes", episodes, MAX_EPISODES)
    cfg, pose = _task(task, genome, steps), _start(start)
    seeds = [cli_episode_seed(_count("seed", seed, L.MAX_ID, 0), k) for k in range(n)]
    results = evaluate_episodes([genome] * n, [w] * n, robot or RobotConfig(), cfg, seeds,
                                [pose] * n, trace=trace)
    return Evaluation(genome, w, cfg, seeds, results)


def replay(
    network: NetworkArg, world: WorldArg, *, seed: int = 0, episode: int = 0,
    task: TaskArg = None, steps: int | None = None, start: Sequence[float] | None = None,
    robot: RobotConfig | None = None,
) -> EpisodeResult:
    """Episode ``episode`` of :func:`evaluate` with ``seed``, with its trace (``.trace``: poses,
    sensors, inputs, activities, outputs per step) — what ``ens3 replay`` draws."""
    from ens3.worker.evaluate import evaluate_episode

    genome, w = _network(network), load_world(world)
    cfg, pose = _task(task, genome, steps), _start(start)
    k = _count("episode", episode, L.MAX_ID, 0)
    return evaluate_episode(genome, w, robot or RobotConfig(), cfg,
                            cli_episode_seed(_count("seed", seed, L.MAX_ID, 0), k),
                            start=pose, trace=True)


# ---- run databases ------------------------------------------------------------------------------


class RunDB:
    """A run database opened read-only — safe while a run writes it. Close it, or use ``with``.

    ``run`` None means the newest run of the file; ``individual`` is a number, ``"best"`` (the
    fittest of the last completed generation), ``"champion"`` (the one the run chose on its
    validation worlds) or ``"RUN/ID"`` as on the command line.
    """

    def __init__(self, store: Store):
        self._store = store

    @property
    def path(self) -> Path:
        return self._store.path

    def runs(self) -> list[RunSummary]:
        """Every run of the file, oldest first: status, generations, best fitness."""
        return self._store.run_summaries()

    def run(self, run: int | None = None) -> RunInfo:
        """A run's record: name, seed, status, its experiment and live parameters."""
        from ens3.coordinator.reports import pick_run

        return pick_run(self._store, run)

    def history(self, run: int | None = None) -> list[GenerationPoint]:
        """Every completed generation in order, with its statistics (best, mean, sizes)."""
        return self._store.history(self.run(run).id)

    def best(self, run: int | None = None, generation: int | None = None,
             top: int = 5) -> list[Ranked]:
        """The ``top`` fittest members of a completed generation (default: the last)."""
        from ens3.coordinator.reports import completed_generation

        run_id = self.run(run).id
        g = completed_generation(self._store, run_id, generation)
        return self._store.ranked(run_id, g, _count("top", top, L.MAX_ID))

    def individual(self, individual: int | str = "best",
                   run: int | None = None) -> IndividualInfo:
        """One individual: its genome, parent, birth generation and mutations."""
        from ens3.coordinator.reports import find_individual

        run_id, number, champion = self._ref(individual, run)
        return find_individual(self._store, run_id, number, champion)[1]

    def network(self, individual: int | str = "best", run: int | None = None) -> Genome:
        """An individual's network, ready for :func:`evaluate` or :func:`save_network`."""
        from ens3.common.network import parse_genome

        return parse_genome(self.individual(individual, run).genome, f"{self.path}:{individual}")

    def lineage(self, individual: int | str = "best", run: int | None = None,
                descendants: bool = False) -> list[LineageStep]:
        """Its ancestry back to the initial population (itself first) or, ``descendants``,
        it and all its offspring — each with its mutations and fitness (``ens3 lineage``)."""
        from ens3.coordinator.reports import find_individual

        run_id, number, champion = self._ref(individual, run)
        found_run, me = find_individual(self._store, run_id, number, champion)
        return self._store.lineage(found_run, me.number, forward=descendants)

    def champion(self, run: int | None = None) -> ChampionRecord:
        """The champion the run chose on its validation worlds (an experiment's ``[champion]``):
        its number, successes of its validation episodes, every candidate's successes per
        world. Its network: ``network("champion")``. Without a ``[champion]`` section, or
        before the run chose, an :class:`Ens3Error` says so (never the fittest instead)."""
        from ens3.coordinator.reports import champion_of

        return champion_of(self._store, self.run(run).id)

    def _ref(self, individual: int | str,
             run: int | None) -> tuple[int | None, int | None, bool]:
        from ens3.coordinator.netref import parse_individual

        if isinstance(individual, int) and not isinstance(individual, bool):
            return run, individual, False
        ref = parse_individual(str(individual), self.path)
        return (ref.run if ref.run is not None else run), ref.number, ref.champion

    def close(self) -> None:
        self._store.close()

    def __enter__(self) -> RunDB:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def open_db(path: str | Path) -> RunDB:
    """Open a run database (``ens3 run`` writes them) read-only."""
    from ens3.coordinator.store.sqlite import Store

    return RunDB(Store.open(path, readonly=True))


# ---- experiments --------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunResult:
    """Where a run went: its database and its id there."""

    db: Path
    run: int

    def open(self) -> RunDB:
        """The run's database, read-only."""
        return open_db(self.db)


def run_experiment(
    experiment: Experiment | dict[str, Any] | str | Path, *, db: str | Path | None = None,
    seed: int | None = None, generations: int | None = None, base: str | Path | None = None,
) -> RunResult:
    """Evolve ``experiment`` in this process (``ens3 run --inline``): a TOML file, an
    :class:`Experiment`, or its fields as a dict. World and module files are relative to the
    file or, for a config, to ``base`` (default: the working directory). ``db`` defaults to
    ``runs/NAME-TIME.sqlite``. One line per generation goes to stdout. If it is interrupted
    (Ctrl-C) the run is saved as such and :func:`resume_run` goes on with it."""
    from ens3.coordinator.runner import create_run, prepare, prepare_experiment

    if seed is not None:
        seed = _count("seed", seed, L.MAX_ID, 0)
    if generations is not None:
        generations = _count("generations", generations, L.MAX_GENERATIONS)
    if isinstance(experiment, str | Path):
        prepared = prepare(experiment, seed)
    else:
        exp = experiment if isinstance(experiment, Experiment) \
            else parse_experiment(experiment, "experiment")
        prepared = prepare_experiment(exp, Path(base or "."), seed)
    path = Path(db) if db is not None else _default_db(prepared.experiment.name)
    return _coordinate(path, lambda store: create_run(store, prepared, generations))


def resume_run(db: str | Path) -> RunResult:
    """Go on with the unfinished run of ``db`` in this process (``ens3 run --resume DB
    --inline``); it ends with the lineage an uninterrupted run would have had."""
    from ens3.coordinator.runner import resumable_run

    return _coordinate(Path(db), resumable_run)


def _coordinate(path: Path, pick: Any) -> RunResult:
    from ens3.coordinator.runner import Transport, coordinate
    from ens3.coordinator.store.sqlite import Store

    with Store.open(path) as store:
        run_id = int(pick(store))
        coordinate(store, run_id, Transport(inline=True))
    return RunResult(path, run_id)


def _default_db(name: str) -> Path:
    Path("runs").mkdir(exist_ok=True)
    return Path("runs") / f"{name}-{datetime.now():%Y%m%d-%H%M%S}.sqlite"
