"""ens3: distributed ENS³ evolution of recurrent neuro-controllers for Khepera robots.

From Python (docs/python.md)::

    import ens3
    net = ens3.load_network("experiments/braitenberg.json")
    print(ens3.evaluate(net, "challenging", episodes=3, seed=1).mean_fitness)

Functions: ``load_network``, ``save_network``, ``load_world``, ``worlds``, ``evaluate``
(→ ``Evaluation``), ``evaluate_many`` (a population at once → ``list[Evaluation]``),
``replay`` (→ ``EpisodeResult`` with its ``Trace``), ``open_db`` (→ ``RunDB``),
``run_experiment`` and ``resume_run`` (→ ``RunResult``), ``load_experiment``.
Models they take: ``Genome``, ``World``, ``TaskConfig``, ``RobotConfig``, ``Experiment``;
errors in what you give them: ``Ens3Error``. ``help(ens3.evaluate)`` and the like say more.
The simulator as Gymnasium environments is ``ens3.gym`` (``pip install 'ens3[gym]'``).

The names are imported on first use, so ``import ens3`` costs nothing (every worker process
pays it). One package, one real tree (docs/design.md, "Layout"): ``common``, ``coordinator``,
``worker``, ``deployment``, ``analysis``, ``workbench``, ``cli`` and ``migrations``.
"""

import typing

from ens3.common.version import __version__

if typing.TYPE_CHECKING:
    from ens3.api import (
        Evaluation,
        RunDB,
        RunResult,
        evaluate,
        evaluate_many,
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
    from ens3.common.experiment import Experiment as Experiment
    from ens3.common.network import Genome as Genome
    from ens3.common.robot import RobotConfig as RobotConfig
    from ens3.common.task import TaskConfig as TaskConfig
    from ens3.common.world import World as World
    from ens3.worker.episode import EpisodeResult
    from ens3.worker.trace import Trace

_WHERE = {  # where each public name lives
    **{name: "ens3.api" for name in (
        "Evaluation", "RunDB", "RunResult", "evaluate", "evaluate_many", "load_experiment",
        "load_network", "load_world", "open_db", "replay", "resume_run", "run_experiment",
        "save_network", "worlds")},
    "Ens3Error": "ens3.common.errors",
    "Experiment": "ens3.common.experiment",
    "Genome": "ens3.common.network",
    "RobotConfig": "ens3.common.robot",
    "TaskConfig": "ens3.common.task",
    "World": "ens3.common.world",
    "EpisodeResult": "ens3.worker.episode",
    "Trace": "ens3.worker.trace",
}

# What ``from ens3 import *`` gives and ``help(ens3)`` documents: the functions and what they
# return. The pydantic models (_MODELS) are ``ens3.X`` too and in ``dir(ens3)``, but left out
# here: help() would print some 500 lines of pydantic's own API for each of them.
_MODELS = ("Experiment", "Genome", "RobotConfig", "TaskConfig", "World")
__all__ = [
    "Ens3Error", "EpisodeResult", "Evaluation", "RunDB", "RunResult", "Trace", "__version__",
    "evaluate", "evaluate_many", "load_experiment", "load_network", "load_world", "open_db",
    "replay", "resume_run", "run_experiment", "save_network", "worlds",
]


def __getattr__(name: str) -> object:
    """The public names, imported when first asked for (PEP 562)."""
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'ens3' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once is enough
    return value


def __dir__() -> list[str]:
    """The public names (and the module's own dunders), not what the module imports."""
    return sorted({*__all__, *_MODELS,
                   *(k for k in globals() if k.startswith("__") and k.endswith("__"))})


del typing
