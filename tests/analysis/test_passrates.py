"""Pass rates of champions on suites (ens3.analysis.passrates) and how ens3 compare gets them:
intervals, Fisher in the Holm family, the fixed re-evaluation behind "reached the threshold"."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from ens3.analysis import compare
from ens3.analysis.compare import RunData, judge_suites, load_runs, reevaluate, summarise
from ens3.analysis.comparereport import report_markdown
from ens3.analysis.passrates import Judged, suite_summary
from ens3.analysis.reevaluate import REEVAL_GENERATION
from ens3.analysis.retest import successes
from ens3.common.network import Genome
from ens3.common.seeding import episode_seed
from ens3.common.suite import load_suite, suite_hash
from ens3.common.world import load_world
from ens3.coordinator.algorithms.registry import parse_experiment
from ens3.coordinator.store.sqlite import Store
from ens3.worker.evaluate import evaluate_episode
from ens3.worker.fitness import cost
from tests.campaigndb import build_campaign_db
from tests.integration.helpers import query

BUILTIN = Path(__file__).resolve().parents[2] / "ens3" / "worker" / "sim" / "worlds"
SUITE = f"""name = "tiny_survive"
sealed = true
task = "obstacle"
worlds = ["{BUILTIN / 'challenging.toml'}", "{BUILTIN / 'simple.toml'}"]
episodes = 3
steps = 60
seed = 77
bar = 0.5

[criterion]
kind = "survive"
"""


@pytest.fixture(scope="module")
def campaign_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The test campaign, run inline once for the module (read only here)."""
    return build_campaign_db(tmp_path_factory.mktemp("passrates") / "c.sqlite")


def judged(arm: str, passes: list[bool]) -> list[Judged]:
    return [Judged(arm, i, p, (3 if p else 0,), 4) for i, p in enumerate(passes)]


def test_suite_summary_intervals_and_fisher_by_hand() -> None:
    """4 of 6 champions against 0 of 6: Clopper–Pearson [0.223, 0.957] and [0, 0.459];
    Fisher's two-sided p for [[4, 2], [0, 6]] is (C(6,4) + C(6,4))/C(12,4) = 30/495; per world
    the pooled episodes 12 of 24 with their Wilson interval; the seeds that would tell
    67 % from 0 % apart."""
    s = suite_summary("s", True, ["w"], judged("a", [True] * 4 + [False] * 2)
                      + judged("b", [False] * 6), ["a", "b"], 3)
    a, b = s["arms"]["a"], s["arms"]["b"]
    assert (a["passed"], a["runs"]) == (4, 6)
    assert [round(x, 3) for x in a["clopper_pearson95"]] == [0.223, 0.957]
    assert b["clopper_pearson95"][0] == 0.0 and round(b["clopper_pearson95"][1], 3) == 0.459
    assert a["worlds"]["w"]["successes"] == 12 and a["worlds"]["w"]["episodes"] == 24
    assert [round(x, 3) for x in a["worlds"]["w"]["wilson95"]] == [0.314, 0.686]
    t = s["tests"]["a vs b"]
    assert t["p"] == pytest.approx(30 / 495)
    assert t["seeds_needed"]["power80"]["corrected"] < t["seeds_needed"]["power95"]["corrected"]
    assert s["consulted_before"] == 3


def test_pass_rate_tests_join_the_holm_family() -> None:
    """The report's Holm family is every U test and every Fisher test: adding a suite adds
    its pair's test to the family, and its adjusted p is its p times its Holm factor."""
    runs = [RunData(i, arm, i, "finished", [float(i)], [10], 1, 0, 5, held_out=[float(i)])
            for i, arm in enumerate(["a"] * 3 + ["b"] * 3)]
    suites = {"s": suite_summary("s", True, ["w"], judged("a", [True] * 3)
                                 + judged("b", [False] * 3), ["a", "b"], 0)}
    without = summarise(runs, {"arms": ["a", "b"]})
    with_suite = summarise(runs, {"arms": ["a", "b"]}, suites=suites)
    assert with_suite["family"] == without["family"] + 1
    t = with_suite["suites"]["s"]["tests"]["a vs b"]
    ps = sorted([x["p"] for m in with_suite["tests"].values() for x in m.values() if x]
                + [t["p"]])
    rank = ps.index(t["p"])
    assert t["p_adjusted"] >= min(1.0, (len(ps) - rank) * t["p"]) - 1e-12


