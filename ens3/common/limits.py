"""Upper bounds on everything a file, a flag or a message can ask ens3 to do (docs/limits.md).

Hostile input is ordinary input: a size or count that nobody would ask for honestly (an
episode of 10**9 steps, a network of 1.5 M neurons, a world of 200,000 walls, 10**8 episodes,
a 30 MB message) is refused at the door with one line, by the models that read experiment
files, ``ens3 set`` values, job specs and wire messages, and again by a worker before it runs
a job. The bounds are far above what the paper's experiments use (2,000 steps, populations of
≤ 60, ≤ 10 hidden neurons) and far below what would exhaust a 24 GiB machine.
"""

from __future__ import annotations

import math
from typing import Any

# -- evolution ----------------------------------------------------------------------------------
MAX_GENERATIONS = 1_000_000
MAX_EPISODES = 100  # per individual and generation
MAX_STEPS = 100_000  # per episode: 10,000 s of robot time at 0.1 s a step
MAX_POPULATION = 10_000  # selection.size, min_size, max_size
MAX_PARAM = 1e6  # |k1..k4|, gamma, weight limits, cost terms, steps of variation

# -- networks -----------------------------------------------------------------------------------
MAX_INPUTS = 256
MAX_OUTPUTS = 64
MAX_HIDDEN = 1_000  # variation.max_hidden, and hidden neurons of any genome
MAX_NEURONS = MAX_OUTPUTS + MAX_HIDDEN  # non-input neurons of a genome
MAX_SYNAPSES = 100_000  # variation.max_synapses, and synapses of any genome

# -- worlds -------------------------------------------------------------------------------------
MAX_SHAPES = 2_000  # walls + boxes + cylinders + lights + start poses of one world
MAX_ARENA_SIDE_MM = 100_000.0  # 100 m
MAX_ARENA_AREA_MM2 = 1e9  # 1,000 m²
MAX_COORDINATE_MM = 1e6  # |any coordinate or size| in a world file

# -- wire and files -----------------------------------------------------------------------------
MAX_MESSAGE_BYTES = 8 * 1024 * 1024  # one zenoh payload; also the zenoh transport's cap
# Nesting of JSON and TOML is bounded by the parsers themselves: pydantic's JSON parser refuses
# a message nested deeper than its recursion limit, and a file too deep for Python's json/tomllib
# is one line ("nested too deeply", common/errors.py and common/network.py catch RecursionError).
MAX_ID = 2**63 - 1  # SQLite INTEGER: job ids, seeds, individual numbers
MAX_TEXT = 10_000  # an error string in a result, a value in `ens3 set`
MAX_CHANGES = 64  # keys in one `ens3 set`


def fitness_bound(task: dict[str, Any], steps: int) -> float:
    """The largest |episode fitness| the task can produce in ``steps`` steps.

    * obstacle, eq. (2): per step ``k1·(m1+m2) − k2·|m1−m2|`` with ``m_i ∈ [0, 1]``, so at most
      ``2·|k1| + 2·|k2|`` (a bound of ``steps · (2·|k1| + 2·|k2|)``);
    * phototaxis, eq. (3): per step ``k3·in_f + k4·|in_f − in_r|`` with ``in_f ∈ [−4, 0]``
      (four light inputs in [−1, 0]) and ``in_r ∈ [−2, 0]``, so ``|in_f − in_r| ≤ 4`` and the
      term is at most ``4·|k3| + 4·|k4|``.

    A small relative margin absorbs float rounding of the worker's sum.
    """
    if task.get("kind", "obstacle") == "phototaxis":
        per_step = 4 * abs(float(task.get("k3", -1.0))) + 4 * abs(float(task.get("k4", 0.5)))
    else:
        per_step = 2 * abs(float(task.get("k1", 1.0))) + 2 * abs(float(task.get("k2", 1.0)))
    return steps * per_step * (1 + 1e-9) + 1e-9


def check_fitness(fitness: float, steps: int, job_steps: int, task: dict[str, Any]) -> str | None:
    """Why a result's (fitness, steps) cannot come from this job, or None if it can."""
    if not math.isfinite(fitness):
        return f"fitness {fitness} is not finite"
    if steps > job_steps:
        return f"steps {steps} exceed the job's {job_steps}"
    bound = fitness_bound(task, steps)
    if abs(fitness) > bound:
        return f"|fitness| {abs(fitness):.6g} exceeds what {steps} steps can score ({bound:.6g})"
    return None


def count_over(items: Any, limit: int, what: str) -> str | None:
    """One line if a decoded list has more than ``limit`` items (checked before parsing them)."""
    if isinstance(items, list | tuple) and len(items) > limit:
        return f"{what}: {len(items)} items, at most {limit} allowed"
    return None
