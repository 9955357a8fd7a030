"""The champion chosen inside the run (ens3/coordinator/champion.py): a tiny experiment with a
``[champion]`` section run inline stores its choice, ``ens3 export DB champion`` and
``open_db(...).champion()`` give it, the same seed gives the same choice, a run interrupted
while scoring the candidates chooses the same on resume, and a run without the section says
so instead of handing out ``best``."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

import ens3
from ens3.common.errors import Ens3Error
from ens3.common.experiment import ChampionSelection, parse_experiment
from ens3.common.live import LiveParams
from ens3.common.messages import JobSpec
from ens3.coordinator.champion import CHAMPION_EPISODE, candidates
from ens3.coordinator.dispatch.inline import InlineDispatcher
from ens3.coordinator.evolution import Evolution
from ens3.coordinator.runner import create_run, mark_interrupted, prepare
from ens3.coordinator.store.records import EvaluationResult
from ens3.coordinator.store.sqlite import Store
from ens3.worker.job import run_jobs
from tests.analysis.rundb import build_run_db
from tests.ens3cli import ROOT, ens3_error, ens3_ok

# Braitenberg's vehicle, its weights free to change by large steps: candidates that differ in
# how often they bump in the challenging world, so the choice is not a tie.
TINY = f"""name = "tiny"
seed = 3
generations = 3
[task]
kind = "obstacle"
steps = 150
episodes = 1
[selection]
size = 6
min_size = 4
max_size = 8
[variation]
weight_change = 1.0
weight_step = [-3.0, 3.0]
[module]
network = "{ROOT / 'experiments' / 'braitenberg.json'}"
mode = "free"
[[stages]]
world = "simple"
[champion]
worlds = ["challenging", "simple"]
episodes = 4
last_generations = 2
top = 3
"""


@pytest.fixture(scope="module")
def experiment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("champion") / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def first(experiment: Path) -> Path:
    """The experiment run inline into a fresh DB."""
    return ens3.run_experiment(experiment, db=experiment.parent / "first.sqlite").db


def test_the_champion_is_chosen_stored_and_exported(first: Path, tmp_path: Path) -> None:
    """The champion is the candidate (top 3 of the last 2 generations) with the most
    successes in 2 worlds × 4 episodes; export and the API give that individual."""
    with ens3.open_db(first) as db:
        chosen = db.champion()
        network = db.network("champion")
        run = db.run().id
    with Store.open(first, readonly=True) as store:
        last = store.last_completed(run)
        assert last is not None
        expected = candidates(store, run, last, _selection(first))
        evaluations = store.evaluations(run, None, "champion")
    table = {c["number"]: c["successes"] for c in chosen.scores["candidates"]}
    assert list(table) == expected and chosen.number in table
    assert len(evaluations) == len(expected) * 8
    assert {e.episode for e in evaluations} == set(range(CHAMPION_EPISODE, CHAMPION_EPISODE + 8))
    best = max(sum(v) for v in table.values())
    assert chosen.successes == sum(table[chosen.number]) == best and chosen.episodes == 8
    first_best = next(n for n in expected if sum(table[n]) == best)
    assert chosen.number == first_best  # a tie goes to the earlier candidate
    assert len({sum(v) for v in table.values()}) > 1  # the candidates differ: a real choice
    out = tmp_path / "champion.json"
    assert f"individual {chosen.number} " in ens3_ok("export", first, "champion", "-o", out)
    assert ens3.load_network(out) == network


def _selection(db: Path) -> ChampionSelection:
    """The stored experiment's [champion] section."""
    with ens3.open_db(db) as rdb:
        sel = parse_experiment(rdb.run().experiment["experiment"]).champion
    assert sel is not None
    return sel


def test_the_same_seed_chooses_the_same_champion(experiment: Path, first: Path) -> None:
    """A second run of the same experiment stores the very same choice and scores."""
    again = ens3.run_experiment(experiment, db=experiment.parent / "again.sqlite").db
    with ens3.open_db(first) as a, ens3.open_db(again) as b:
        assert (a.champion().number, a.champion().scores) == (b.champion().number,
                                                               b.champion().scores)


class _StopsWhileScoring(InlineDispatcher):
    """Evaluates 5 champion jobs, then stops as an interrupt would."""

    def serve(self, seconds: float) -> None:
        jobs = self.store.lease("inline", {"sim"}, 5, 3600.0, time.time(), self.run_id)
        results = run_jobs([(j.id, JobSpec.model_validate(j.payload)) for j in jobs])
        self.store.submit_many([(j.id, "inline", EvaluationResult(r.fitness, r.steps, r.bumped,
                                                                   r.duration_s))
                                for j, r in zip(jobs, results, strict=True)], time.time())
        raise KeyboardInterrupt


def test_a_run_interrupted_while_scoring_resumes_to_the_same_champion(
        experiment: Path, first: Path) -> None:
    """Stopped after 5 of the champion jobs, the run is interrupted with no champion; resumed,
    it runs the rest of the same jobs and stores the choice of the uninterrupted run."""
    db = experiment.parent / "interrupted.sqlite"
    prepared = prepare(experiment)
    with Store.open(db) as store:
        run = create_run(store, prepared)

        def params() -> LiveParams:
            return LiveParams.from_dict(store.run(run).params)

        evolution = Evolution(store, _StopsWhileScoring(store, run), run, prepared.experiment,
                              prepared.stage_worlds, params, prepared.module)
        with pytest.raises(KeyboardInterrupt):
            evolution.run()
        mark_interrupted(store, run)
        assert store.champion(run) is None
        assert store.job_counts(run, None, "champion")["done"] == 5
        queued = sum(store.job_counts(run, None, "champion").values())
    ens3.resume_run(db)
    with Store.open(db, readonly=True) as store:
        assert sum(store.job_counts(run, None, "champion").values()) == queued  # none queued twice
    with ens3.open_db(first) as a, ens3.open_db(db) as b:
        assert (b.champion().number, b.champion().scores) == (a.champion().number,
                                                               a.champion().scores)
        assert b.run().status == "finished"


def test_without_a_champion_section_it_says_so(tmp_path: Path) -> None:
    """No [champion]: the API and ``export DB champion`` fail in one line naming why; ``best``
    still works."""
    db = build_run_db(tmp_path / "plain.sqlite")
    message = ens3_error("export", db, "champion", "-o", tmp_path / "x.json")
    assert "chose no champion: its experiment has no [champion] section" in message
    with ens3.open_db(db) as rdb, pytest.raises(Ens3Error, match="no \\[champion\\] section"):
        rdb.champion()
    ens3_ok("export", db, "best", "-o", tmp_path / "best.json")
