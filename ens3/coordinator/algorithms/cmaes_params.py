"""CMA-ES's config model: its experiment table ``[cmaes]``, read by the registry with every
experiment file (light: the library itself loads only when the strategy runs)."""

from __future__ import annotations

from pydantic import ConfigDict, Field

from ens3.coordinator.algorithms.strategy import StrategyConfig


class CmaesParams(StrategyConfig):
    """``algorithm = "cmaes"``: CMA-ES (``cma``) over the weights of a fixed network: every
    input and every output feeds every output, self-loops included (8→2: 16 + 4 = 20 weights,
    biases 0 as in ENS³'s default)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    table = "cmaes"

    popsize: int = Field(12, ge=2, le=10_000, description="λ, candidates per generation")
    sigma0: float = Field(0.5, gt=0, le=100, description="initial step size")
    weight_limit: float = Field(10.0, gt=0, le=1e6, description="weights are clipped to ±this")
