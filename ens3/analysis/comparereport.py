"""``ens3 compare``'s output: figures (curves, champions) and report.md, from analysis.compare.

Words follow fixed rules, so the report never claims more than the numbers: a difference is
"strong evidence" when the Holm–Bonferroni-adjusted p (over every test of the report) < 0.01,
"evidence" when < 0.05, otherwise "no clear difference"; the effect size |r| (rank-biserial) is negligible < 0.12 ≤ small < 0.28 ≤
medium < 0.42 ≤ large (Vargha–Delaney's A = 0.56 / 0.64 / 0.71, as r = 2A − 1). Rates are
never shown without their interval: the share of runs with k of n and a Clopper–Pearson 95 %
interval, a world's episodes with a Wilson 95 % interval (``analysis.passrates``).
"""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.ticker import MaxNLocator

from ens3.analysis.compare import MEASURES, RunData
from ens3.analysis.figure import new_figure, save_figure, styled

COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf"]


def _arms(summary: dict[str, Any]) -> list[str]:
    return list(summary["arms"])


def curves_figure(runs: list[RunData], summary: dict[str, Any], path: Path) -> None:
    """Median and interquartile band of each generation's best, per generation and per
    evaluations spent."""
    with styled():
        fig = new_figure(9.0, 3.4)
        by_gen, by_eval = fig.subplots(1, 2)
        for i, arm in enumerate(_arms(summary)):
            mine = [r for r in runs if r.arm == arm and r.best]
            if not mine:
                continue
            c = COLOURS[i % len(COLOURS)]
            _band(by_gen, *_by_generation(mine), c, f"{arm} (n={len(mine)})")
            _band(by_eval, *_by_evaluations(mine, summary["budget"]), c, arm)
        if summary.get("threshold") is not None:
            for ax in (by_gen, by_eval):
                ax.axhline(summary["threshold"], color="0.5", lw=0.8, ls="--")
        by_gen.xaxis.set_major_locator(MaxNLocator(integer=True))
        by_gen.set(xlabel="generation", ylabel="best fitness of the generation",
                   title="per generation (median, IQR)")
        by_eval.set(xlabel="selection evaluations spent", title="per evaluations spent")
        by_gen.legend(loc="best")
        save_figure(fig, path)


def _band(ax: Any, x: np.ndarray, q: np.ndarray, colour: str, label: str) -> None:
    ax.plot(x, q[1], color=colour, lw=1.6, label=label)
    ax.fill_between(x, q[0], q[2], color=colour, alpha=0.2, lw=0)


def _by_generation(runs: list[RunData]) -> tuple[np.ndarray, np.ndarray]:
    n = min(len(r.best) for r in runs)  # generations every run of the arm has done
    values = np.array([r.best[:n] for r in runs])
    return np.arange(n), np.percentile(values, [25, 50, 75], axis=0)


def _by_evaluations(runs: list[RunData], budget: int) -> tuple[np.ndarray, np.ndarray]:
    """Each run's latest generation best at each point of a common grid of evaluations, up to
    where every run of the arm has got (as the per-generation panel stops at the generations
    every run has done). The grid holds each run's own evaluation counts, so every
    generation's best, the last one included, is on the curve."""
    ends = [r.evaluations[-1] for r in runs]
    points = np.concatenate([np.linspace(0, budget, 200), *[r.evaluations for r in runs]])
    grid = np.unique(points[points <= min(ends)])
    rows = []
    for r in runs:
        idx = np.searchsorted(np.array(r.evaluations), grid, side="right") - 1
        rows.append(np.where(idx >= 0, np.array(r.best)[np.clip(idx, 0, None)], np.nan))
    values = np.array(rows)
    keep = ~np.isnan(values).any(axis=0)  # before a run's first generation: no value yet
    q = np.full((3, len(grid)), np.nan)
    q[:, keep] = np.percentile(values[:, keep], [25, 50, 75], axis=0)
    return grid, q


