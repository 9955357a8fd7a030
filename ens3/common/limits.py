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

from ens3.common import terms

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
MAX_HEADER_BYTES = 64 * 1024  # a submit's job_id:token attachment (1,024 pairs fit)
# A submit for jobs that asked no trace: 1,024 results of ~300 bytes fit in 1 MiB; only an
# identity holding a lease of a trace job (a robot episode, a replay) may send up to 8 MiB.
MAX_SUBMIT_BYTES = 1024 * 1024

# -- per peer (the coordinator's door, ens3/coordinator/dispatch/admission.py) ---------------
INBOX_MESSAGES = 256  # requests queued for the coordinator's one thread, all peers together
INBOX_BYTES = 96 * 1024 * 1024  # their payloads together
PEER_MESSAGES = 64  # queued requests of one identity (a host may run one worker per core)
PEER_BYTES = 24 * 1024 * 1024  # their payloads
PEER_RATE = 100.0  # requests per second per identity (a token bucket) …
PEER_BURST = 200.0  # … with this burst
PEER_BYTES_RATE = 16 * 1024 * 1024  # payload bytes per second per identity …
PEER_BYTES_BURST = 32 * 1024 * 1024  # … with this burst


def step_range(task: dict[str, Any]) -> tuple[float, float]:
    """[min, max] of one step's fitness term: the task's real range, not a loose bound.

    The sum of the ranges of the task kind's terms (``ens3.common.terms``: each term states
    its own, with the corners of its formula where they are reached), each term's weights read
    from ``task`` or, where it has none, the term's default. With k1 = k2 = 1 an obstacle task
    is [0, 2] per step, [0, 500] for 250 steps. Phototaxis's terms share inputs, so their sum
    is a bound that one step may not reach; each term alone is reached.
    """
    kind = "phototaxis" if task.get("kind", "obstacle") == "phototaxis" else "obstacle"
    k = {name: float(task.get(name, w.default)) for name, w in terms.weights().items()}
    return terms.step_range(kind, k)


def fitness_range(task: dict[str, Any], steps: int) -> tuple[float, float]:
    """[min, max] episode fitness the task can produce in ``steps`` steps, with a small
    margin for the float rounding of the worker's sum."""
    return _episode_range(step_range(task), steps)


def _episode_range(per_step: tuple[float, float], steps: int) -> tuple[float, float]:
    low, high = per_step
    slack = steps * max(abs(low), abs(high)) * 1e-9 + 1e-9
    return steps * low - slack, steps * high + slack


def fitness_bound(task: dict[str, Any], steps: int) -> float:
    """The largest |episode fitness| the task can produce in ``steps`` steps."""
    low, high = fitness_range(task, steps)
    return max(abs(low), abs(high))


def check_fitness(fitness: float, steps: int, job_steps: int, task: dict[str, Any]) -> str | None:
    """Why a result's (fitness, steps) cannot come from this job, or None if it can."""
    return check_result(fitness, steps, job_steps, step_range(task))


def check_result(fitness: float, steps: int, job_steps: int,
                 per_step: tuple[float, float]) -> str | None:
    """``check_fitness`` with the task's ``step_range`` worked out already (the lease book
    keeps it per task: it is the same for every job of a stage)."""
    if not math.isfinite(fitness):
        return f"fitness {fitness} is not finite"
    if steps > job_steps:
        return f"steps {steps} exceed the job's {job_steps}"
    low, high = _episode_range(per_step, steps)
    if not low <= fitness <= high:
        return (f"fitness {fitness:.6g} is outside what {steps} steps can score "
                f"([{low:.6g}, {high:.6g}])")
    return None


def sim_version() -> str:
    """What decides a simulated episode's numbers: ens3's own version and the simulator's
    libraries. A coordinator leases sim jobs only to workers stating the same (docs/limits.md):
    another version would not give the same lineage."""
    from importlib.metadata import PackageNotFoundError, version

    from ens3.common.version import __version__

    parts = [f"ens3 {__version__}"]
    for lib in ("numpy", "numba", "pymunk"):
        try:
            parts.append(f"{lib} {version(lib)}")
        except PackageNotFoundError:
            parts.append(f"{lib} -")
    return "; ".join(parts)


def count_over(items: Any, limit: int, what: str) -> str | None:
    """One line if a decoded list has more than ``limit`` items (checked before parsing them)."""
    if isinstance(items, list | tuple) and len(items) > limit:
        return f"{what}: {len(items)} items, at most {limit} allowed"
    return None
