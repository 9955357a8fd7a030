"""The ENS³ selection operator S: Poisson ranking with a variable population size.

Source: Pasemann et al., section 2 ("the number of network copies passed from the old to the new
population - the off-spring - depends on the selection operator S"), in the form the NERD toolkit
implements for ENS³ (docs/design.md §4). With fitness p_i of the n individuals:

    m    = −min(0, min_i p_i)
    p'_i = (p_i + m) / (p_max + m)                      (so p' ∈ [0, 1] and p'_best = 1)
    σ²   = variance of p' (population variance, ddof 0)
    o_i  = exp(−γ(1 − p'_i)/σ²) / Σ_j exp(−γ(1 − p'_j)/σ²)
    k_i  ~ Poisson(z · o_i),   z = size − elites        (``size`` = the target n)

Degenerate cases, handled explicitly:

* NaN or ±inf fitness → ``ValueError`` (the caller maps a failed evaluation to a finite value);
  an empty population → ``ValueError``;
* all fitness values equal, which covers a single individual, p_max + m = 0 (that happens only
  when all are equal and ≤ 0) and σ² = 0: o is uniform, 1/n each;
* otherwise p_max + m > 0, and the best has p' = 1 exactly, so its term is exp(0) = 1 and the
  sum never vanishes; a tiny σ² only sends the others' terms to 0 (if σ² underflows to 0 the
  best individuals share all the mass), without overflow.

Plan semantics (:func:`select`), with the ranking best first and ties broken by index:

* the ``elites`` best always survive unchanged, and all k_i of an elite are mutated copies;
* a non-elite with k_i ≥ 1 survives unchanged and has k_i − 1 mutated copies; k_i = 0 dies.
  So the next size is elites + Σ k_i, whose mean is elites + z = size: it varies around n;
* bounds: below ``min_size``, one more child each for the best, second best, ... (cycling
  through the ranking) until ``min_size``; above ``max_size``, children of the worst-ranked
  parents go first, then the worst-ranked survivors, never an elite.

``survivors`` and ``children`` are listed in rank order (best first); a parent with several
children appears that many times in a row. Deterministic given (fitness, params, rng state).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ens3.common.params import SelectionParams


@dataclass(frozen=True)
class SelectionPlan:
    """What the next generation is made of, as indices into the current population."""

    survivors: list[int]  # kept unchanged (elites first, then rank order)
    children: list[int]  # parent index of each mutated copy (rank order of the parents)

    @property
    def size(self) -> int:
        return len(self.survivors) + len(self.children)


def offspring_probabilities(fitness: np.ndarray, gamma: float) -> np.ndarray:
    """The o_i of Poisson ranking (they sum to 1); :func:`offspring_counts` draws from z·o."""
    return _probabilities(_checked(fitness), gamma)


def offspring_counts(
    fitness: np.ndarray, params: SelectionParams, rng: np.random.Generator
) -> np.ndarray:
    """The number of offspring k_i ~ Poisson(z·o_i) of each individual (an int array)."""
    o = _probabilities(_checked(fitness), params.gamma)
    z = params.size - params.elites
    return rng.poisson(z * o).astype(np.int64)


def select(fitness: np.ndarray, params: SelectionParams, rng: np.random.Generator) -> SelectionPlan:
    """S: draw the k_i (:func:`offspring_counts`) and :func:`plan` the next generation."""
    return plan(fitness, offspring_counts(fitness, params, rng), params)


def plan(fitness: np.ndarray, counts: np.ndarray, params: SelectionParams) -> SelectionPlan:
    """The deterministic half of S: survivors and children from the k_i, within the bounds."""
    p = _checked(fitness)
    k = np.asarray(counts, dtype=np.int64).tolist()
    if len(k) != len(p) or min(k) < 0:
        raise ValueError(f"counts: need {len(p)} non-negative integers, got {k}")
    rank = np.argsort(-p, kind="stable").tolist()  # best first; equal fitness: lower index first
    elites = rank[: params.elites]
    is_elite = [False] * len(rank)
    for i in elites:
        is_elite[i] = True
    survivors = elites + [i for i in rank if not is_elite[i] and k[i] >= 1]
    children = [i for i in rank for _ in range(k[i] if is_elite[i] else k[i] - 1)]
    children = _fill(children, rank, params.min_size - len(survivors))
    excess = len(survivors) + len(children) - params.max_size
    if excess > 0:
        drop = min(excess, len(children))
        children = children[: len(children) - drop]
        survivors = survivors[: max(len(survivors) - (excess - drop), len(elites))]
    return SelectionPlan(survivors=survivors, children=children)


def _fill(children: list[int], rank: list[int], need: int) -> list[int]:
    """Add children to the best, second best, ... (cycling) until ``need``; keep rank order."""
    missing = need - len(children)
    if missing <= 0:
        return children
    extra = [rank[j % len(rank)] for j in range(missing)]
    position = {i: r for r, i in enumerate(rank)}
    return sorted(children + extra, key=position.__getitem__)


def _checked(fitness: np.ndarray) -> np.ndarray:
    p = np.asarray(fitness, dtype=float)
    if p.ndim != 1 or p.size == 0:
        raise ValueError(f"fitness: need a non-empty 1-D array, got shape {p.shape}")
    bad = np.flatnonzero(~np.isfinite(p))
    if bad.size:
        raise ValueError(f"fitness: individual {bad[0]} has non-finite fitness {p[bad[0]]}")
    return p


def _probabilities(p: np.ndarray, gamma: float) -> np.ndarray:
    if p.max() == p.min():  # all equal (one individual; p_max + m = 0; σ² = 0): uniform
        return np.full(p.size, 1.0 / p.size)
    m = -min(0.0, float(p.min()))
    q = (p + m) / (float(p.max()) + m)  # p_max + m ≥ p_max − p_min > 0 here
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        x = gamma * (1.0 - q) / q.var()  # σ² may underflow to 0: x = inf, o = 0
    e = np.where(q == 1.0, 1.0, np.exp(-x))  # the best: exp(0) = 1 exactly, even if σ² = 0
    return e / e.sum()
