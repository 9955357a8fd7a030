"""The live view of a run: a progress bar on a terminal, plain lines anywhere else."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

from ens3.coordinator.evolution import GenerationReport
from ens3.coordinator.runs import RunRef
from ens3.coordinator.store.records import RunStore
from ens3.coordinator.watch import RunView, Watch


class RunProgress:
    """Per generation one line (best, mean, size of the best, evaluations/s); a bar while it runs."""

    def __init__(self, total_generations: int, console: Console | None = None):
        self.console = console or Console(stderr=False)
        self.total = total_generations
        self.live = self.console.is_terminal
        self._bar: Progress | None = None
        self._task: Any = None
        if self.live:
            self._bar = Progress(
                TextColumn("[bold]gen {task.fields[gen]}/{task.fields[total_gens]}"),
                BarColumn(), MofNCompleteColumn(), TextColumn("jobs"),
                TextColumn("{task.fields[extra]}"), console=self.console, transient=True)
            self._task = self._bar.add_task("gen", total=1, gen=0,
                                            total_gens=total_generations, extra="")
            self._bar.start()

    def jobs(self, generation: int, done: int, total: int) -> None:
        """Jobs of the current generation, done / total (throttled by the caller's tick)."""
        if self._bar is not None:
            self._bar.update(self._task, completed=done, total=max(total, 1), gen=generation)

    def generation(self, r: GenerationReport, evaluations: int) -> None:
        s = r.stats
        rate = evaluations / r.elapsed_s if r.elapsed_s > 0 else 0.0
        line = (f"gen {r.generation:>4}  stage {r.stage}  n={s['size']:<3} "
                f"best {s['best']:9.2f}  mean {s['mean']:9.2f}  "
                f"best net {s['best_hidden']}h/{s['best_synapses']}s  {rate:7.0f} eval/s")
        self.console.print(line, highlight=False, soft_wrap=True)
        if self._bar is not None:
            self._bar.update(self._task, extra=f"best {s['best']:.1f}")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None


class RunWatch(Watch):
    """The progress view of one run (``RunProgress``: a bar on a terminal, lines elsewhere)."""

    def __init__(self, store: RunStore, runs: Sequence[RunRef], every_s: float = 0.25):
        first = next((r for r in runs if isinstance(r, int)), None)
        total = int(store.run(first).params["generations"]) if first is not None else 0
        self.progress, self.every_s, self._last = RunProgress(total), every_s, 0.0

    def generation(self, run: RunView, report: GenerationReport) -> None:
        """The per-generation report, with the evaluations it took."""
        done = run.store.job_counts(run.run_id, report.generation, "selection")["done"]
        self.progress.generation(report, done)

    def tick(self, run: RunView) -> None:
        """The job counter, refreshed at most every ``every_s`` (a count per tick)."""
        now = time.monotonic()
        if now - self._last < self.every_s:
            return
        self._last = now
        counts = run.store.job_counts(run.run_id, run.generation, "selection")
        self.progress.jobs(run.generation, counts["done"] + counts["quarantined"],
                           sum(counts.values()))

    def close(self) -> None:
        self.progress.close()
