"""ens3.analysis.stats against hand-worked and textbook values."""

from __future__ import annotations

import math

import pytest
from scipy.stats import binom, fisher_exact

from ens3.analysis.stats import clopper_pearson, fisher, holm, seeds_needed, wilson


def test_clopper_pearson_four_of_six() -> None:
    """4 of 6 has the exact 95 % interval [0.223, 0.957] (issue 37's figure)."""
    low, high = clopper_pearson(4, 6)
    assert (round(low, 3), round(high, 3)) == (0.223, 0.957)


def test_clopper_pearson_edges() -> None:
    """0 of n starts at 0 and n of n ends at 1; the other end is the 'rule of three' exact
    bound 1 − 0.025^(1/n); no trials at all is the whole of [0, 1]."""
    low, high = clopper_pearson(0, 10)
    assert low == 0.0 and high == pytest.approx(1 - 0.025 ** (1 / 10))
    low, high = clopper_pearson(10, 10)
    assert high == 1.0 and low == pytest.approx(0.025 ** (1 / 10))
    assert clopper_pearson(0, 0) == (0.0, 1.0)


def test_wilson_hand_worked() -> None:
    """Wilson for 4 of 6 at 95 %: centre (p + z²/2n)/(1 + z²/n), half-width
    z·√(p q/n + z²/4n²)/(1 + z²/n) = [0.300, 0.903] by hand."""
    low, high = wilson(4, 6)
    assert (round(low, 3), round(high, 3)) == (0.300, 0.903)


def test_wilson_is_narrower_than_clopper_pearson() -> None:
    """The exact interval is conservative: Wilson sits inside it for the same counts."""
    for k, n in [(1, 20), (10, 20), (19, 20)]:
        (wl, wh), (cl, ch) = wilson(k, n), clopper_pearson(k, n)
        assert cl <= wl and wh <= ch


def test_counts_are_checked() -> None:
    """More successes than trials is refused, not silently clipped."""
    with pytest.raises(ValueError, match="successes"):
        clopper_pearson(7, 6)
    with pytest.raises(ValueError, match="successes"):
        wilson(-1, 6)


def test_fisher_lady_tasting_tea() -> None:
    """Fisher's own table (The Design of Experiments, 1935): 3 of 4 cups right either way,
    [[3, 1], [1, 3]]; the hypergeometric probabilities are 1, 16, 36, 16, 1 in 70, so the
    two-sided p is (1 + 16 + 16 + 1)/70 = 0.4857 and the odds ratio 9."""
    res = fisher(3, 4, 1, 4)
    assert res["p"] == pytest.approx(34 / 70)
    assert res["odds_ratio"] == pytest.approx(9.0)


def test_fisher_ten_of_ten_against_zero_of_ten() -> None:
    """All against none in 10 runs each: p = 2/C(20, 10) = 1.08e-5."""
    assert fisher(10, 10, 0, 10)["p"] == pytest.approx(2 / math.comb(20, 10))


def test_holm_ordering() -> None:
    """Holm over [0.01, 0.04, 0.03, 0.005]: sorted 0.005·4, 0.01·3, 0.03·2, 0.04·1 = 0.02,
    0.03, 0.06, 0.04 → made non-decreasing 0.02, 0.03, 0.06, 0.06; returned in input order."""
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])  # capped at 1
    assert holm([]) == []


def _fisher_power(p1: float, p2: float, n: int, alpha: float = 0.05) -> float:
    """The exact power of the two-sided Fisher test with n runs per arm: the sum of the
    probabilities of the outcomes it rejects."""
    return sum(binom.pmf(a, n, p1) * binom.pmf(b, n, p2)
               for a in range(n + 1) for b in range(n + 1)
               if fisher_exact([[a, n - a], [b, n - b]])[1] < alpha)


def test_seeds_needed_formula_and_its_power() -> None:
    """40 % vs 80 %: the formula by hand gives n = (1.96·√(2·0.6·0.4) + 0.8416·√0.4)²/0.16
    = 22.3 → 23, corrected n/4·(1 + √(1 + 4/(0.4 n)))² = 27.1 → 28; Fisher's exact test with
    the corrected n per arm has at least the asked-for power (exact enumeration), and with
    two thirds of it clearly less."""
    got = seeds_needed(0.4, 0.8)
    assert got == {"uncorrected": 23, "corrected": 28}
    assert _fisher_power(0.4, 0.8, 28) >= 0.80
    assert _fisher_power(0.4, 0.8, 18) < 0.7


def test_seeds_needed_more_power_needs_more_seeds() -> None:
    """At 95 % power more runs are needed than at 80 %; equal rates need infinitely many."""
    assert seeds_needed(0.4, 0.8, power=0.95)["corrected"] > seeds_needed(0.4, 0.8)["corrected"]
    assert seeds_needed(0.5, 0.5) == {"uncorrected": None, "corrected": None}
    assert seeds_needed(0.0, 1.0)["corrected"] == 4  # n = 1.96²/2 = 1.92, corrected 3.64
