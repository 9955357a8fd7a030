"""The robot, thinking: one episode run server-side, as the browser animates it.

The episode is ``worker.evaluate.evaluate_episode(..., trace=True)`` with the seed
``common.seeding.cli_episode_seed(seed, episode)`` and the task ``ens3 evaluate`` would use
(the default task of the network's 8 or 16 inputs, default or given steps): exactly what
``ens3 replay --trace`` runs, so the fitness shown is the one ``ens3 evaluate`` prints for the
same network, world and seed. The trace goes to the browser in the ``ens3.trace/1`` form the
``traces`` table stores (``worker.robot.tracejson``), so stored robot episodes and fresh ones
are drawn by the same code. The fitness so far is the running sum of the same per-step term
(``worker.fitness.step_fitness``) over the trace; its last value is the episode's fitness.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ens3.analysis.lesion import Setting, episode_seeds, study
from ens3.common.errors import Ens3Error
from ens3.common.network import Genome, parse_genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import World, parse_world
from ens3.worker.evaluate import evaluate_episode
from ens3.worker.fitness import step_fitness
from ens3.worker.robot.tracejson import trace_from_dict, trace_to_dict
from ens3.worker.trace import Trace

MAX_SEED = 2**63 - 1
MAX_STEPS = 20_000  # ten times a paper episode: a bound on what one request may cost
KINDS = {8: "obstacle", 16: "phototaxis"}
MAX_LESIONS = 100  # synapses a lesion study from a page may take apart (one episode set each)
MAX_TRACE_CELLS = 2_000_000  # steps × (inputs + neurons) of one trace: ~40 MB of JSON


@dataclass(frozen=True)
class CostModel:
    """What one request costs in CPU seconds: ``robot_step_s`` a robot-step (the simulator,
    the sensors, the trace) and ``synapse_step_s`` a synapse-step (the network), measured by
    bench/episode_cost.py (docs/workbench.md, "What a request may cost"); a request whose
    estimate is over ``budget_s`` is refused before anything runs."""

    robot_step_s: float
    synapse_step_s: float
    budget_s: float

    def seconds(self, robot_steps: int, synapse_steps: int) -> float:
        return robot_steps * self.robot_step_s + synapse_steps * self.synapse_step_s

    @property
    def robot_step_weight(self) -> float:
        """A robot-step in synapse-steps: the bound counts steps × (synapses + this)."""
        return self.robot_step_s / self.synapse_step_s


# Measured here (bench/episode_cost.py: CPU seconds on a loaded 2-core machine; three runs), and
# rounded up. A traced episode steps one robot alone and turns its trace into JSON: fitted
# 61-96 µs a robot-step, 20-66 ns a synapse-step. A lesion study's episodes run in lockstep
# batches: fitted 6.1 µs and 13 ns; issue 35's 6-self-loop study measured 9.5 µs a robot-step.
EPISODE_COST = CostModel(robot_step_s=120e-6, synapse_step_s=70e-9, budget_s=5.0)
LESION_COST = CostModel(robot_step_s=10e-6, synapse_step_s=30e-9, budget_s=10.0)


class EpisodeRequest(BaseModel):
    """What the page sends: a network (stored or edited), a world, a seed. Bounded at the door."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    genome: dict[str, Any]
    world: str = Field(min_length=1, max_length=200)
    seed: int = Field(0, ge=0, le=MAX_SEED)
    episode: int = Field(0, ge=0, le=10_000)
    steps: int | None = Field(None, ge=1, le=MAX_STEPS)
    episodes: int = Field(3, ge=1, le=20)  # lesion studies only
    db: int | None = Field(None, ge=0, le=10_000)  # the run whose stored worlds ``stage:K`` means
    run: int | None = Field(None, ge=0, le=MAX_SEED)


def checked_genome(data: dict[str, Any]) -> Genome:
    """A network document from a page, validated (and bounded, ``common.limits``) like a file."""
    return parse_genome(data, "network")


def task_for(genome: Genome, steps: int | None) -> TaskConfig:
    """The task ``ens3 evaluate`` runs a network in: by its input count, default constants."""
    kind = KINDS.get(genome.inputs)
    if kind is None:
        raise Ens3Error(f"network has {genome.inputs} inputs; 8 (obstacle) or 16 (phototaxis) "
                        "fit a task")
    return TaskConfig(kind=kind, steps=steps or TaskConfig().steps)


def check_cost(runs: int, steps: int, per_step: int, model: CostModel) -> None:
    """Refuse (one line) a request of ``runs`` episodes of ``steps`` steps through a network of
    ``per_step`` synapses and neurons whose estimated CPU time is over the model's budget."""
    robot = runs * steps
    synapse = robot * per_step
    cost = model.seconds(robot, synapse)
    if cost > model.budget_s:
        raise Ens3Error(
            f"too much work for one request: {runs:,} episode(s) × {steps:,} steps × "
            f"({per_step:,} synapses and neurons + {model.robot_step_weight:,.0f} for the robot)"
            f" synapse-steps ≈ {cost:,.1f} s of CPU > the {model.budget_s:g} s a request may take;"
            " use fewer "
            "steps or episodes (or the CLI: `ens3 evaluate`, `ens3 lesion`)")


