"""A real run database for the analysis tests: tests/integration/tiny.toml, evaluated inline.

The real ENS³ loop, the real simulator and the real SQLite store (about a second): 4
generations, a stage change at generation 2, and one live parameter change taking effect at
generation 2, made the way ``ens3 set`` makes it (``steering.apply_changes`` then
``Store.set_params``) while the run goes on.
"""

from __future__ import annotations

from pathlib import Path

from ens3.common.live import LiveParams
from ens3.coordinator.dispatch.inline import InlineDispatcher
from ens3.coordinator.evolution import Evolution, GenerationReport
from ens3.coordinator.runs import create_run, prepare
from ens3.coordinator.steering import apply_changes
from ens3.coordinator.store.sqlite import Store
from ens3.worker.job import run_jobs

TINY = Path(__file__).resolve().parents[1] / "integration" / "tiny.toml"
CHANGE = ("selection.gamma", "2.0")  # set while generation 1 runs: effective from 2


def build_run_db(path: Path) -> Path:
    """Run tiny.toml into the SQLite file at ``path``; the path."""
    prepared = prepare(TINY)
    with Store.open(path) as store:
        run_id = create_run(store, prepared, None)

        def params() -> LiveParams:
            return LiveParams.from_dict(store.run(run_id).params)

        def steer(report: GenerationReport) -> None:
            if report.generation == 0:
                new, changes = apply_changes(store.run(run_id).params, dict([CHANGE]),
                                             len(prepared.experiment.stages))
                store.set_params(run_id, new, changes, report.generation + 2)

        Evolution(store, InlineDispatcher(store, run_id, run_jobs), run_id, prepared.experiment,
                  prepared.stage_worlds, params, prepared.module, steer).run()
    return path
