"""ens3: distributed ENS³ evolution of recurrent neuro-controllers for Khepera robots.

From Python (docs/python.md)::

    import ens3
    net = ens3.load_network("experiments/braitenberg.json")
    print(ens3.evaluate(net, "challenging", episodes=3, seed=1).mean_fitness)

The names below are the public API (``ens3/api.py`` and the models it takes and returns);
they are imported on first use, so ``import ens3`` costs nothing (every worker process pays
it). The simulator as Gymnasium environments is ``ens3.gym``.

One package, one real tree (docs/design.md, "Layout"): ``common`` (the pure ground floor:
genomes and eq. (1), configs, wire messages, seeds), ``coordinator`` (``algorithms``, ``store``,
``dispatch`` and the run loop above them), ``worker`` (episodes, fitness, the simulator and the
Khepera bridge), ``deployment`` (zenoh sessions, certificates, access control), ``analysis``,
``workbench``, ``cli`` and ``migrations``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ens3.common.version import __version__

if TYPE_CHECKING:
    from ens3.api import (
        Evaluation,
        RunDB,
        RunResult,
        evaluate,
        load_experiment,
        load_network,
        load_world,
        open_db,
        replay,
        resume_run,
        run_experiment,
        save_network,
        worlds,
    )
    from ens3.common.errors import Ens3Error
    from ens3.common.experiment import Experiment
    from ens3.common.network import Genome
    from ens3.common.robot import RobotConfig
    from ens3.common.task import TaskConfig
    from ens3.common.world import World
    from ens3.worker.episode import EpisodeResult
    from ens3.worker.trace import Trace

_WHERE = {
    **{name: "ens3.api" for name in (
        "Evaluation", "RunDB", "RunResult", "evaluate", "load_experiment", "load_network",
        "load_world", "open_db", "replay", "resume_run", "run_experiment", "save_network",
        "worlds")},
    "Ens3Error": "ens3.common.errors",
    "Experiment": "ens3.common.experiment",
    "Genome": "ens3.common.network",
    "RobotConfig": "ens3.common.robot",
    "TaskConfig": "ens3.common.task",
    "World": "ens3.common.world",
    "EpisodeResult": "ens3.worker.episode",
    "Trace": "ens3.worker.trace",
}

__all__ = [
    "Ens3Error", "EpisodeResult", "Evaluation", "Experiment", "Genome", "RobotConfig", "RunDB",
    "RunResult", "TaskConfig", "Trace", "World", "__version__", "evaluate", "load_experiment",
    "load_network", "load_world", "open_db", "replay", "resume_run", "run_experiment",
    "save_network", "worlds",
]


def __getattr__(name: str) -> Any:
    """The public names, imported when first asked for (PEP 562)."""
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'ens3' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once is enough
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_WHERE})
