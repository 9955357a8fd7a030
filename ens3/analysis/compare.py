"""Compare the arms of a campaign DB: curves, budgets to a threshold, held-out re-tests, tests.

Reads the DB through the store's read model, opened read-only. Per run:
the best fitness of each generation, the selection evaluations spent up to it, and its final
champion (the best of the last generation). Per arm: medians and quartiles over its runs.
Between arms: the two-sided Mann–Whitney U test (``scipy.stats.mannwhitneyu``) and its effect
size as the rank-biserial correlation ``r = 2·U/(n1·n2) − 1`` (= P(A > B) − P(A < B); −1..1).
The p-value is exact (the null distribution of U) when there are no ties and both arms have at
most :data:`EXACT_MAX_N` runs, else the normal approximation with the tie correction — scipy's
own ``method="auto"`` stops being exact above 8 runs, where the approximation is still off (at
n = 10: 0.0211 for an exact 0.0185); each test says which it used. The family for the multiple
comparison correction is every test of the report (all measures × all pairs): Holm–Bonferroni
over all of them. Champion sizes are not compared against an arm whose topology is fixed
(:data:`FIXED_TOPOLOGY`): its sizes are a setting, not a result.

The re-test runs each champion for fresh episodes (seeds no evolution used: generation
:data:`HELD_OUT_GENERATION`) in the held-out worlds the campaign file names, on this machine's
simulator, with the run's own robot and task.
"""

from __future__ import annotations

import itertools
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.stats import mannwhitneyu

from ens3.analysis import stats
from ens3.analysis.passrates import Judged, family, suite_summary
from ens3.common.campaign import MAX_HELD_OUT_EPISODES, MAX_HELD_OUT_STEPS, MAX_HELD_OUT_WORLDS
from ens3.common.errors import Ens3Error, validated
from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import episode_seed
from ens3.common.suite import Suite, load_suite, suite_hash
from ens3.common.task import TaskConfig
from ens3.common.world import World
from ens3.coordinator.store.queries import selection_counts
from ens3.coordinator.store.sqlite import Store
from ens3.worker.evaluate import evaluate_episodes
from ens3.worker.fitness import cost

HELD_OUT_GENERATION = 1_000_000  # never a real generation: fresh episode seeds
EXACT_MAX_N = 30  # runs per arm up to which a tie-free U test is exact (scipy computes it fast)
FIXED_TOPOLOGY = {"cmaes"}  # algorithms that evolve the weights of a fixed network only
SIZE_MEASURES = ("champion_synapses", "champion_hidden")


@dataclass
class RunData:
    run_id: int
    arm: str
    seed: int
    status: str
    best: list[float]  # best fitness per completed generation
    evaluations: list[int]  # selection evaluations spent up to and including each generation
    champion: int | None
    hidden: int | None
    synapses: int | None
    held_out: list[float] = field(default_factory=list)  # per re-test episode: total fitness
    behaviour: list[dict[str, Any]] = field(default_factory=list)
    stages: list[int] = field(default_factory=list)  # per completed generation
    best_numbers: list[int | None] = field(default_factory=list)  # its best individual
    reevaluated: list[float] = field(default_factory=list)  # its best, on the fixed episodes

    def to_reach(self, threshold: float | None) -> int | None:
        """Evaluations spent when a generation's best first reached ``threshold``: on the fixed
        re-evaluation (``analysis.reevaluate``) when there is one, else its training score."""
        if threshold is None:
            return None
        scores = self.reevaluated or self.best
        return next((e for b, e in zip(scores, self.evaluations, strict=True)
                     if b >= threshold), None)