def test_report_shows_rates_with_their_intervals() -> None:
    """report.md writes a pass rate as k/n = % [Clopper–Pearson], names the suite sealed
    with its count of earlier uses, and gives Fisher's p, Holm's p and the seeds needed."""
    runs = [RunData(i, arm, i, "finished", [float(i)], [10], 1, 0, 5)
            for i, arm in enumerate(["a"] * 6 + ["b"] * 6)]
    suites = {"s": suite_summary("s", True, ["w"], judged("a", [True] * 4 + [False] * 2)
                                 + judged("b", [False] * 6), ["a", "b"], 2)}
    md = report_markdown(summarise(runs, {"arms": ["a", "b"]}, suites=suites), [], "x")
    assert "## Suite s (sealed; consulted 2 times before this report)" in md
    assert "| a | 4/6 = 67 % [22, 96] |" in md and "| b | 0/6 = 0 % [0, 46] |" in md
    assert "Fisher's exact p = 0.0606" in md and "seeds per arm with 80 % power" in md


def test_reached_the_threshold_is_read_off_the_fixed_re_evaluation() -> None:
    """A run whose training best crosses the threshold on one lucky evaluation, but whose
    re-evaluated best does not, has not reached it; the re-evaluation decides when it did."""
    r = RunData(1, "a", 1, "finished", [5.0, 30.0, 30.0], [10, 20, 30], 1, 0, 5,
                reevaluated=[4.0, 12.0, 25.0])
    assert r.to_reach(20.0) == 30
    assert r.to_reach(26.0) is None
    assert RunData(2, "a", 1, "finished", [5.0, 30.0], [10, 20], 1, 0, 5).to_reach(26.0) == 20


def test_reevaluation_is_the_best_on_fixed_episodes(campaign_db: Path) -> None:
    """Each generation's best is scored on the campaign's fixed episodes (seeds
    episode_seed(seed, REEVAL_GENERATION, 0, k), its stage's world and task) exactly as the
    episodes give one at a time, minus its size costs; the same individual in the same stage
    gets the same score."""
    db = campaign_db
    runs, tag, records = load_runs(db)
    runs = runs[:1]
    reevaluate(db, runs, records, tag)
    how = tag["reevaluate"]
    r = runs[0]
    exp = parse_experiment(records[r.run_id]["experiment"])
    assert len(r.reevaluated) == len(r.best) == 3
    for g, (stage, number) in enumerate(zip(r.stages, r.best_numbers, strict=True)):
        (genome_json,) = query(db, "SELECT genome FROM individuals WHERE run_id = ? AND "
                                   "number = ?", r.run_id, number)[0]
        genome = Genome.model_validate(json.loads(genome_json))
        world = load_world(exp.stages[stage].world_names[0])
        task = exp.stages[stage].task_for(exp.task)
        fit = [evaluate_episode(genome, world, exp.robot, task,
                                episode_seed(how["seed"], REEVAL_GENERATION, 0, k)).fitness
               for k in range(how["episodes"])]
        assert r.reevaluated[g] == pytest.approx(sum(fit) / len(fit) - cost(genome, task))


def test_champions_are_judged_on_the_campaigns_and_extra_suites_and_uses_recorded(tmp_path: Path,
                                                              campaign_db: Path) -> None:
    """judge_suites re-runs each run's champion on each suite (the counts ``successes``
    gives); a sealed suite's earlier uses are counted and each champion's use recorded; a
    campaign suite whose file changed since the runs were tagged is refused."""
    db = tmp_path / "c.sqlite"
    shutil.copy(campaign_db, db)
    runs, tag, records = load_runs(db)
    path = tmp_path / "tiny_survive.toml"
    path.write_text(SUITE)
    got = judge_suites(db, runs, records, tag, [path])
    s = got["tiny_survive"]
    assert s["consulted_before"] == 0 and list(s["arms"]) == ["ens3", "neat", "cmaes"]
    assert s["champions"] == {"best of the last generation": 3}
    suite = load_suite(path)
    champions = compare._champions(db, runs)
    for r in runs:
        counts = successes(champions[r.run_id], suite)
        arm = s["arms"][r.arm]
        assert [w["successes"] for w in arm["worlds"].values()] == counts
        assert (r.run_id in arm["passed_runs"]) == all(k >= 0.5 * 3 for k in counts)
    tagged = {**tag, "suites": [{"path": str(path), "name": "tiny_survive",
                                 "hash": suite_hash(suite)}]}
    again = judge_suites(db, runs, records, tagged, [])["tiny_survive"]
    assert again["consulted_before"] == 3  # the first judging's three champions, recorded
    with Store.open(db, readonly=True) as store:
        uses = store.suite_uses(suite_hash(suite))
    assert len(uses) == 6 and {u.command for u in uses} == {"compare"}
    path.write_text(SUITE.replace("episodes = 3", "episodes = 4"))
    with pytest.raises(Exception, match="changed since the campaign's runs were tagged"):
        judge_suites(db, runs, records, tagged, [])