def champions_figure(runs: list[RunData], summary: dict[str, Any], path: Path) -> None:
    """One dot per run: held-out re-test fitness, evaluations to threshold, champion size."""
    arms = _arms(summary)
    panels = [("held_out", "held-out fitness of the champion"),
              ("evaluations_to_threshold", "evaluations to threshold\n(× = never: budget + 1)"),
              ("champion_synapses", "champion synapses")]
    rows = {r["run_id"]: r for r in summary["runs"]}
    with styled():
        fig = new_figure(9.0, 3.2)
        for ax, (m, title) in zip(fig.subplots(1, 3), panels, strict=True):
            for i, arm in enumerate(arms):
                vals = [rows[r.run_id][m] for r in runs if r.arm == arm]
                vals = [v for v in vals if v is not None]
                if not vals:
                    continue
                x = i + np.linspace(-0.15, 0.15, len(vals)) if len(vals) > 1 else np.array([i])
                never = np.array(vals) > summary["budget"] if m.startswith("evaluations") \
                    else np.zeros(len(vals), bool)
                c = COLOURS[i % len(COLOURS)]
                ax.scatter(x[~never], np.array(vals)[~never], s=14, color=c)
                ax.scatter(x[never], np.array(vals)[never], s=20, marker="x", color=c)
                ax.hlines(np.median(vals), i - 0.3, i + 0.3, color="k", lw=1.2)
            ax.set_xticks(range(len(arms)), arms, rotation=20)
            ax.set_title(title)
        save_figure(fig, path)


# -- words --------------------------------------------------------------------------------------


def certainty(p_adj: float) -> str:
    if p_adj < 0.01:
        return "strong evidence"
    if p_adj < 0.05:
        return "evidence"
    return "no clear difference"


def magnitude(r: float) -> str:
    a = abs(r)
    return ("negligible" if a < 0.12 else "small" if a < 0.28 else "medium" if a < 0.42
            else "large")


def verdicts(summary: dict[str, Any]) -> list[str]:
    """Per measure: the arm with the best median, then one clause per pair of arms."""
    out = []
    for m, (what, higher_better) in MEASURES.items():
        medians = {a: v[m]["median"] for a, v in summary["arms"].items()
                   if v[m]["median"] is not None}
        if not medians:
            continue
        if m == "evaluations_to_threshold" and not any(
                v["success_rate"] for v in summary["arms"].values()):
            out.append(f"**{what}** — no run of any arm reached the threshold "
                       f"({_num(summary['threshold'])}): nothing to compare.")
            continue
        top = (max if higher_better else min)(medians.values())
        leads = [a for a, v in medians.items() if v == top]
        lead = leads[0] if len(leads) == 1 else f"a tie of {', '.join(leads)}"
        clauses = [_clause(pair, t, summary, m, higher_better)
                   for pair, t in summary["tests"][m].items() if t is not None]
        direction = "higher" if higher_better else "lower"
        tested = "; ".join(clauses) if clauses else "No test (an arm has fewer than two runs)"
        out.append(f"**{what}** ({direction} is better) — best median: {lead} "
                   f"({_num(top)}). {tested}.")
    return out


def _clause(pair: str, t: dict[str, Any], summary: dict[str, Any], m: str,
            higher_better: bool) -> str:
    a, b = pair.split(" vs ")
    ma, mb = summary["arms"][a][m]["median"], summary["arms"][b][m]["median"]
    sure = certainty(t["p_adjusted"])
    numbers = (f"U = {t['U']:g}, {t['method']} p = {t['p']:.3g}, Holm p = "
               f"{t['p_adjusted']:.3g}, r = {t['r']:+.2f}, {magnitude(t['r'])} effect")
    if sure == "no clear difference":
        return f"{a} vs {b}: no clear difference ({_num(ma)} vs {_num(mb)}; {numbers})"
    a_better = (t["r"] > 0) == higher_better
    win, lose = (a, b) if a_better else (b, a)
    return (f"{win} beats {lose}, {sure} ({_num(ma)} vs {_num(mb)} for {a} vs {b}; "
            f"{numbers})")


def _num(v: float | None) -> str:
    return "—" if v is None else f"{v:.4g}"


def _q(d: dict[str, Any]) -> str:
    if d["median"] is None:
        return "—"
    return f"{_num(d['median'])} [{_num(d['q1'])}, {_num(d['q3'])}]"


