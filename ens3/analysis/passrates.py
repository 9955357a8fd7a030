"""Pass rates of a campaign's champions on behaviour suites, with intervals and tests.

Per suite and arm: how many of the arm's runs have a champion that passes the suite, with a
Clopper–Pearson 95 % interval (the runs are the independent units: one champion each); per
world the arm's successful episodes with a Wilson 95 % interval (episodes pooled over the
arm's champions — several episodes of one champion are not independent draws of the arm's
rate, so read these intervals as too narrow for the arm and right for the pooled champions).
Per pair of arms: Fisher's exact test of their pass rates (its ``p_adjusted`` set by the
report's Holm over its whole family) and the runs per arm that would tell the two observed
rates apart at 95 % confidence with 80 % and with 95 % power (``stats.seeds_needed``).
Pure: the judging of champions is ``judge(...)``'s caller's.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

from ens3.analysis.stats import clopper_pearson, fisher, seeds_needed, wilson


@dataclass(frozen=True)
class Judged:
    """One run's champion judged on one suite: successes per world (suite order)."""

    arm: str
    run_id: int
    passed: bool
    successes: tuple[int, ...]
    episodes: int


def suite_summary(name: str, sealed: bool, worlds: list[str], judged: list[Judged],
                  arms: list[str], consulted_before: int | None) -> dict[str, Any]:
    """The JSON-ready summary of one suite over a campaign's arms."""
    out_arms = {}
    for arm in arms:
        mine = [j for j in judged if j.arm == arm]
        k, n = sum(j.passed for j in mine), len(mine)
        low, high = clopper_pearson(k, n)
        per_world = {}
        for w, world in enumerate(worlds):
            s, e = sum(j.successes[w] for j in mine), sum(j.episodes for j in mine)
            wl, wh = wilson(s, e)
            per_world[world] = {"successes": s, "episodes": e,
                                "rate": s / e if e else None, "wilson95": [wl, wh]}
        out_arms[arm] = {"runs": n, "passed": k, "rate": k / n if n else None,
                         "clopper_pearson95": [low, high], "worlds": per_world,
                         "passed_runs": [j.run_id for j in mine if j.passed]}
    tests = {f"{a} vs {b}": pass_test(out_arms[a], out_arms[b])
             for a, b in itertools.combinations(arms, 2)}
    return {"name": name, "sealed": sealed, "worlds": worlds,
            "consulted_before": consulted_before, "arms": out_arms, "tests": tests}


def pass_test(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any] | None:
    """Fisher's exact test of two arms' pass rates, with the seeds needed; None if an arm
    has no judged run."""
    if not a["runs"] or not b["runs"]:
        return None
    res = fisher(a["passed"], a["runs"], b["passed"], b["runs"])
    return {"test": "fisher", "p": res["p"], "p_adjusted": res["p"],
            "odds_ratio": res["odds_ratio"], "n": [a["runs"], b["runs"]],
            "seeds_needed": {"power80": seeds_needed(a["rate"], b["rate"], power=0.80),
                             "power95": seeds_needed(a["rate"], b["rate"], power=0.95)}}


def family(suites: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """Every pass-rate test of the suites (joins the report's Holm family)."""
    return [t for s in suites.values() for t in s["tests"].values() if t is not None]
