"""Results are checked, not believed (docs/deploy.md, "Trust model"; docs/limits.md).

An episode is deterministic in (genome, world, seed): the coordinator can re-compute any
result in a lockstep batch of its own (``ens3.worker.job.run_jobs``, the workers' very code).
When every selection job of a generation is in, and before selection makes anyone a parent,
an elite or the champion, ``Verifier.check`` re-computes

* every result of an identity on probation: one this coordinator process has not yet seen
  give ``probation`` results that held (a new or stolen certificate lies from its first
  result, or never: it cannot lie its way into a lineage unseen);
* every episode of the ``top`` individuals by mean episode fitness (the elites and the
  individuals with most offspring under Poisson ranking: a liar must claim a high fitness to
  matter, and so lands here), and
* a random ``spot_rate`` share of the other episodes (liars that never reach the top).

A result differing from the re-computation by more than ``TOLERANCE`` (relative, or in its
steps) names a liar: the dispatcher quarantines that identity, discards all its results of the
generation and re-dispatches them (``Store.discard``). Choosing the spot checks at random
changes nothing in an honest run's lineage: re-computed results equal the workers'. Robot
episodes cannot be re-computed and are not checked (robot-workers are their own role).
"""

from __future__ import annotations

import random
import secrets
from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field

from ens3.common.messages import JobSpec
from ens3.coordinator.store.records import DoneJobInfo

TOP = 3  # individuals per generation whose episodes are all re-computed
SPOT_RATE = 0.05  # share of the other episodes re-computed at random
PROBATION = 32  # every result of an identity is re-computed until this many held
# Same code, same inputs: bit-identical in practice; the margin covers a different CPU's libm.
TOLERANCE = 1e-6


@dataclass(frozen=True)
class Lie:
    job_id: int
    worker: str
    claimed: tuple[float, int]
    found: tuple[float, int]


@dataclass
class Verifier:
    top: int = TOP
    spot_rate: float = SPOT_RATE
    rng: random.Random = field(default_factory=lambda: random.Random(secrets.randbits(64)))
    probation: int = PROBATION
    checked: dict[int, str] = field(default_factory=dict)  # job → the worker whose result held
    # worker → its results that held; the process's dispatchers share one (runner.ZenohLink),
    # each from its own thread: an increment lost to a race only lengthens a probation.
    held: Counter[str] = field(default_factory=Counter)
    evaluations: int = 0  # episodes re-computed so far

    def choose(self, done: Sequence[DoneJobInfo]) -> list[DoneJobInfo]:
        """The results to re-compute now (none already confirmed for the same worker)."""
        sim = [d for d in done if d.target == "sim"]
        episodes: dict[int, list[float]] = defaultdict(list)
        for d in sim:
            episodes[d.number].append(d.fitness)
        means = {n: sum(f) / len(f) for n, f in episodes.items()}
        best = set(sorted(means, key=lambda n: (-means[n], n))[: self.top])
        chosen = [d for d in sim if d.number in best or self.held[d.worker_id] < self.probation
                  or self.rng.random() < self.spot_rate]
        return [d for d in chosen if self.checked.get(d.id) != d.worker_id]

    def check(self, done: Sequence[DoneJobInfo]) -> list[Lie]:
        """Re-compute the chosen results; the ones that do not hold."""
        from ens3.worker.job import run_jobs  # the simulator loads only where it is used

        chosen = self.choose(done)
        if not chosen:
            return []
        found = run_jobs([(d.id, JobSpec.model_validate(d.payload)) for d in chosen])
        self.evaluations += len(chosen)
        lies = []
        for d, r in zip(chosen, found, strict=True):
            if r.error is None and agrees(d.fitness, d.steps, r.fitness, r.steps):
                self.checked[d.id] = d.worker_id
                self.held[d.worker_id] += 1
            else:
                lies.append(Lie(d.id, d.worker_id, (d.fitness, d.steps), (r.fitness, r.steps)))
        if len(self.checked) > 1_000_000:  # old generations' jobs are never asked again
            self.checked.clear()
        return lies


def agrees(fitness: float, steps: int, found_fitness: float, found_steps: int) -> bool:
    return steps == found_steps and abs(fitness - found_fitness) <= TOLERANCE * max(
        1.0, abs(found_fitness))
