"""ens3 compare's numbers and words, on synthetic runs (the CLI runs in tests/integration)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ens3.analysis import compare
from ens3.analysis.compare import (
    HELD_OUT_GENERATION,
    RunData,
    holm,
    load_runs,
    mann_whitney,
    retest,
    summarise,
)
from ens3.analysis.comparereport import _by_evaluations, _clause, report_markdown, verdicts
from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import World
from ens3.worker.evaluate import evaluate_episode, evaluate_episodes
from ens3.worker.fitness import cost
from tests.campaigndb import build_campaign_db
from tests.integration.helpers import query


def run(run_id: int, arm: str, best: list[float], synapses: int = 5) -> RunData:
    evals = [10 * (g + 1) for g in range(len(best))]
    return RunData(run_id, arm, run_id, "finished", best, evals, 1, 0, synapses,
                   held_out=[best[-1] - 1.0])


def test_evaluations_to_threshold_is_the_budget_when_first_reached() -> None:
    """The evaluations spent up to the first generation whose best reaches the threshold."""
    r = run(1, "a", [1.0, 4.0, 9.0, 12.0])
    assert r.to_reach(9.0) == 30 and r.to_reach(100.0) is None and r.to_reach(None) is None


def test_u_test_direction_and_effect_size() -> None:
    """All of A above all of B: r = +1 and a small p; reversed: r = −1; one run: no test."""
    hi, lo = [10.0, 11, 12, 13, 14, 15], [1.0, 2, 3, 4, 5, 6]
    t = mann_whitney(hi, lo)
    assert t is not None and t["r"] == 1.0 and t["p"] < 0.01
    back = mann_whitney(lo, hi)
    assert back is not None and back["r"] == -1.0
    assert mann_whitney([1.0], lo) is None  # too few runs to test


def test_exact_p_without_ties_worked_by_hand() -> None:
    """[1, 2, 3] against [4, 5, 6]: U = 0, and of the C(6, 3) = 20 equally likely splits only
    this one and its mirror are as extreme, so the exact two-sided p = 2/20 = 0.1 (the normal
    approximation says 0.081). At n = 10 a part each with no ties the p is exact too (scipy's
    own "auto" would switch to the approximation above 8); with a tie it is asymptotic."""
    t = mann_whitney([1.0, 2, 3], [4.0, 5, 6])
    assert t is not None and t["U"] == 0.0 and t["method"] == "exact"
    assert t["p"] == pytest.approx(0.1, abs=1e-12)
    ten = mann_whitney([float(x) for x in range(10)], [x + 0.5 for x in range(3, 13)])
    assert ten is not None and ten["method"] == "exact"
    assert ten["p"] == pytest.approx(0.028806, abs=1e-6)  # the approximation: 0.0312
    tied = mann_whitney([1.0, 2, 3], [3.0, 5, 6])
    assert tied is not None and tied["method"] == "asymptotic"


def test_holm_bonferroni_worked_by_hand() -> None:
    """p = 0.01, 0.04, 0.03 in a family of 3: sorted 0.01 × 3 = 0.03, 0.03 × 2 = 0.06,
    0.04 × 1 = 0.04 → raised to 0.06 (adjusted p never falls as p grows); 0.6 × 2 capped at 1."""
    family = [{"p": 0.01}, {"p": 0.04}, {"p": 0.03}]
    holm(family)
    assert [t["p_adjusted"] for t in family] == pytest.approx([0.03, 0.06, 0.06])
    pair = [{"p": 0.6}, {"p": 0.7}]
    holm(pair)
    assert [t["p_adjusted"] for t in pair] == [1.0, 1.0]


def test_the_family_is_every_test_of_the_report_and_sizes_skip_fixed_topologies() -> None:
    """Three arms, one of them CMA-ES: 5 measures × 3 pairs, less the 2 size measures × the 2
    pairs with cmaes = 11 tests in one Holm family; each adjusted p is the Holm value over all
    11, not the ×3 of the pairs of its measure; no size test names cmaes."""
    runs = [run(i, "ens3", [1.0, 2.0 + i], synapses=i) for i in range(1, 5)]
    runs += [run(i, "neat", [1.0, 3.0 + i], synapses=10 + i) for i in range(5, 9)]
    runs += [run(i, "cmaes", [1.0, 1.5 + i / 10], synapses=20) for i in range(9, 13)]
    records = {r.run_id: {"experiment": {"algorithm": r.arm}} for r in runs}
    tag = {"name": "c", "arms": ["ens3", "neat", "cmaes"], "threshold": 5.0}
    summary = summarise(runs, tag, records)
    assert summary["family"] == 11 and summary["fixed_topology"] == ["cmaes"]
    for m in ("champion_synapses", "champion_hidden"):
        assert list(summary["tests"][m]) == ["ens3 vs neat"]
    family = [t for by in summary["tests"].values() for t in by.values() if t is not None]
    ps = sorted(t["p"] for t in family)
    expected = [min(1.0, max((11 - j) * ps[j] for j in range(i + 1))) for i in range(11)]
    assert sorted(t["p_adjusted"] for t in family) == pytest.approx(expected)
    md = report_markdown(summary, [], "ens3 compare x -o y")
    assert "family of all 11 tests" in md and "not compared with cmaes" in md


def test_u_is_printed_as_computed() -> None:
    """U = 55.5 (a tie split in half) is printed 55.5, not rounded to 56; 4.0 as 4."""
    summary = {"arms": {"a": {"m": {"median": 2.0}}, "b": {"m": {"median": 1.0}}}}
    t = {"U": 55.5, "p": 0.5, "p_adjusted": 1.0, "method": "asymptotic", "r": 0.11}
    assert "U = 55.5, asymptotic p = 0.5, Holm p = 1" in _clause("a vs b", t, summary, "m", True)
    assert "U = 4, exact p" in _clause("a vs b", {**t, "U": 4.0, "method": "exact"}, summary,
                                       "m", True)
    u = mann_whitney([1.0, 2, 4, 5], [2.0, 3, 6, 7])  # 2 ties 2: ½; 4 and 5 beat 2 and 3: 4
    assert u is not None and u["U"] == 4.5


def test_report_names_the_winner_and_how_sure() -> None:
    """A clearly better arm 'beats' the other with strong evidence; success rates per arm; a
    measure where lower is better (evaluations to threshold) goes to the faster arm."""
    runs = [run(i, "fast", [5.0, 20.0, 30.0]) for i in range(1, 9)]
    runs += [run(i, "slow", [1.0, 2.0, 3.0 + 0.1 * i]) for i in range(9, 17)]
    tag = {"name": "c", "arms": ["fast", "slow"], "threshold": 15.0}
    summary = summarise(runs, tag)
    assert summary["arms"]["fast"]["success_rate"] == 1.0
    assert summary["arms"]["slow"]["success_rate"] == 0.0
    words = "\n".join(verdicts(summary))
    assert "fast beats slow, strong evidence" in words
    assert "best median: fast" in words.split("evaluations spent")[1].split("\n")[0]
    md = report_markdown(summary, ["curves.png"], "ens3 compare x -o y")
    assert "| fast | 8 (8) |" in md and "100 %" in md and "![curves.png](curves.png)" in md


def test_retest_is_one_batch_per_champion_and_world_with_the_one_by_one_results(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """ens3 compare re-tests each champion in each held-out world in one lockstep batch of
    all its episodes, and gets exactly the fitness the episodes give one at a time."""
    db = build_campaign_db(tmp_path / "c.sqlite")
    runs, tag, records = load_runs(db)
    batches: list[int] = []

    def spy(genomes: Any, *args: Any, **kwargs: Any) -> Any:
        batches.append(len(genomes))
        return evaluate_episodes(genomes, *args, **kwargs)

    monkeypatch.setattr(compare, "evaluate_episodes", spy)
    retest(db, runs, records, tag)
    held = tag["held_out"]
    assert batches == [held["episodes"]] * len(runs) * len(held["worlds"]) and len(runs) == 3
    world = World.model_validate(held["worlds"][0])
    for r in runs:
        exp = records[r.run_id]["experiment"]
        task, robot = TaskConfig.model_validate(exp["task"]), RobotConfig.model_validate(exp["robot"])
        (genome_json,) = query(db, "SELECT genome FROM individuals WHERE run_id = ? AND "
                                   "number = ?", r.run_id, r.champion)[0]
        genome = Genome.model_validate(json.loads(genome_json))
        one_by_one = [evaluate_episode(genome, world, robot, task,
                                       episode_seed(r.seed, HELD_OUT_GENERATION, 0, k)).fitness
                      - cost(genome, task) for k in range(held["episodes"])]
        assert r.held_out == one_by_one
    assert len({tuple(r.held_out) for r in runs}) == 3  # three different champions


def test_curve_per_evaluations_ends_with_the_last_generation() -> None:
    """The per-evaluations curve of an arm reaches the median of its runs' final bests, at
    the evaluations they spent, even when another arm spent more (the common budget); it
    stops where the arm's shortest run stopped, as the per-generation curve does."""
    a = [RunData(1, "a", 1, "finished", [1.0, 5.0, 9.0], [10, 20, 30], 1, 0, 1),
         RunData(2, "a", 2, "finished", [3.0, 7.0, 11.0, 13.0], [10, 20, 30, 37], 1, 0, 1)]
    grid, q = _by_evaluations(a, budget=40)
    last = ~np.isnan(q[1])
    assert grid[last][-1] == 30 and q[1][last][-1] == 10.0  # median of 9 and 11
    assert np.isnan(q[1][grid < 10]).all() and grid.max() == 30


def test_no_run_reaching_the_threshold_is_said_not_called_a_tie() -> None:
    """If no run of any arm reached the threshold, the report says so instead of naming a
    tie of every arm at the budget + 1."""
    runs = [run(i, "a" if i % 2 else "b", [1.0, 2.0 + i]) for i in range(1, 7)]
    lines = verdicts(summarise(runs, {"name": "c", "arms": ["a", "b"], "threshold": 100.0}))
    line = next(v for v in lines if "reached the threshold" in v)
    assert "no run of any arm reached the threshold (100)" in line and "a tie" not in line
