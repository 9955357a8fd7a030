"""The strategies by name (an experiment's ``algorithm``): the one module that knows them all.

Each strategy is one entry of :data:`STRATEGIES`: its name, its config model (the experiment
table of its name, a :class:`StrategyConfig` beside its code; None if it reads only the common
fields), and how to build it. The implementations import only the seam (``strategy``), never
this module, so adding a strategy is its files and one entry here. Building imports the
implementation, so the peers' libraries (neat-python, cma) load only when their strategy runs;
the config models are light and are read with every experiment file.

Experiment files are read here (:func:`load_experiment`, :func:`parse_experiment`), with the
model :func:`experiment_model` derives from ``common.experiment.Experiment``: ``algorithm`` one
of the registered names, and each strategy's table its model — so a bad name or a bad table is
the same one line pydantic gives for any other field, and ``common`` knows no strategy.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, create_model

from ens3.common import experiment as common
from ens3.common.experiment import Experiment
from ens3.common.network import Genome
from ens3.coordinator.algorithms.cmaes_params import CmaesParams
from ens3.coordinator.algorithms.neat_params import NeatParams
from ens3.coordinator.algorithms.strategy import Strategy, StrategyConfig

Build = Callable[[Experiment, Genome | None], Strategy[Any]]


@dataclass(frozen=True)
class Registered:
    """One strategy: its ``name``, its ``config`` model (None: no table of its own), and
    ``build(experiment, module)``."""

    name: str
    config: type[StrategyConfig] | None
    build: Build


def _ens3(exp: Experiment, module: Genome | None) -> Strategy[Any]:
    from ens3.coordinator.algorithms.ens3_strategy import Ens3Strategy

    return Ens3Strategy(exp, module)


def _neat(exp: Experiment, module: Genome | None) -> Strategy[Any]:
    from ens3.coordinator.algorithms.neat_strategy import NeatStrategy

    return NeatStrategy(exp)


def _cmaes(exp: Experiment, module: Genome | None) -> Strategy[Any]:
    from ens3.coordinator.algorithms.cmaes_strategy import CmaesStrategy

    return CmaesStrategy(exp)


STRATEGIES: dict[str, Registered] = {r.name: r for r in (
    Registered("ens3", None, _ens3),  # the default, first
    Registered("neat", NeatParams, _neat),
    Registered("cmaes", CmaesParams, _cmaes),
)}


def make_strategy(exp: Experiment, module: Genome | None) -> Strategy[Any]:
    """The experiment's ``algorithm``, built."""
    return STRATEGIES[exp.algorithm].build(exp, module)


@functools.cache
def experiment_model() -> type[Experiment]:
    """``Experiment`` with ``algorithm`` one of the registered names and every strategy's
    table (``[neat]``, ``[cmaes]``) under its name, with its defaults."""
    names = tuple(STRATEGIES)
    described = ", ".join(names[1:-1])
    choice = (f"{names[0]} (default), {described + ' or ' if described else ''}{names[-1]}"
              if len(names) > 1 else names[0])
    tables: dict[str, Any] = {r.name: (r.config, r.config()) for r in STRATEGIES.values()
                              if r.config is not None}
    one_of: Any = Literal[names]
    return create_model("Experiment", __base__=Experiment, __module__=Experiment.__module__,
                        algorithm=(one_of, Field(names[0], description=choice)),
                        **tables)


def parse_experiment(data: dict[str, Any], origin: str = "experiment") -> Experiment:
    """An experiment as a dict (a stored record, a campaign's arm), read with the strategies."""
    return common.parse_experiment(data, origin, experiment_model())


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment TOML file, the strategies' tables with it."""
    return common.load_experiment(path, experiment_model())