def check_trace(genome: Genome, task: TaskConfig) -> None:
    """Refuse (one line) a trace too big to send."""
    cells = task.steps * (genome.inputs + len(genome.neurons))
    if cells > MAX_TRACE_CELLS:
        raise Ens3Error(f"trace too big: {task.steps} steps × {genome.inputs + len(genome.neurons)}"
                        f" values = {cells:,} > {MAX_TRACE_CELLS:,}; use fewer steps")


def _raw_cost(req: EpisodeRequest, model: CostModel) -> None:
    """The cost bound of one episode on the document's own counts, before the network is
    parsed: a 70,000-synapse request is refused without validating 70,000 synapses first."""
    synapses, neurons = req.genome.get("synapses"), req.genome.get("neurons")
    if isinstance(synapses, list) and isinstance(neurons, list):
        check_cost(1, req.steps or TaskConfig().steps, len(synapses) + len(neurons), model)


def lesion_runs(genome: Genome, episodes: int) -> int:
    """The episodes a lesion study runs: the intact network's and each variant's (a synapse
    removed; a self-loop also scaled twice), ``episodes`` each."""
    variants = 1 + sum(1 if s.source != s.target else 3 for s in genome.synapses)
    return variants * episodes


def check_episode(req: EpisodeRequest) -> None:
    """An episode request within the bounds (before it goes to a child process)."""
    _raw_cost(req, EPISODE_COST)
    genome = checked_genome(req.genome)
    task = task_for(genome, req.steps)
    check_cost(1, task.steps, len(genome.synapses) + len(genome.neurons), EPISODE_COST)
    check_trace(genome, task)


def check_lesion(req: EpisodeRequest) -> None:
    """A lesion study within the bounds (before it goes to a child process)."""
    raw = req.genome.get("synapses")
    count = len(raw) if isinstance(raw, list) else 0
    if count > MAX_LESIONS:  # counted before parsing: a huge list is refused unread
        raise Ens3Error(f"network has {count} synapses; a lesion study here takes "
                        f"at most {MAX_LESIONS} (`ens3 lesion` takes any)")
    genome = checked_genome(req.genome)
    check_cost(lesion_runs(genome, req.episodes), task_for(genome, req.steps).steps,
               len(genome.synapses) + len(genome.neurons), LESION_COST)


def think(req: EpisodeRequest, world: World) -> dict[str, Any]:
    """Run one episode with its trace; everything the page animates, as JSON."""
    check_episode(req)
    return run_episode(req, world)


def run_episode(req: EpisodeRequest, world: World) -> dict[str, Any]:
    """:func:`think` without the bounds (bench/episode_cost.py times it past them)."""
    genome = checked_genome(req.genome)
    task = task_for(genome, req.steps)
    robot = RobotConfig()
    seed = cli_episode_seed(req.seed, req.episode)
    result = evaluate_episode(genome, world, robot, task, seed, trace=True)
    assert result.trace is not None
    return {
        "fitness": result.fitness, "steps": result.steps, "bumped": result.bumped,
        "start": result.start, "task": task.kind, "episode_steps": task.steps,
        # the world as the episode saw it: a lamp drawn per episode stands where it stood
        "world": world_json(world.for_episode(seed)), "robot": robot_json(robot),
        "trace": trace_to_dict(result.trace),
        "fitness_so_far": fitness_so_far(result.trace, task),
    }


def fitness_so_far(trace: Trace, task: TaskConfig) -> list[float]:
    """The running sum of the episode's per-step fitness terms, step by step: the loop's own
    term function on the trace's outputs and inputs, summed in step order as the loop sums
    them (``cumsum`` adds sequentially), so the last value equals the episode's fitness."""
    term = step_fitness(task)
    terms = term(trace.outputs[:, 0], trace.outputs[:, 1], trace.inputs)
    return [float(v) for v in np.cumsum(terms)]


def stored_episode(record: dict[str, Any]) -> dict[str, Any]:
    """A trace of the ``traces`` table (see ``queries.stored_trace``), checked and ready to draw."""
    trace_from_dict(record["trace"])  # one line naming the field if the stored data is bad
    world = parse_world(record["world"], f"job {record['job_id']} world") if record["world"] \
        else None
    return {**record, "world": None if world is None else world_json(world),
            "robot": robot_json(RobotConfig())}


def lesion_table(req: EpisodeRequest, world: World) -> dict[str, Any]:
    """``ens3 lesion``: every synapse removed, every self-loop scaled, on the same seeds."""
    check_lesion(req)
    return run_lesions(req, world)


def run_lesions(req: EpisodeRequest, world: World) -> dict[str, Any]:
    """:func:`lesion_table` without the bounds (bench/episode_cost.py times it past them)."""
    genome = checked_genome(req.genome)
    task = task_for(genome, req.steps)
    setting = Setting(world, RobotConfig(), task, episode_seeds(req.seed, req.episodes))
    intact, rows = study(genome, setting)
    return {"intact": {"fitness": intact.fitness, "episodes": intact.episodes,
                       "bumped": intact.bumped},
            "episodes": req.episodes, "rows": [r.__dict__ for r in rows]}


def world_json(world: World) -> dict[str, Any]:
    return world.model_dump(mode="json", by_alias=True)


def robot_json(robot: RobotConfig) -> dict[str, Any]:
    """What the arena view draws: body, wheels, IR sensor places and rays, light reach."""
    return {"radius": robot.radius, "wheel_base": robot.wheel_base,
            "ir_layout": robot.ir_layout, "ir_rays": robot.ir_rays, "ir_range": robot.ir_range,
            "ir_max": robot.ir_max, "light_range": robot.light_range}
