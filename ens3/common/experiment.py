"""Experiment files (TOML): what to evolve, where, and with which ENS³ parameters.

Every field is documented in ``docs/experiment.md``; every error names the field.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ens3.common import limits as L
from ens3.common.errors import describe, parse_toml, read_text, validated
from ens3.common.params import SelectionParams, VariationParams
from ens3.common.robot import RobotConfig
from ens3.common.suite import MAX_SUITE_EPISODES, MAX_SUITE_WORLDS, Criterion
from ens3.common.task import TaskConfig

ModuleMode = Literal["restricted", "semi-restricted", "free"]
Algorithm = Literal["ens3", "neat", "cmaes"]
WEIGHTS = ("k1", "k2", "k3", "k4", "k5", "k6", "k7", "k8")  # what a stage's task may set


class Stage(BaseModel):
    """One stage of incremental evolution: a world, or several that the episodes of every
    evaluation take in turn, and when to move on to the next stage."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    world: str | None = Field(None, description="built-in world name or path to a world TOML file")
    worlds: list[str] | None = Field(
        None, min_length=1, max_length=L.MAX_EPISODES,
        description="instead of world: several; episode k of every evaluation runs in worlds[k mod n]")
    until_generation: int | None = Field(None, ge=1, le=L.MAX_GENERATIONS, description="leave at this generation")
    until_fitness: float | None = Field(None, description="leave when the best fitness passes")
    task: dict[str, float] | None = Field(
        None, max_length=len(WEIGHTS),
        description="fitness weights of this stage: each one named replaces [task]'s")

    @model_validator(mode="after")
    def _one_of(self) -> Stage:
        if (self.world is None) == (self.worlds is None):
            raise ValueError("a stage names world or worlds (a list), exactly one of them")
        return self

    @field_validator("task")
    @classmethod
    def _weights(cls, task: dict[str, float] | None) -> dict[str, float] | None:
        for key in task or {}:
            if key not in WEIGHTS:
                raise ValueError(f"{key} is not a weight a stage may set (k1 … k8)")
        try:  # the weights' bounds are TaskConfig's, written once there
            TaskConfig.model_validate(task or {})
        except ValidationError as exc:
            raise ValueError(describe(exc)) from None
        return task

    def task_for(self, task: TaskConfig) -> TaskConfig:
        """The task this stage's episodes are scored by: the run's, with the stage's weights.

        Only weights: steps, episodes and the network cost stay the run's, so a stage changes
        what an episode pays for, not how many jobs a generation has or how they are summed.
        """
        return task.model_copy(update=self.task) if self.task else task

    @property
    def world_names(self) -> list[str]:
        """The stage's worlds as the file names them, in episode order."""
        return [self.world] if self.world is not None else list(self.worlds or [])


class ModuleSeed(BaseModel):
    """Module expansion: start from copies of an evolved module instead of empty networks."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    network: str = Field(description="path to an ens3.network/1 file (relative to the experiment)")
    mode: ModuleMode = "semi-restricted"


class RobotTests(BaseModel):
    """Transfer tests: evaluate champions on a real robot (issue: robot bridge)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    evaluate_best_every: int = Field(0, ge=0, le=L.MAX_GENERATIONS, description="every G generations; 0 = never")
    episodes: int = Field(1, ge=1, le=L.MAX_EPISODES)
    steps: int | None = Field(None, ge=1, le=L.MAX_STEPS, description="default: the task's steps")
    in_selection: bool = Field(False, description="let robot fitness enter selection")


