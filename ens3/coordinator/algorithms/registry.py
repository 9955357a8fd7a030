"""The strategies by name (an experiment's ``algorithm``): the only module that knows all three.

It imports the implementations, and they import only the seam (``strategy``), never this module,
so adding a strategy is one file and one line here. The peers' libraries (neat-python, cma) load
only when their strategy is asked for.
"""

from __future__ import annotations

from typing import Any

from ens3.common.experiment import Experiment
from ens3.common.network import Genome
from ens3.coordinator.algorithms.strategy import Strategy


def make_strategy(exp: Experiment, module: Genome | None) -> Strategy[Any]:
    """The experiment's ``algorithm``; the peers' libraries load only when they are used."""
    if exp.algorithm == "neat":
        from ens3.coordinator.algorithms.neat_strategy import NeatStrategy

        return NeatStrategy(exp)
    if exp.algorithm == "cmaes":
        from ens3.coordinator.algorithms.cmaes_strategy import CmaesStrategy

        return CmaesStrategy(exp)
    from ens3.coordinator.algorithms.ens3_strategy import Ens3Strategy

    return Ens3Strategy(exp, module)