def load_runs(db: Path, campaign: str | None = None
              ) -> tuple[list[RunData], dict[str, Any], dict[int, dict[str, Any]]]:
    """The campaign runs of the DB (of ``campaign``, needed only if it holds several); the
    campaign tag (the newest run's); each run's stored record."""
    with Store.open(db, readonly=True) as store:
        tagged = [(r.id, r.status, r.experiment) for r in store.runs()
                  if isinstance(r.experiment, dict) and r.experiment.get("campaign")]
        names = sorted({rec["campaign"]["name"] for _, _, rec in tagged})
        if not names:
            raise Ens3Error(f"{db}: holds no campaign runs (make them with `ens3 campaign`)")
        if campaign is None and len(names) > 1:
            raise Ens3Error(f"{db}: holds campaigns {', '.join(map(repr, names))}: name one "
                            "with --campaign")
        if campaign is not None and campaign not in names:
            raise Ens3Error(f"{db}: holds no campaign {campaign!r} (it holds "
                            f"{', '.join(map(repr, names))})")
        name = campaign or names[0]
        mine = [(i, st, rec) for i, st, rec in tagged if rec["campaign"]["name"] == name]
        runs = [_run(store, i, st, rec["campaign"]) for i, st, rec in mine]
    tag = mine[-1][2]["campaign"]
    validated(StoredHeldOut, tag.get("held_out") or {}, f"{db}: campaign held_out")
    return runs, tag, {i: rec for i, _, rec in mine}


def _run(store: Store, run_id: int, status: str, tag: dict[str, Any]) -> RunData:
    points = store.history(run_id)
    counts = store.read(selection_counts, run_id)
    stats = [p.stats for p in points]
    spent = np.cumsum([counts.get(p.generation, 0) for p in points]).tolist()
    last = stats[-1] if stats else {}
    return RunData(run_id, tag["arm"], int(tag["seed"]), status, [float(s["best"]) for s in stats],
                   [int(e) for e in spent], last.get("best_individual"), last.get("best_hidden"),
                   last.get("best_synapses"), stages=[p.stage for p in points],
                   best_numbers=[s.get("best_individual") for s in stats])


class StoredHeldOut(BaseModel):
    """The re-test a campaign run is tagged with (worlds resolved), checked again when read:
    the DB is a file like any other (the bounds of ``common.campaign.HeldOut``)."""

    model_config = ConfigDict(extra="ignore", frozen=True)

    worlds: list[World] = Field(default_factory=list, max_length=MAX_HELD_OUT_WORLDS)
    episodes: int = Field(20, ge=1, le=MAX_HELD_OUT_EPISODES)
    steps: int | None = Field(None, ge=1, le=MAX_HELD_OUT_STEPS)


def retest(db: Path, runs: list[RunData], records: dict[int, dict[str, Any]],
           tag: dict[str, Any]) -> None:
    """Re-test every run's champion (:func:`champion_numbers`) in the held-out worlds (fills
    ``held_out``)."""
    from ens3.worker.behaviour import episode_behaviours

    held = validated(StoredHeldOut, tag.get("held_out") or {}, f"{db}: campaign held_out")
    worlds = held.worlds
    if not worlds:
        return
    champions = _champions(db, runs)
    for r in runs:
        if r.run_id not in champions:
            continue
        exp = records[r.run_id]["experiment"]
        task = TaskConfig.model_validate(exp["task"])
        robot = RobotConfig.model_validate(exp["robot"])
        genome = champions[r.run_id]
        steps = held.steps or task.steps
        episodes = held.episodes
        for w, world in enumerate(worlds):
            # one lockstep batch per (champion, world); the same episodes one by one give
            # the same results (ens3/worker/evaluate.py)
            seeds = [episode_seed(r.seed, HELD_OUT_GENERATION, w, k) for k in range(episodes)]
            light = task.kind == "phototaxis"
            eps = evaluate_episodes([genome] * episodes, [world] * episodes, robot, task, seeds,
                                    steps=[steps] * episodes, trace=light)
            r.held_out += [ep.fitness - cost(genome, task) for ep in eps]
            if light:
                r.behaviour += episode_behaviours(eps, [world] * episodes, seeds, robot, steps)