class NeatParams(BaseModel):
    """``algorithm = "neat"``: neat-python with ens3's network semantics (docs/campaigns.md).

    The rest of neat-python's configuration is fixed in
    ``ens3/coordinator/algorithms/neat_strategy.py`` and summarised in docs/campaigns.md
    ("Algorithms as strategies"); these are the knobs a comparison varies.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    pop_size: int = Field(30, ge=2, le=10_000, description="NEAT's fixed population size")
    conn_add_prob: float = Field(0.3, ge=0, le=1)
    node_add_prob: float = Field(0.1, ge=0, le=1)
    compatibility_threshold: float = Field(3.0, gt=0, le=1e6)
    elitism: int = Field(1, ge=0, le=10_000, description="best of each species kept unchanged")


class CmaesParams(BaseModel):
    """``algorithm = "cmaes"``: CMA-ES (``cma``) over the weights of a fixed network: every
    input and every output feeds every output, self-loops included (8→2: 16 + 4 = 20 weights,
    biases 0 as in ENS³'s default)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    popsize: int = Field(12, ge=2, le=10_000, description="λ, candidates per generation")
    sigma0: float = Field(0.5, gt=0, le=100, description="initial step size")
    weight_limit: float = Field(10.0, gt=0, le=1e6, description="weights are clipped to ±this")


class ChampionSelection(BaseModel):
    """``[champion]``: when the run ends, score the ``top`` members of each of the last
    ``last_generations`` generations on validation ``worlds`` (``episodes`` each, through the
    workers) and store the best as the run's champion (ens3/coordinator/champion.py,
    docs/experiment.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    worlds: list[str] = Field(min_length=1, max_length=MAX_SUITE_WORLDS,
                              description="validation worlds: built-in names or TOML paths")
    episodes: int = Field(10, ge=1, le=MAX_SUITE_EPISODES, description="per world and candidate")
    last_generations: int = Field(10, ge=1, le=L.MAX_GENERATIONS)
    top: int = Field(3, ge=1, le=L.MAX_POPULATION, description="candidates per generation")
    steps: int | None = Field(None, ge=1, le=L.MAX_STEPS, description="default: the task's steps")
    criterion: Criterion | None = Field(
        None, description="success in an episode; default: survive (obstacle), reach_and_stay "
        "with the episode's end as deadline (phototaxis)")
    score: Literal["pooled", "worst_world"] = Field(
        "pooled", description="rank by all successes, or by the worst world's first")


class Experiment(BaseModel):
    """An experiment file, validated."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    name: str = Field(min_length=1)
    seed: int = Field(1, ge=0, le=L.MAX_ID)
    generations: int = Field(100, ge=1, le=L.MAX_GENERATIONS)
    outputs: int = Field(2, ge=1, le=L.MAX_OUTPUTS, description="output neurons (2 wheels; more for expansion)")
    task: TaskConfig = TaskConfig()
    variation: VariationParams = VariationParams()
    selection: SelectionParams = SelectionParams()
    robot: RobotConfig = RobotConfig()
    stages: list[Stage] = Field(min_length=1, max_length=1000)
    module: ModuleSeed | None = None
    robot_tests: RobotTests = RobotTests()
    algorithm: Algorithm = Field("ens3", description="ens3 (default), neat or cmaes")
    neat: NeatParams = NeatParams()
    cmaes: CmaesParams = CmaesParams()
    champion: ChampionSelection | None = None
    sealed: list[str] = Field(default_factory=list, max_length=1000,
                              description="sealed suite files (relative to the experiment) whose "
                              "worlds no stage or validation world may use; suites/ beside "
                              "the experiment is searched too (docs/suites.md)")

    @model_validator(mode="after")
    def _stages(self) -> Experiment:
        for i, s in enumerate(self.stages[:-1]):
            if s.until_generation is None and s.until_fitness is None:
                raise ValueError(f"stages.{i}: needs until_generation or until_fitness")
        if self.module is not None and self.algorithm != "ens3":
            raise ValueError(f"module: module expansion is ENS³'s; algorithm is {self.algorithm}")
        return self


def parse_experiment(data: dict[str, Any], origin: str = "experiment") -> Experiment:
    return validated(Experiment, data, origin)


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment TOML file."""
    p = Path(path)
    return parse_experiment(parse_toml(read_text(p), str(p)), str(p))
