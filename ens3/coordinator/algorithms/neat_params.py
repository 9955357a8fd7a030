"""NEAT's config model: its experiment table ``[neat]``, read by the registry with every
experiment file (light: the library itself loads only when the strategy runs)."""

from __future__ import annotations

from pydantic import ConfigDict, Field

from ens3.coordinator.algorithms.strategy import StrategyConfig


class NeatParams(StrategyConfig):
    """``algorithm = "neat"``: neat-python with ens3's network semantics (docs/campaigns.md).

    The rest of neat-python's configuration is fixed in ``ens3/coordinator/algorithms/neat_strategy.py`` and
    summarised in docs/campaigns.md ("Algorithms as strategies"); these are the knobs a comparison varies.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)
    table = "neat"

    pop_size: int = Field(30, ge=2, le=10_000, description="NEAT's fixed population size")
    conn_add_prob: float = Field(0.3, ge=0, le=1)
    node_add_prob: float = Field(0.1, ge=0, le=1)
    compatibility_threshold: float = Field(3.0, gt=0, le=1e6)
    elitism: int = Field(1, ge=0, le=10_000, description="best of each species kept unchanged")
