"""The terms a task's fitness is made of, each one class: its formula, its weights with their
defaults, and the range it can take in one step (docs/design.md §3; the paper's eqs. 2, 3).

Everything else reads these objects: ``TaskConfig`` takes its weights' defaults and bounds
from them, ``limits.step_range`` sums their ranges into the plausibility bound a result is
checked against, and the worker compiles their formulas (``ens3/worker/fitness.py``: ``at`` is
plain arithmetic on floats, so numba compiles the very function written here). Adding a term
is one class here and its place in :data:`STEP_TERMS` (and in the worker's compiled step, in
the order of that tuple).

Per step of one robot, on its wheel outputs ``out_1, out_2`` ∈ [−1, 1] and its light inputs
``l0..l7`` ∈ [−1, 0] (more negative when brighter):

* :class:`Motion`, eq. (2): ``k1·(m1 + m2) − k2·|m1 − m2|``, ``m_i = max(0, out_i)``.
* :class:`Light`, eq. (3): ``k3·in_f + k4·|in_f − in_r|``, ``in_f = l0+l2+l3+l5``, ``in_r = l6+l7``.
* :class:`Facing` (ens3's): ``k5·min(−l2, −l3)``: only a lamp near and dead ahead pays.
* :class:`Reversing` (ens3's): ``k6·(min(0, out_1) + min(0, out_2))`` ≤ 0.
* :class:`Cruise` (ens3's): ``k7`` times eq. (2) with the task's k1, k2, inside phototaxis.
* :class:`Search` (ens3's): ``k8`` for each new floor cell before a lamp is first faced; it
  reads the robot's position and keeps state, so its formula is the worker's ``SearchTerm``.

Per individual: :class:`NeuronCost` and :class:`SynapseCost`, ``cost·count``, subtracted once
from the mean over episodes (``TaskConfig.total_fitness``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

Range = tuple[float, float]
Inputs = Sequence[float] | np.ndarray  # a robot's 8 light inputs


@dataclass(frozen=True)
class Weight:
    """A task field that weighs a term: its name, default, lower bound and description."""

    name: str
    default: float
    low: float | None = None  # None: only the general bound, −limits.MAX_PARAM
    description: str | None = None


def scaled(k: float, span: Range) -> Range:
    """``k·x`` over ``x ∈ span``, as [min, max] whatever the sign of k."""
    a, b = k * span[0], k * span[1]
    return min(a, b), max(a, b)


class Term:
    """One term of a step's fitness, over the inputs of one robot at one step."""

    weights: ClassVar[tuple[Weight, ...]] = ()  # the task fields it reads, its own first

    @classmethod
    def value(cls, out: Sequence[float], light: Sequence[float], k: Mapping[str, float]) -> float:
        """The term on wheel outputs ``out`` (2), light inputs ``light`` (8), weights ``k``."""
        raise NotImplementedError

    @classmethod
    def step_range(cls, k: Mapping[str, float]) -> Range:
        """[min, max] of the term in one step under weights ``k``: reached, not loose."""
        raise NotImplementedError


class Motion(Term):
    """Eq. (2): fast straight forward motion scores, turning and reversing do not.

    Linear on each half of the unit square of (m1, m2) (m1 ≥ m2, m1 ≤ m2), so its extremes lie
    on the corners: 0 at (0, 0), ``2·k1`` at (1, 1), ``k1 − k2`` at (1, 0) and (0, 1)."""

    weights = (Weight("k1", 1.0), Weight("k2", 1.0))

    @staticmethod
    def at(left: float, right: float, k1: float, k2: float) -> float:
        m1, m2 = max(0.0, left), max(0.0, right)
        return k1 * (m1 + m2) - k2 * abs(m1 - m2)

    @classmethod
    def value(cls, out: Sequence[float], light: Sequence[float], k: Mapping[str, float]) -> float:
        return cls.at(out[0], out[1], k["k1"], k["k2"])

    @classmethod
    def step_range(cls, k: Mapping[str, float]) -> Range:
        k1, k2 = k["k1"], k["k2"]
        return min(0.0, 2 * k1, k1 - k2), max(0.0, 2 * k1, k1 - k2)


class Light(Term):
    """Eq. (3): with k3 < 0 and k4 > 0 light in front scores, the more so with the rear dark.

    ``in_f ∈ [−4, 0]``, ``in_r ∈ [−2, 0]``; linear on each side of ``in_f = in_r``, so the
    extremes lie on the box's corners and where that line leaves the box."""

    weights = (Weight("k3", -1.0), Weight("k4", 0.5))
    CORNERS: ClassVar[tuple[tuple[float, float], ...]] = (
        (0, 0), (-4, 0), (-4, -2), (0, -2), (-2, -2))

    @staticmethod
    def at(light: Inputs, k3: float, k4: float) -> float:
        in_f = light[0] + light[2] + light[3] + light[5]  # FRONT
        in_r = light[6] + light[7]  # REAR
        return k3 * in_f + k4 * abs(in_f - in_r)

    @classmethod
    def value(cls, out: Sequence[float], light: Sequence[float], k: Mapping[str, float]) -> float:
        return cls.at(light, k["k3"], k["k4"])

    @classmethod
    def step_range(cls, k: Mapping[str, float]) -> Range:
        values = [k["k3"] * f + k["k4"] * abs(f - r) for f, r in cls.CORNERS]
        return min(values), max(values)


