"""Results are checked, not believed (docs/deploy.md, "Trust model"; docs/limits.md).

An episode is deterministic in (genome, world, seed): the coordinator can re-compute any
result in a lockstep batch of its own (the evaluator it is given: ``ens3.worker.job.run_jobs``,
the workers' very code, passed in by the runner — dispatch imports no worker code).
When every selection job of a generation is in, and before selection makes anyone a parent,
an elite or the champion, ``Verifier.check`` re-computes

* every result of an identity on probation: one this coordinator process has not yet seen
  give ``probation`` results that held (a new or stolen certificate lies from its first
  result, or never: it cannot lie its way into a lineage unseen);
* every episode of the ``top`` individuals by mean episode fitness (the elites and the
  individuals with most offspring under Poisson ranking: a liar must claim a high fitness to
  matter, and so lands here), and
* a random ``spot_rate`` share of the other episodes (liars that never reach the top).

A result differing from the re-computation — its fitness by more than ``TOLERANCE`` (relative),
its steps, or whether it ``bumped`` — names a liar: the dispatcher quarantines that identity, discards all its results of the
generation and re-dispatches them (``Store.discard``). Choosing the spot checks at random
changes nothing in an honest run's lineage: re-computed results equal the workers'. Robot
episodes cannot be re-computed and are not checked (robot-workers are their own role).

The work is split so the costly part runs off the dispatcher's serving thread: ``choose``
(what to re-compute) and ``judge`` (what held; the ledger) on it, ``recompute`` (the
evaluator) on a thread of its own, while the dispatcher keeps answering leases, submits and
status (``ZenohDispatcher.wait``).
"""

from __future__ import annotations

import random
import secrets
from collections import Counter, defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from ens3.common.messages import JobSpec, Result
from ens3.coordinator.store.records import DoneJobInfo

TOP = 3  # individuals per generation whose episodes are all re-computed
SPOT_RATE = 0.05  # share of the other episodes re-computed at random
PROBATION = 32  # every result of an identity is re-computed until this many held
# Same code, same inputs: bit-identical in practice; the margin covers a different CPU's libm.
TOLERANCE = 1e-6

# What re-computes episodes: (job id, spec) pairs in, one result each, in order.
Evaluator = Callable[[Sequence[tuple[int, JobSpec]]], list[Result]]


@dataclass(frozen=True)
class Lie:
    job_id: int
    worker: str
    claimed: tuple[float, int, bool]  # fitness, steps, bumped
    found: tuple[float, int, bool]


@dataclass
class Verifier:
    evaluate: Evaluator
    top: int = TOP
    spot_rate: float = SPOT_RATE
    rng: random.Random = field(default_factory=lambda: random.Random(secrets.randbits(64)))
    probation: int = PROBATION
    checked: dict[int, str] = field(default_factory=dict)  # job → the worker whose result held
    # worker → its results that held; the process's dispatchers share one (dispatch.transport.ZenohLink),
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

    def recompute(self, chosen: Sequence[DoneJobInfo]) -> list[Result]:
        """The evaluator's results for the chosen jobs (the costly part: any thread)."""
        return self.evaluate([(d.id, JobSpec.model_validate(d.payload)) for d in chosen])

    def judge(self, chosen: Sequence[DoneJobInfo], found: Sequence[Result]) -> list[Lie]:
        """Compare the claims with the re-computation; the ones that do not hold. The
        identities whose results held are credited (``held``)."""
        self.evaluations += len(chosen)
        lies = []
        for d, r in zip(chosen, found, strict=True):
            claimed = (d.fitness, d.steps, d.bumped)
            if r.error is None and agrees(claimed, (r.fitness, r.steps, r.bumped)):
                self.checked[d.id] = d.worker_id
                self.held[d.worker_id] += 1
            else:
                lies.append(Lie(d.id, d.worker_id, claimed, (r.fitness, r.steps, r.bumped)))
        if len(self.checked) > 1_000_000:  # old generations' jobs are never asked again
            self.checked.clear()
        return lies

    def check(self, done: Sequence[DoneJobInfo]) -> list[Lie]:
        """Choose, re-compute and judge in the calling thread; the results that do not hold."""
        chosen = self.choose(done)
        return self.judge(chosen, self.recompute(chosen)) if chosen else []


def agrees(claimed: tuple[float, int, bool], found: tuple[float, int, bool]) -> bool:
    """Whether a claimed (fitness, steps, bumped) is the re-computed one: the whole result,
    so a worker flipping ``bumped`` (which selection and the lineage read) is caught."""
    fitness, steps, bumped = claimed
    found_fitness, found_steps, found_bumped = found
    return (steps == found_steps and bool(bumped) == bool(found_bumped)
            and abs(fitness - found_fitness) <= TOLERANCE * max(1.0, abs(found_fitness)))