def reevaluate(db: Path, runs: list[RunData], records: dict[int, dict[str, Any]],
               tag: dict[str, Any]) -> None:
    """Each generation's best on the campaign's fixed episodes (fills ``reevaluated``;
    ``analysis.reevaluate``), for runs whose every generation names its best."""
    from ens3.analysis.reevaluate import reevaluated_best
    from ens3.common.campaign import Reevaluate

    how = validated(Reevaluate, tag.get("reevaluate") or {}, f"{db}: campaign reevaluate")
    for r in runs:
        if not r.best or any(n is None for n in r.best_numbers):
            continue
        best = [(s, int(n)) for s, n in zip(r.stages, r.best_numbers, strict=True)
                if n is not None]
        genomes = _genomes(db, r.run_id, {n for _, n in best})
        r.reevaluated = reevaluated_best(records[r.run_id], best, genomes, how)


def _genomes(db: Path, run_id: int, numbers: set[int]) -> dict[int, Genome]:
    with Store.open(db, readonly=True) as store:
        out = {}
        for n in sorted(numbers):
            found = store.individual(run_id, n)
            if found is None:
                raise Ens3Error(f"{db}: run {run_id} has no individual {n} (a generation's best)")
            out[n] = validated(Genome, found.genome, f"{db}: run {run_id} individual {n}")
        return out


def champion_numbers(db: Path, runs: list[RunData]) -> dict[int, tuple[int, str]]:
    """Each run's champion: the one the run chose on its validation worlds (``[champion]``,
    ``Store.champion``), else the best of its last generation; by run, (number, how chosen)."""
    out = {}
    with Store.open(db, readonly=True) as store:
        # a DB of an older ens3, opened read-only (not upgraded), has no champions table
        chosen_any = store.has_table("champions")
        for r in runs:
            chosen = store.champion(r.run_id) if chosen_any else None
            if chosen is not None:
                out[r.run_id] = (chosen.number, "chosen in the run")
            elif r.champion is not None:
                out[r.run_id] = (r.champion, "best of the last generation")
    return out


def _champions(db: Path, runs: list[RunData]) -> dict[int, Genome]:
    """Each run's champion's genome (:func:`champion_numbers`), read before any episode runs
    (the file is not held open while the re-test computes)."""
    out = {}
    numbers = champion_numbers(db, runs)
    with Store.open(db, readonly=True) as store:
        for r in runs:
            if r.run_id not in numbers:
                continue
            number = numbers[r.run_id][0]
            found = store.individual(r.run_id, number)
            if found is None:
                raise Ens3Error(f"{db}: run {r.run_id} has no individual {number} "
                                "(its champion)")
            out[r.run_id] = validated(Genome, found.genome,
                                      f"{db}: run {r.run_id} individual {number}")
    return out


def preregistration(db: Path, name: str) -> dict[str, Any] | None:
    """The campaign's pre-registration (hash, seeds, when) and whether it came before every
    run of the campaign; None if the DB holds none."""
    with Store.open(db, readonly=True) as store:
        reg = store.registration(name)
        if reg is None:
            return None
        first = min((r.created_at for r in store.runs()
                     if (r.experiment.get("campaign") or {}).get("name") == name), default=None)
    return {"sha256": reg.file_sha256, "seeds": reg.seeds, "arms": reg.arms,
            "registered_at": reg.registered_at,
            "before_first_run": first is None or reg.registered_at <= first}


