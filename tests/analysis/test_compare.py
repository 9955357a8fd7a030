"""ens3 compare's numbers and words, on synthetic runs (the CLI runs in tests/integration)."""

from __future__ import annotations

from ens3.analysis.compare import RunData, mann_whitney, summarise
from ens3.analysis.comparereport import report_markdown, verdicts


def run(run_id: int, arm: str, best: list[float], synapses: int = 5) -> RunData:
    evals = [10 * (g + 1) for g in range(len(best))]
    return RunData(run_id, arm, run_id, "finished", best, evals, 1, 0, synapses,
                   held_out=[best[-1] - 1.0])


def test_evaluations_to_threshold_is_the_budget_when_first_reached() -> None:
    """The evaluations spent up to the first generation whose best reaches the threshold."""
    r = run(1, "a", [1.0, 4.0, 9.0, 12.0])
    assert r.to_reach(9.0) == 30 and r.to_reach(100.0) is None and r.to_reach(None) is None


def test_u_test_direction_and_effect_size() -> None:
    """All of A above all of B: r = +1 and a small p; reversed: r = −1; Bonferroni ×pairs."""
    hi, lo = [10.0, 11, 12, 13, 14, 15], [1.0, 2, 3, 4, 5, 6]
    t = mann_whitney(hi, lo, pairs=3)
    assert t is not None and t["r"] == 1.0 and t["p"] < 0.01
    assert t["p_bonferroni"] == min(1.0, 3 * t["p"])
    back = mann_whitney(lo, hi, pairs=1)
    assert back is not None and back["r"] == -1.0
    assert mann_whitney([1.0], lo, pairs=1) is None  # too few runs to test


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
