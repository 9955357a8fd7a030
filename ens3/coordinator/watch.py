"""What a display (or a log, or a test) sees of the runs ``coordinate`` drives: hooks, called
from the runs' threads.

The shape is neat-python's ``BaseReporter``/``ReporterSet`` and EvoTorch's logger hooks: a
:class:`Watch` overrides the hooks it cares for (each does nothing by default), and
:class:`Watches` hands every hook on to several, so progress, announcements and anything added
later are watches side by side rather than branches of the run loop.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:  # a display imports this module at its top: it must stay light
    from ens3.coordinator.evolution import GenerationReport
    from ens3.coordinator.store.records import RunStore


class RunView(Protocol):
    """What a watch may read of a run being driven (a ``runner.Coordinator``)."""

    store: RunStore
    run_id: int
    key: str
    generation: int  # the generation being evaluated

    @property
    def label(self) -> str: ...


class Watch:
    """The hooks of the runs of one ``coordinate`` call; each does nothing unless overridden."""

    def run_started(self, run: RunView, where: str | None) -> None:
        """A run starts serving; ``where``: the zenoh endpoints it listens on (None inline)."""

    def generation(self, run: RunView, report: GenerationReport) -> None:
        """A generation of ``run`` is closed."""

    def tick(self, run: RunView) -> None:
        """A job of ``run`` changed (often: a watch throttles itself)."""

    def run_done(self, run: RunView) -> None:
        """``run`` finished."""

    def close(self) -> None:
        """The ``coordinate`` call is over (also when it is interrupted)."""


class Watches(Watch):
    """Several watches as one, each hook called on each in order (neat-python's ReporterSet)."""

    def __init__(self, watches: Sequence[Watch]):
        self.watches = list(watches)

    def run_started(self, run: RunView, where: str | None) -> None:
        for w in self.watches:
            w.run_started(run, where)

    def generation(self, run: RunView, report: GenerationReport) -> None:
        for w in self.watches:
            w.generation(run, report)

    def tick(self, run: RunView) -> None:
        for w in self.watches:
            w.tick(run)

    def run_done(self, run: RunView) -> None:
        for w in self.watches:
            w.run_done(run)

    def close(self) -> None:
        for w in self.watches:
            w.close()


class Announce(Watch):
    """A line saying where each zenoh run listens, handed to ``say``."""

    def __init__(self, say: Callable[[str], None]):
        self.say = say

    def run_started(self, run: RunView, where: str | None) -> None:
        if where is not None:
            self.say(f"coordinator: run {run.key} (id {run.run_id}) in "
                     f"{run.store.path}, listening on {where}")