def judge_suites(db: Path, runs: list[RunData], records: dict[int, dict[str, Any]],
                 tag: dict[str, Any], extra: list[Path]) -> dict[str, dict[str, Any]]:
    """Every run's champion judged on each suite the campaign names (checked unchanged by its
    hash since the runs were tagged) and on the ``extra`` suite files; summaries by suite name.
    A sealed suite's earlier uses recorded in the DB are counted first, then each champion's
    use is recorded (``suite_uses``) as soon as it is judged, before any report shows it."""
    from ens3.analysis.retest import successes, suite_report, suite_use

    suites = _suites(db, tag, extra)
    champions = _champions(db, runs)
    rules = Counter(how for _, how in champion_numbers(db, runs).values())
    arms = list(dict.fromkeys([*tag.get("arms", []), *(r.arm for r in runs)]))
    out = {}
    for suite in suites:
        judged = []
        with Store.open(db) as store:
            before = len(store.suite_uses(suite_hash(suite))) if suite.sealed else None
            for r in runs:
                if r.run_id not in champions:
                    continue
                robot = RobotConfig.model_validate(records[r.run_id]["experiment"]["robot"])
                report = suite_report(suite, successes(champions[r.run_id], suite, robot=robot))
                if suite.sealed:
                    store.record_suite_use(suite_use(suite, report, champions[r.run_id],
                                                     f"{db}: run {r.run_id} champion",
                                                     "compare"))
                judged.append(Judged(r.arm, r.run_id, report.passed,
                                     tuple(w.successes for w in report.worlds), suite.episodes))
        out[suite.name] = {**suite_summary(suite.name, suite.sealed, list(suite.worlds), judged,
                                           [a for a in arms if any(r.arm == a for r in runs)],
                                           before), "champions": dict(rules)}
    return out


def _suites(db: Path, tag: dict[str, Any], extra: list[Path]) -> list[Suite]:
    """The campaign's suites (each as it was when the runs were tagged) and ``extra``."""
    suites = []
    for ref in tag.get("suites") or []:
        if not isinstance(ref, dict) or not isinstance(ref.get("path"), str):
            raise Ens3Error(f"{db}: campaign suites: not a list of suite references")
        suite = load_suite(ref["path"])
        if suite_hash(suite) != ref.get("hash"):
            raise Ens3Error(f"{ref['path']}: suite {suite.name!r} changed since the campaign's "
                            "runs were tagged with it (its hash differs): refused")
        suites.append(suite)
    suites += [load_suite(p) for p in extra]
    names = [s.name for s in suites]
    if len(set(names)) != len(names):
        raise Ens3Error(f"suite {sorted(n for n in names if names.count(n) > 1)[0]!r} named twice")
    return suites


# -- statistics ---------------------------------------------------------------------------------


def quartiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"median": None, "q1": None, "q3": None}
    q1, med, q3 = np.percentile(values, [25, 50, 75])
    return {"median": float(med), "q1": float(q1), "q3": float(q3)}


def mann_whitney(a: list[float], b: list[float]) -> dict[str, Any] | None:
    """Two-sided U test of arm A against arm B (exact or asymptotic, module docstring), with
    the rank-biserial effect size; ``p_adjusted`` is filled in by :func:`holm`."""
    if len(a) < 2 or len(b) < 2:
        return None
    ties = len(set(a) | set(b)) < len(a) + len(b)
    method = "exact" if not ties and max(len(a), len(b)) <= EXACT_MAX_N else "asymptotic"
    res = mannwhitneyu(a, b, alternative="two-sided", method=method)
    u = float(res.statistic)
    r = 2.0 * u / (len(a) * len(b)) - 1.0
    p = float(res.pvalue)
    return {"U": u, "p": p, "p_adjusted": p, "method": method, "r": r, "n": [len(a), len(b)]}


def holm(tests: list[dict[str, Any]]) -> None:
    """Holm–Bonferroni over the family ``tests`` (``stats.holm``; sets ``p_adjusted``)."""
    for t, adjusted in zip(tests, stats.holm([t["p"] for t in tests]), strict=True):
        t["p_adjusted"] = adjusted


def fixed_topology_arms(runs: list[RunData], records: dict[int, dict[str, Any]]) -> set[str]:
    """Arms any of whose runs used an algorithm of :data:`FIXED_TOPOLOGY`."""
    return {r.arm for r in runs
            if records.get(r.run_id, {}).get("experiment", {}).get("algorithm") in FIXED_TOPOLOGY}


MEASURES = {
    # name: (what it means, higher is better?)
    "final_best": ("best fitness of the last generation", True),
    "held_out": ("champion's mean fitness on fresh episodes in held-out worlds", True),
    "evaluations_to_threshold": ("evaluations spent until a generation's best reached the "
                                 "threshold (runs that never did count as the budget + 1)", False),
    "champion_synapses": ("synapses of the final champion", False),
    "champion_hidden": ("hidden neurons of the final champion", False),
}


