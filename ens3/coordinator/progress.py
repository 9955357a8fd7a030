"""The live view of a run: a progress bar on a terminal, plain lines anywhere else."""

from __future__ import annotations

from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

from ens3.coordinator.evolution import GenerationReport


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
