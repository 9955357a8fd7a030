"""Rates with intervals: the statistics of ``ens3 compare`` and ``ens3 retest`` (pure; scipy).

* :func:`clopper_pearson` — the exact ("conservative") binomial interval, for the share of runs
  whose champion passes a suite: few runs per arm, so no approximation
  (``scipy.stats.binomtest(k, n).proportion_ci(method="exact")``).
* :func:`wilson` — the Wilson score interval (no continuity correction), for success counts
  per world (``proportion_ci(method="wilson")``); it never leaves [0, 1] and behaves at k = 0
  or k = n, unlike the Wald interval.
* :func:`fisher` — Fisher's exact test of two rates, two-sided (``scipy.stats.fisher_exact``
  on the 2 × 2 table [[k₁, n₁ − k₁], [k₂, n₂ − k₂]]).
* :func:`holm` — Holm's step-down correction over a family of p-values.
* :func:`seeds_needed` — how many runs per arm would tell two rates apart: the normal
  approximation for two proportions (Fleiss, *Statistical Methods for Rates and Proportions*,
  1981, eq. 3.14), ``n = (z_{1−α/2}·√(2·p̄·q̄) + z_{1−β}·√(p₁q₁ + p₂q₂))² / (p₁ − p₂)²``
  with p̄ = (p₁ + p₂)/2, then Fleiss, Tytun and Ury's (1980) continuity correction
  ``n' = n/4 · (1 + √(1 + 4/(n·|p₁ − p₂|)))²``, which brings it close to what Fisher's exact
  test (the test the report uses) needs. Both are returned; the report quotes the corrected one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from scipy.stats import binomtest, fisher_exact, norm

Interval = tuple[float, float]


def _check(k: int, n: int) -> None:
    if n < 0 or not 0 <= k <= max(n, 0):
        raise ValueError(f"need 0 <= successes <= trials, got {k} of {n}")


def clopper_pearson(k: int, n: int, level: float = 0.95) -> Interval:
    """Exact binomial interval for ``k`` successes in ``n`` trials; (0, 1) when n = 0."""
    _check(k, n)
    if n == 0:
        return (0.0, 1.0)
    ci = binomtest(k, n).proportion_ci(confidence_level=level, method="exact")
    return (float(ci.low), float(ci.high))


def wilson(k: int, n: int, level: float = 0.95) -> Interval:
    """Wilson score interval for ``k`` successes in ``n`` trials; (0, 1) when n = 0."""
    _check(k, n)
    if n == 0:
        return (0.0, 1.0)
    ci = binomtest(k, n).proportion_ci(confidence_level=level, method="wilson")
    return (max(0.0, float(ci.low)), min(1.0, float(ci.high)))


def fisher(k1: int, n1: int, k2: int, n2: int) -> dict[str, float | None]:
    """Two-sided Fisher's exact test of k₁/n₁ against k₂/n₂: the p-value and the sample odds
    ratio (None where it is 0/0; ``inf`` where only the second arm has a failure-free cell)."""
    _check(k1, n1)
    _check(k2, n2)
    table = [[k1, n1 - k1], [k2, n2 - k2]]
    odds, p = fisher_exact(table, alternative="two-sided")
    odds = float(odds)
    return {"p": float(p), "odds_ratio": None if math.isnan(odds) else odds}


def holm(p: Sequence[float]) -> list[float]:
    """Holm's adjusted p-values, in the order given: the i-th smallest (from 0) is multiplied
    by m − i, the products made non-decreasing in that order and capped at 1. Ties keep their
    order (a stable sort), which does not change the adjusted values."""
    m = len(p)
    out = [0.0] * m
    running = 0.0
    for i, j in enumerate(sorted(range(m), key=lambda j: p[j])):
        running = max(running, min(1.0, (m - i) * p[j]))
        out[j] = running
    return out


def seeds_needed(p1: float, p2: float, alpha: float = 0.05, power: float = 0.80
                 ) -> dict[str, int | None]:
    """Runs per arm for a two-sided test at level ``alpha`` to tell rates p₁ and p₂ apart
    with probability ``power`` (module docstring: the formula and its continuity correction).
    None for both when p₁ = p₂ (no number of runs will)."""
    for v in (p1, p2):
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"rates must be in [0, 1], got {v}")
    if not (0 < alpha < 1 and 0 < power < 1):
        raise ValueError("alpha and power must be in (0, 1)")
    d = abs(p1 - p2)
    if d == 0:
        return {"uncorrected": None, "corrected": None}
    bar = (p1 + p2) / 2
    za, zb = norm.ppf(1 - alpha / 2), norm.ppf(power)
    n = (za * math.sqrt(2 * bar * (1 - bar)) + zb * math.sqrt(p1 * (1 - p1) + p2 * (1 - p2))) ** 2
    n /= d * d
    corrected = n / 4 * (1 + math.sqrt(1 + 4 / (n * d))) ** 2
    return {"uncorrected": math.ceil(n - 1e-9), "corrected": math.ceil(corrected - 1e-9)}