def per_run_measures(r: RunData, threshold: float | None, budget: int) -> dict[str, float | None]:
    reach = r.to_reach(threshold)
    return {
        "final_best": r.best[-1] if r.best else None,
        "held_out": float(np.mean(r.held_out)) if r.held_out else None,
        "evaluations_to_threshold": None if threshold is None else
        float(reach if reach is not None else budget + 1),
        "champion_synapses": None if r.synapses is None else float(r.synapses),
        "champion_hidden": None if r.hidden is None else float(r.hidden),
    }


def summarise(runs: list[RunData], tag: dict[str, Any],
              records: dict[int, dict[str, Any]] | None = None,
              suites: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """Everything the report says, as plain JSON-ready data. ``records`` (each run's stored
    record) tell which arms have a fixed topology: no size test involves them. ``suites``
    (``passrates.suite_summary`` by suite name): their pass-rate tests join the Holm family."""
    threshold = tag.get("threshold")
    arms = [a for a in tag.get("arms", []) if any(r.arm == a for r in runs)]
    arms += sorted({r.arm for r in runs} - set(arms))
    budget = max((r.evaluations[-1] for r in runs if r.evaluations), default=0)
    values: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in runs:
        for m, v in per_run_measures(r, threshold, budget).items():
            if v is not None:
                values[r.arm][m].append(v)
    out_arms = {}
    for a in arms:
        mine = [r for r in runs if r.arm == a]
        reached = [r.to_reach(threshold) for r in mine]
        hits = sum(x is not None for x in reached)
        out_arms[a] = {
            "runs": len(mine), "finished": sum(r.status == "finished" for r in mine),
            "evaluations": quartiles([float(r.evaluations[-1]) for r in mine if r.evaluations]),
            "success_rate": None if threshold is None else hits / len(mine),
            "success_runs": None if threshold is None else hits,
            "success_clopper_pearson95": None if threshold is None else
            list(stats.clopper_pearson(hits, len(mine))),
            "reevaluated": sum(bool(r.reevaluated) for r in mine),
            "evaluations_to_threshold_successful": quartiles(
                [float(x) for x in reached if x is not None]),
            **{m: quartiles(values[a][m]) for m in MEASURES},
            "behaviour": _behaviour_summary(mine),
        }
    fixed = fixed_topology_arms(runs, records or {})
    tests = {m: {f"{a} vs {b}": mann_whitney(values[a][m], values[b][m])
                 for a, b in itertools.combinations(arms, 2)
                 if m not in SIZE_MEASURES or not {a, b} & fixed} for m in MEASURES}
    suites = suites or {}
    tested = [t for by_pair in tests.values() for t in by_pair.values() if t is not None]
    tested += family(suites)
    holm(tested)
    return {"campaign": tag.get("name"), "threshold": threshold, "budget": budget,
            "arms": out_arms, "tests": tests, "family": len(tested), "suites": suites,
            "fixed_topology": sorted(fixed),
            "measures": {m: d for m, (d, _) in MEASURES.items()},
            "runs": [{"run_id": r.run_id, "arm": r.arm, "seed": r.seed, "status": r.status,
                      "generations": len(r.best), **per_run_measures(r, threshold, budget)}
                     for r in runs]}


def _behaviour_summary(runs: list[RunData]) -> dict[str, Any] | None:
    episodes = [b for r in runs for b in r.behaviour]
    if not episodes:
        return None
    return {"episodes": len(episodes),
            "approach_and_stay": float(np.mean([b["approach_and_stay"] for b in episodes])),
            "reached": float(np.mean([b["reached_at_s"] is not None for b in episodes])),
            "fraction_near": quartiles([b["fraction_near"] for b in episodes]),
            "final_distance_mm": quartiles([b["final_distance_mm"] for b in episodes]),
            "bumped": float(np.mean([b["bumped"] for b in episodes]))}
