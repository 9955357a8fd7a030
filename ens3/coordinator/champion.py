"""The champion chosen inside the run (an experiment's ``[champion]``, docs/experiment.md).

When the last generation is scored, the candidates — the ``top`` members of each of the last
``last_generations`` generations, each individual once, in generation then rank order — are
scored on the validation worlds: ``episodes`` episodes a world, queued as ordinary sim jobs
(purpose ``champion``) that the workers run like any other; a worker judges each episode by
the criterion (ens3/worker/criteria.py) and returns 1 (success) or 0 as its fitness. Every
candidate meets the same episodes (seeds from the run seed, the world and the episode, not the
candidate). The champion is the candidate with the most successes (``score = "pooled"``) or
with the best worst world, then the most successes (``"worst_world"``); a tie goes to the
earlier candidate. It is stored once (table ``champions``); a run interrupted while scoring
resumes with the jobs it queued, so it makes the same choice.

Also here, because starting a run reads them: the validation worlds resolved from the
experiment's folder, and the check that no stage or validation world is a sealed suite's
(``ens3.common.sealing``).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from ens3.common.errors import Ens3Error
from ens3.common.experiment import ChampionSelection, Experiment
from ens3.common.manifest import Manifest, ManifestJob, inline_payload
from ens3.common.network import Genome
from ens3.common.sealing import check_unsealed, sealed_index, sealed_suites
from ens3.common.seeding import champion_seed
from ens3.common.suite import Criterion, ReachAndStay, Survive
from ens3.common.task import TaskConfig
from ens3.common.world import World, load_world, resolve_world_ref
from ens3.coordinator.dispatch.protocol import Dispatcher
from ens3.coordinator.store.records import ChampionRecord, EvaluationInfo, NewJob, RunStore

CHAMPION_EPISODE = 20_000  # champion episodes are numbered apart from sim and robot ones
SERVE_S = 0.2


# -- starting a run: validation worlds and sealing ----------------------------------------------


def resolve_world(name: str, base: Path) -> dict[str, Any]:
    """A world named as an experiment names one: a path relative to ``base``, else a built-in."""
    return load_world(resolve_world_ref(name, base)).model_dump(mode="json")


def prepare_champion(exp: Experiment, base: Path, stage_worlds: Sequence[Sequence[dict[str, Any]]],
                     sealed: Iterable[str | Path] = ()) -> list[dict[str, Any]]:
    """The experiment's validation worlds (none without ``[champion]``), after checking that
    no stage world and no validation world belongs to a sealed suite: those the experiment's
    ``sealed`` lists, those under ``suites/`` beside it, and ``sealed`` (a campaign's, as
    absolute paths)."""
    champion = [resolve_world(w, base) for w in exp.champion.worlds] if exp.champion else []
    index = sealed_index(sealed_suites(base, [*exp.sealed, *sealed]))
    uses = [(f"stages.{i} ({name})", world)
            for i, s in enumerate(exp.stages)
            for name, world in zip(s.world_names, stage_worlds[i], strict=True)]
    if exp.champion:
        uses += [(f"champion.worlds.{i} ({name})", world)
                 for i, (name, world) in enumerate(zip(exp.champion.worlds, champion, strict=True))]
    check_unsealed(uses, index)
    return champion


# -- the end of a run -----------------------------------------------------------------------------


def criterion_for(exp: Experiment, sel: ChampionSelection) -> Criterion:
    """The selection's criterion, or the task's default: survive for obstacle avoidance,
    reach a lamp and stay there (no deadline but the episode's end) for phototaxis."""
    if sel.criterion is not None:
        return sel.criterion
    if exp.task.kind == "obstacle":
        return Survive(kind="survive")
    steps = sel.steps or exp.task.steps
    return ReachAndStay(kind="reach_and_stay", deadline_s=steps * exp.robot.dt)


def candidates(store: RunStore, run_id: int, last: int, sel: ChampionSelection) -> list[int]:
    """The ``top`` fittest members of generations last−L+1 … last (first of equal fitness:
    the lower number), each individual once, in generation then rank order."""
    out: list[int] = []
    for g in range(max(0, last - sel.last_generations + 1), last + 1):
        scored = [m for m in store.members(run_id, g) if m.fitness is not None]
        for m in sorted(scored, key=lambda m: (-float(m.fitness or 0.0), m.number))[: sel.top]:
            if m.number not in out:
                out.append(m.number)
    return out


def champion_jobs(store: RunStore, run_id: int, exp: Experiment, worlds: Sequence[dict[str, Any]],
                  numbers: Sequence[int]) -> list[NewJob]:
    """Every candidate's validation episodes: world i, episode k has seed (run seed, i, k)."""
    sel = exp.champion
    assert sel is not None
    steps = sel.steps or exp.task.steps
    manifest = Manifest(worlds=[World.model_validate(w) for w in worlds], robot=exp.robot,
                        task=TaskConfig(kind=exp.task.kind, steps=steps), steps=steps,
                        criterion=criterion_for(exp, sel))
    digest, jobs = manifest.digest(), []
    for n in numbers:
        ind = store.individual(run_id, n)
        assert ind is not None, "a member is an individual"
        genome = Genome.model_validate(ind.genome)
        for i in range(len(worlds)):
            for k in range(sel.episodes):
                seed, episode = champion_seed(exp.seed, i, k), CHAMPION_EPISODE + i * sel.episodes + k
                job = ManifestJob(manifest=digest, genome=genome, seed=seed, episode=episode,
                                  world=i)
                jobs.append(NewJob(run_id, None, n, episode, seed, "sim", "champion",
                                   inline_payload(manifest, job)))
    return jobs


def tally(evaluations: Sequence[EvaluationInfo], numbers: Sequence[int], worlds: int,
          episodes: int) -> dict[int, list[int]]:
    """Successes per candidate and world; an episode with no accepted result (quarantined)
    counts as a failure."""
    out = {n: [0] * worlds for n in numbers}
    for e in evaluations:
        i = (e.episode - CHAMPION_EPISODE) // episodes
        if e.number in out and 0 <= i < worlds and e.fitness > 0.5:
            out[e.number][i] += 1
    return out


def choose(table: dict[int, list[int]], order: Sequence[int], score: str) -> int:
    """The best candidate of ``table`` by ``score``; the earlier in ``order`` on a tie."""
    def key(n: int) -> tuple[int, ...]:
        pooled, worst = sum(table[n]), min(table[n])
        return (pooled, worst) if score == "pooled" else (worst, pooled)

    best = order[0]
    for n in order[1:]:
        if key(n) > key(best):
            best = n
    return best


def select_champion(store: RunStore, dispatcher: Dispatcher, run_id: int, exp: Experiment) -> None:
    """Score the candidates and store the champion, unless the run has one already. Jobs
    queued before an interruption are not queued again: the choice is the same."""
    sel = exp.champion
    if sel is None or store.champion(run_id) is not None:
        return
    worlds = store.run(run_id).experiment.get("champion_worlds")
    if not worlds:
        raise Ens3Error(f"run {run_id}: [champion] without stored validation worlds "
                        "(a run started by another ens3)")
    last = store.last_generation(run_id)
    assert last is not None and last.completed_at is not None, "the last generation is scored"
    numbers = candidates(store, run_id, last.index, sel)
    if not numbers:
        raise Ens3Error(f"run {run_id}: no scored member in the last {sel.last_generations} "
                        "generations to choose a champion from")
    if not sum(store.job_counts(run_id, None, "champion").values()):
        store.create_jobs(champion_jobs(store, run_id, exp, worlds, numbers))
    while _open(store, run_id):
        dispatcher.serve(SERVE_S)
    table = tally(store.evaluations(run_id, None, "champion"), numbers, len(worlds), sel.episodes)
    best = choose(table, numbers, sel.score)
    scores = {"worlds": [str(w.get("name", "")) for w in worlds], "episodes": sel.episodes,
              "score": sel.score,
              "candidates": [{"number": n, "successes": table[n]} for n in numbers]}
    store.set_champion(ChampionRecord(run_id, best, sum(table[best]),
                                      sel.episodes * len(worlds), scores, time.time()))


def _open(store: RunStore, run_id: int) -> int:
    counts = store.job_counts(run_id, None, "champion")
    return counts["pending"] + counts["leased"]