class Facing(Term):
    """The dimmer of the two sensors straight ahead: nothing for circling a lamp with it at the
    side or for passing by (docs/phototaxis.md). It reads the sensors only, so a real robot can
    be scored by it. ``min(−l2, −l3) ∈ [0, 1]``."""

    weights = (Weight("k5", 0.0, description="facing term: k5·min(−l2, −l3) per step; "
                      "0 = eq. (3) alone"),)

    @staticmethod
    def at(light: Inputs, k5: float) -> float:
        return k5 * min(-light[2], -light[3])

    @classmethod
    def value(cls, out: Sequence[float], light: Sequence[float], k: Mapping[str, float]) -> float:
        return cls.at(light, k["k5"])

    @classmethod
    def step_range(cls, k: Mapping[str, float]) -> Range:
        return scaled(k["k5"], (0.0, 1.0))


class Reversing(Term):
    """A cost on the backward part of each wheel output: a robot brakes at a lamp rather than
    rock back and forth in front of it. ``min(0, out_1) + min(0, out_2) ∈ [−2, 0]``."""

    weights = (Weight("k6", 0.0, low=0, description="reversing cost: k6·(min(0, out_1) + "
                      "min(0, out_2)) per step; 0 = none"),)

    @staticmethod
    def at(left: float, right: float, k6: float) -> float:
        return k6 * (min(0.0, left) + min(0.0, right))

    @classmethod
    def value(cls, out: Sequence[float], light: Sequence[float], k: Mapping[str, float]) -> float:
        return cls.at(out[0], out[1], k["k6"])

    @classmethod
    def step_range(cls, k: Mapping[str, float]) -> Range:
        return scaled(k["k6"], (-2.0, 0.0))


class Cruise(Term):
    """Eq. (2) inside a phototaxis task, ``k7`` times it with the task's k1, k2: the paper's
    obstacle-avoiding "random walk" while the light terms pay for finding the lamp."""

    weights = (Weight("k7", 0.0, low=0, description="phototaxis: + k7 × eq. (2) (k1, k2) per "
                      "step; 0 = none"), *Motion.weights)

    @classmethod
    def value(cls, out: Sequence[float], light: Sequence[float], k: Mapping[str, float]) -> float:
        return k["k7"] * Motion.value(out, light, k)

    @classmethod
    def step_range(cls, k: Mapping[str, float]) -> Range:
        return scaled(k["k7"], Motion.step_range(k))


class Search(Term):
    """``k8`` for each new cell of the floor entered before a lamp is first faced, at most one
    a step (paid at the lamp, an episode's cells come at one step, but never more than one a
    step over the episode, which is what the lease book checks): ``[0, k8]``. Stateful and
    positional: its formula is the worker's ``SearchTerm``, and :meth:`value` is its most."""

    weights = (Weight("k8", 0.0, low=0, description="phototaxis search term: + k8 for each new "
                      "100 mm cell of the floor entered before the robot first faces a lamp; "
                      "0 = none"),)

    @classmethod
    def value(cls, out: Sequence[float], light: Sequence[float], k: Mapping[str, float]) -> float:
        return k["k8"]  # a new cell this step

    @classmethod
    def step_range(cls, k: Mapping[str, float]) -> Range:
        return scaled(k["k8"], (0.0, 1.0))


class Cost:
    """A cost per individual: ``weight·count`` of a part of its network."""

    weight: ClassVar[Weight]

    @classmethod
    def of(cls, weight: float, count: int) -> float:
        return weight * count


class NeuronCost(Cost):
    weight = Weight("cost_neuron", 0.0, low=0)


class SynapseCost(Cost):
    weight = Weight("cost_synapse", 0.0, low=0)


# A task kind's terms, in the order a step sums them (the worker's compiled step adds them in
# this order, so the order is part of every stored fitness value).
STEP_TERMS: dict[str, tuple[type[Term], ...]] = {
    "obstacle": (Motion,),
    "phototaxis": (Light, Facing, Reversing, Cruise, Search),
}
COSTS = (NeuronCost, SynapseCost)  # hidden neurons, synapses: in the order they are added


def weights() -> dict[str, Weight]:
    """Every weight of every term, by name, in the order k1, k2, …"""
    found: dict[str, Weight] = {}
    for terms in STEP_TERMS.values():
        for t in terms:
            for w in t.weights:
                found.setdefault(w.name, w)
    return found


def step_range(kind: str, k: Mapping[str, float]) -> Range:
    """[min, max] of one step's fitness of a task of ``kind`` under weights ``k``: the sum of
    its terms' ranges. Terms share inputs, so the sum is a bound that one step may not reach;
    each term alone is reached."""
    ranges = [t.step_range(k) for t in STEP_TERMS[kind]]
    if len(ranges) == 1:
        return ranges[0]
    return sum(r[0] for r in ranges), sum(r[1] for r in ranges)
