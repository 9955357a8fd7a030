"""The ENS³ parameters a user sets in an experiment file and may change live with ``ens3 set``."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ens3.common import limits as L

Bounded = Annotated[float, Field(ge=-L.MAX_PARAM, le=L.MAX_PARAM)]
Interval = tuple[Bounded, Bounded]


class VariationParams(BaseModel):
    """V = V_s · V_p. Structural probabilities are per neuron / per synapse (per candidate)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    insert_neuron: float = Field(0.02, ge=0, le=1, description="per non-input neuron")
    delete_neuron: float = Field(0.02, ge=0, le=1, description="per hidden neuron")
    insert_synapse: float = Field(0.05, ge=0, le=1, description="per absent, allowed synapse")
    delete_synapse: float = Field(0.05, ge=0, le=1, description="per synapse")
    weight_change: float = Field(0.3, ge=0, le=1, description="per weight")
    weight_step: Interval = Field((-0.5, 0.5), description="perturbation interval")
    initial_weight: Interval = Field((-1.0, 1.0), description="weight of a new synapse")
    # the paper's V_p perturbs "the values of weight and bias terms" (section 2); an experiment
    # that wants the zero biases of its obstacle-avoidance run sets 0 (obstacle_avoidance.toml)
    bias_change: float = Field(0.1, ge=0, le=1, description="per bias; 0 keeps biases at 0")
    bias_step: Interval = Field((-0.5, 0.5), description="bias perturbation interval")
    weight_limit: float = Field(10.0, gt=0, le=L.MAX_PARAM, description="|w| is clipped to this")
    max_hidden: int = Field(10, ge=0, le=L.MAX_HIDDEN, description="cap on hidden neurons")
    max_synapses: int = Field(300, ge=0, le=L.MAX_SYNAPSES, description="cap on synapses")

    @model_validator(mode="after")
    def _intervals(self) -> VariationParams:
        for name in ("weight_step", "initial_weight", "bias_step"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name}: lower bound {lo} exceeds upper bound {hi}")
        return self


class SelectionParams(BaseModel):
    """Poisson-ranking selection with a variable population size (docs/design.md §4)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    size: int = Field(30, ge=1, le=L.MAX_POPULATION, description="target population size n")
    min_size: int = Field(10, ge=1, le=L.MAX_POPULATION)
    max_size: int = Field(60, ge=1, le=L.MAX_POPULATION)
    gamma: float = Field(1.0, gt=0, le=L.MAX_PARAM, description="selection pressure γ")
    elites: int = Field(1, ge=0, le=L.MAX_POPULATION, description="best individuals kept unchanged")

    @model_validator(mode="after")
    def _bounds(self) -> SelectionParams:
        if not self.min_size <= self.size <= self.max_size:
            raise ValueError(
                f"size: need min_size ≤ size ≤ max_size, got {self.min_size}, "
                f"{self.size}, {self.max_size}"
            )
        if self.elites >= self.size:
            raise ValueError(f"elites: {self.elites} must be below size {self.size}")
        return self
