"""A fixed re-evaluation of each generation's best, for "reached the threshold" (``ens3 compare``).

A generation's best fitness is the best of one noisy training evaluation: the luckiest of ~30
individuals on that generation's episodes, so it overstates the best individual's worth and a
run can "reach" a threshold on one lucky episode. Here each generation's best individual is
run again on ``episodes`` fixed episodes — the same seeds (``episode_seed(seed,
REEVAL_GENERATION, 0, k)``) and drawn lamps for every generation, run and arm — in the world(s)
of its generation's stage, with that stage's task, and scored as in training: the mean episode
fitness minus the size costs. An individual that is the best of several generations in the
same stage is run once. Episodes run in lockstep batches on this machine's simulator.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from ens3.common.campaign import Reevaluate
from ens3.common.network import Genome
from ens3.common.seeding import episode_seed
from ens3.common.world import World
from ens3.coordinator.algorithms.registry import parse_experiment
from ens3.coordinator.evolution import episode_worlds
from ens3.coordinator.runs import stored_stage_worlds
from ens3.worker.evaluate import evaluate_episodes
from ens3.worker.fitness import cost

REEVAL_GENERATION = 2_000_000  # never a real generation (nor the held-out re-test's)


def reevaluated_best(record: dict[str, Any], best: list[tuple[int, int]],
                     genomes: dict[int, Genome], how: Reevaluate) -> list[float]:
    """Per generation, the fixed re-evaluation of its best: ``best`` is (stage, individual
    number) per completed generation, in order; ``genomes`` holds every number it names."""
    exp = parse_experiment(record["experiment"])
    stage_worlds = stored_stage_worlds(record)
    scores: dict[tuple[int, int], float] = {}
    for stage in sorted({s for s, _ in best}):
        numbers = sorted({n for s, n in best if s == stage})
        task = exp.stages[stage].task_for(exp.task)
        worlds = [World.model_validate(w) for w in
                  episode_worlds(stage_worlds[stage], how.seed, REEVAL_GENERATION, how.episodes)]
        seeds = [episode_seed(how.seed, REEVAL_GENERATION, 0, k) for k in range(how.episodes)]
        runs = [genomes[n] for n in numbers for _ in range(how.episodes)]
        eps = evaluate_episodes(runs, worlds * len(numbers), exp.robot, task,
                                seeds * len(numbers))
        for i, n in enumerate(numbers):
            mine = eps[i * how.episodes:(i + 1) * how.episodes]
            scores[(stage, n)] = (sum(e.fitness for e in mine) / how.episodes
                                  - cost(genomes[n], task))
    return [scores[key] for key in best]


def numbers_needed(best: Iterable[tuple[int, int]]) -> set[int]:
    """The individuals a re-evaluation needs."""
    return {n for _, n in best}