def unfinished_note(summary: dict[str, Any]) -> list[str]:
    """A warning paragraph if some runs have not finished (the campaign is still running, or
    was interrupted): their numbers are those of their last completed generation."""
    left = [r for r in summary["runs"] if r["status"] != "finished"]
    if not left:
        return []
    states = ", ".join(f"{n} {s}" for s, n in sorted(Counter(r["status"] for r in left).items()))
    return [f"**Not finished: {len(left)} of {len(summary['runs'])} runs** ({states}); each "
            "counts with its last completed generation. Finish them with `ens3 campaign FILE "
            "--db DB --resume`, then compare again.", ""]


def report_markdown(summary: dict[str, Any], figures: list[str], command: str) -> str:
    th = summary["threshold"]
    lines = [f"# Campaign {summary['campaign']}: arms compared", "",
             f"Made by `{command}`. Medians with interquartile range [Q1, Q3] over each arm's "
             f"runs; threshold {_num(th)}; the largest budget spent by a run: "
             f"{summary['budget']} selection evaluations.", "",
             _registered(summary.get("preregistration")), "",
             *(["**Interim look**: only the seeds every arm has finished; the campaign's sealed "
                "suites were not consulted (they are the final report's).", ""]
               if summary.get("interim") else []),
             *unfinished_note(summary),
             "| arm | runs (finished) | evaluations | final best | held-out fitness | "
             "success | evaluations to threshold (successful runs) | champion hidden | "
             "champion synapses |",
             "|---|---|---|---|---|---|---|---|---|"]
    for arm, a in summary["arms"].items():
        rate = ("—" if a["success_rate"] is None else
                _rate(a["success_runs"], a["runs"], a["success_clopper_pearson95"]))
        lines.append(f"| {arm} | {a['runs']} ({a['finished']}) | {_q(a['evaluations'])} | "
                     f"{_q(a['final_best'])} | {_q(a['held_out'])} | {rate} | "
                     f"{_q(a['evaluations_to_threshold_successful'])} | "
                     f"{_q(a['champion_hidden'])} | {_q(a['champion_synapses'])} |")
    lines += ["", _reached_note(summary), *suite_sections(summary)]
    lines += ["", *[f"![{f}]({f})" for f in figures], "", "## Which arm wins on what", ""]
    lines += [f"* {v}" for v in verdicts(summary)] or ["* (fewer than two runs per arm: no tests)"]
    lines += ["", _rules(summary)]
    behaviour = {k: a["behaviour"] for k, a in summary["arms"].items() if a["behaviour"]}
    if behaviour:
        lines += ["", "## Phototaxis behaviour of the champions (held-out worlds)", "",
                  "| arm | episodes | approach and stay | reached a lamp | fraction of the "
                  "episode at a lamp | final distance, mm | bumped |", "|---|---|---|---|---|---|---|"]
        for k, b in behaviour.items():
            lines.append(f"| {k} | {b['episodes']} | {100 * b['approach_and_stay']:.0f} % | "
                         f"{100 * b['reached']:.0f} % | {_q(b['fraction_near'])} | "
                         f"{_q(b['final_distance_mm'])} | {100 * b['bumped']:.0f} % |")
    return "\n".join(lines) + "\n"


def _registered(reg: dict[str, Any] | None) -> str:
    if reg is None:
        return "**Not pre-registered**: the DB holds no record of the campaign file before its runs."
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime(reg["registered_at"]))
    order = "before its first run" if reg["before_first_run"] else "AFTER its first run"
    seeds = reg["seeds"]
    shown = ", ".join(map(str, seeds[:12])) + (", …" if len(seeds) > 12 else "")
    return (f"Pre-registered {when}, {order}: campaign file sha256 `{reg['sha256']}`, "
            f"{len(seeds)} seeds ({shown}).")


def _rate(k: int, n: int, ci: list[float]) -> str:
    """k of n as a share with its 95 % interval, e.g. '4/6 = 67 % [22, 96]'."""
    if not n:
        return "—"
    return f"{k}/{n} = {100 * k / n:.0f} % [{100 * ci[0]:.0f}, {100 * ci[1]:.0f}]"


