"""The one dispatcher protocol: what the loop and the coordinator need of a dispatcher, filled
by the zenoh dispatcher (``dispatcher.ZenohDispatcher``) and the inline one
(``inline.InlineDispatcher``) alike (docs/design.md §5)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import Protocol

from ens3.common.messages import JobSpec, Result


class Dispatcher(Protocol):
    """Gets a run's jobs evaluated."""

    workers: dict[str, str]  # alive worker id -> kind
    counters: Counter[str]

    def wait(self, run_id: int, generation: int) -> None:
        """Return once every selection job of the generation is done or quarantined."""
        ...

    def serve(self, seconds: float) -> None:
        """Serve whatever comes (transfer jobs after the last generation) for ``seconds``."""
        ...

    def close(self) -> None: ...


class Evaluator(Protocol):
    """Job specs in, results out, in order (``ens3.worker.job.run_jobs``). Dispatch never
    imports the worker (docs/design.md §1): the orchestration hands an evaluator in."""

    def __call__(self, jobs: Sequence[tuple[int, JobSpec]]) -> list[Result]: ...