def _reached_note(summary: dict[str, Any]) -> str:
    arms = summary["arms"].values()
    if summary["threshold"] is None:
        return "No threshold: no run is said to have reached one."
    fixed = sum(a.get("reevaluated", 0) for a in arms)
    total = sum(a["runs"] for a in arms)
    how = ("each generation's best re-evaluated on the campaign's fixed episodes "
           "(`[reevaluate]`: the same seeds for every generation, run and arm)" if fixed == total
           else f"{fixed} of {total} runs on a fixed re-evaluation of each generation's best, "
           "the others (none re-evaluated: --no-retest, or a generation without its best) on "
           "the best of one training evaluation")
    return (f"\"Success\": the runs that reached the threshold, judged on {how}; k/n runs, "
            "% [Clopper–Pearson 95 % interval].")


def suite_sections(summary: dict[str, Any]) -> list[str]:
    """Per suite: the arms' pass rates with their intervals, per-world success, Fisher tests
    (Holm over the report's family) and the seeds that would tell the rates apart."""
    out: list[str] = []
    for name, s in (summary.get("suites") or {}).items():
        seen = s["consulted_before"]
        sealed = ("sealed; consulted " + (f"{seen} times" if seen is not None else
                                          "an unrecorded number of times") + " before this report"
                  if s["sealed"] else "not sealed")
        out += ["", f"## Suite {name} ({sealed})", "",
                "Share of each arm's runs whose champion passes the suite, k/n = % "
                "[Clopper–Pearson 95 %]; per world, the arm's successful episodes pooled over "
                "its champions, % [Wilson 95 %]. Champions: " + (", ".join(
                    f"{n} {how}" for how, n in sorted(s.get("champions", {}).items())) or "none")
                + ".", "",
                "| arm | champions passing | " + " | ".join(s["worlds"]) + " |",
                "|---|---|" + "---|" * len(s["worlds"])]
        for arm, a in s["arms"].items():
            worlds = [w for w in a["worlds"].values()]
            cells = [f"{w['successes']}/{w['episodes']} = {100 * (w['rate'] or 0):.0f} % "
                     f"[{100 * w['wilson95'][0]:.0f}, {100 * w['wilson95'][1]:.0f}]"
                     for w in worlds]
            out.append(f"| {arm} | {_rate(a['passed'], a['runs'], a['clopper_pearson95'])} | "
                       + " | ".join(cells) + " |")
        out += [""]
        out += [f"* {pair}: {_fisher_clause(t)}" for pair, t in s["tests"].items()
                if t is not None] or ["* (an arm has no judged champion: no test)"]
    return out


def _fisher_clause(t: dict[str, Any]) -> str:
    need = t["seeds_needed"]
    n80, n95 = need["power80"]["corrected"], need["power95"]["corrected"]
    seeds = ("the observed rates are equal: no number of seeds tells them apart" if n80 is None
             else f"to tell the observed rates apart at 95 % confidence: {n80} seeds per arm "
             f"with 80 % power, {n95} with 95 % (n = {t['n'][0]}, {t['n'][1]} here)")
    return (f"Fisher's exact p = {t['p']:.3g}, Holm p = {t['p_adjusted']:.3g} — "
            f"{certainty(t['p_adjusted'])}; {seeds}")


def _rules(summary: dict[str, Any]) -> str:
    fixed = summary.get("fixed_topology") or []
    sizes = (f" Champion sizes are not compared with {', '.join(fixed)}: its topology is fixed, "
             "so its sizes are a setting, not a result." if fixed else "")
    return ("Tests: two-sided Mann–Whitney U (scipy) per measure and pair of arms; the p-value "
            "is exact when there are no ties and each arm has at most 30 runs, else the normal "
            "approximation with the tie correction (each test names its method); effect size "
            "the rank-biserial r = 2U/(n₁n₂) − 1 (r > 0: the first arm's values tend to be "
            "larger). Pass rates: Fisher's exact test, two-sided (scipy), per suite and pair "
            "of arms; seeds needed by the two-proportion normal formula with the Fleiss–Tytun–Ury "
            "continuity correction (ens3/analysis/stats.py). "
            f"Holm–Bonferroni over the family of all {summary.get('family', 0)} tests "
            "of this report; 'strong evidence' at adjusted p < 0.01, 'evidence' at < 0.05; "
            "|r| < 0.12 negligible, < 0.28 small, < 0.42 medium, else large." + sizes)
