"""The coordinator: a run's ENS³ loop, its store and its dispatcher, glued — the one run path.

``coordinate(store, runs, transport)`` is the single entry point of ``ens3 run`` (inline, or
zenoh with local workers), ``ens3 coordinator`` and ``ens3 campaign`` (a campaign's runs, several
at a time on one session): for each run it sets it 'running', gives back stale leases, drives
the loop, tells the watches (progress, announcements), and leaves it 'finished' or, if
anything stops it early, 'interrupted'. Its parts: ``runs`` (a stored run: prepared, created,
resumed), ``pool`` (several runs at a time), ``watch`` (the hooks a display fills),
``dispatch.transport`` (inline or zenoh) and ``local`` (the worker's part run here).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from typing import Any

from ens3.common.errors import Ens3Error
from ens3.common.live import LiveParams
from ens3.common.messages import ControlReply, ControlRequest
from ens3.coordinator.dispatch.dispatcher import DispatchSettings
from ens3.coordinator.dispatch.protocol import Dispatcher
from ens3.coordinator.dispatch.transport import Link, Transport, open_transport
from ens3.coordinator.evolution import Evolution, GenerationReport, transfer_jobs
from ens3.coordinator.local import LOCAL_WORK
from ens3.coordinator.pool import RunPool
from ens3.coordinator.progress import RunWatch
from ens3.coordinator.runs import Prepared, RunRef, mark_interrupted
from ens3.coordinator.steering import apply_changes
from ens3.coordinator.store.records import RunStore
from ens3.coordinator.watch import Announce, Watch, Watches


class Coordinator:
    """Runs one stored run to its end, its jobs evaluated through ``link`` (an opened
    transport: a zenoh session, or inline in this process)."""

    def __init__(
        self,
        store: RunStore,
        run_id: int,
        link: Link,
        settings: DispatchSettings = DispatchSettings(),
        on_generation: Callable[[GenerationReport], None] | None = None,
        on_tick: Callable[[Coordinator], None] | None = None,
    ):
        self.store, self.run_id = store, run_id
        rec = store.run(run_id).experiment
        self.prepared = Prepared.from_record(rec)
        self.key: str = rec["key"]
        self.generation = 0
        self.started = time.monotonic()
        self.evals_at_start = 0
        tick = (lambda: on_tick(self)) if on_tick else None
        self.dispatcher: Dispatcher = link.dispatcher(self, settings, tick)
        self.on_generation = on_generation

    @property
    def label(self) -> str:
        """How a display names the run: its campaign cell (ARM/sSEED), else its key."""
        tag = self.store.run(self.run_id).experiment.get("campaign")
        return f"{tag['arm']}/s{tag['seed']}" if tag else self.key

    def params(self) -> LiveParams:
        return LiveParams.from_dict(self.store.run(self.run_id).params)

    def run(self, linger_s: float = 0.0) -> None:
        """Evolve until done; the run is 'interrupted' if anything stops us early. Then serve
        open transfer jobs (robot tests: outside selection) for up to ``linger_s`` seconds."""
        exp = self.prepared.experiment
        evolution = Evolution(self.store, self.dispatcher, self.run_id, exp,
                              self.prepared.stage_worlds, self.params, self.prepared.module,
                              self._generation_done, self._clear_stage_request)
        self.store.set_run_status(self.run_id, "running")
        self.store.release_run(self.run_id)
        try:
            try:
                evolution.run()
            except BaseException:
                mark_interrupted(self.store, self.run_id)
                raise
            self.linger(linger_s)  # the run is finished: stopping now leaves it so
        finally:
            self.dispatcher.close()

    def linger(self, seconds: float) -> None:
        """Serve until no transfer job is pending or leased, or ``seconds`` have passed."""
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0 and self._open_transfers():
            self.dispatcher.serve(min(left, 0.5))

    def _open_transfers(self) -> int:
        counts = self.store.job_counts(self.run_id, None, "transfer")
        return counts["pending"] + counts["leased"]

    def _generation_done(self, report: GenerationReport) -> None:
        self.generation = report.generation + 1
        if self.on_generation:
            self.on_generation(report)

    def _clear_stage_request(self) -> None:
        params = self.store.run(self.run_id).params
        self.store.set_params(self.run_id, {**params, "stage": None}, [], self.generation)

    def control(self, request: ControlRequest) -> ControlReply:
        if request.transfer is not None:
            return self.transfer(request.transfer.number, request.transfer.episodes)
        if not request.changes:
            return ControlReply(ok=False, error="nothing to change")
        return self.change(request.changes)

    def transfer(self, number: int, episodes: int) -> ControlReply:
        """Queue robot episodes for individual ``number`` (a transfer test)."""
        ind = self.store.individual(self.run_id, number)
        if ind is None:
            return ControlReply(ok=False, error=f"run {self.key} has no individual {number}")
        g = self._current_generation()
        last = self.store.last_generation(self.run_id)
        stage = last.stage if last else 0
        exp = self.prepared.experiment
        jobs = transfer_jobs(self.run_id, exp, ind, self.prepared.worlds[stage],
                             exp.stages[stage].task_for(self.params().task), episodes, g)
        return ControlReply(ok=True, generation=g, jobs=self.store.create_jobs(jobs))

    def change(self, changes: dict[str, str]) -> ControlReply:
        """Validate all changes, then apply them together from the next generation on."""
        run = self.store.run(self.run_id)
        try:
            new, applied = apply_changes(run.params, changes, len(self.prepared.worlds))
        except Ens3Error as exc:
            return ControlReply(ok=False, error=str(exc))
        effective = self._current_generation() + 1
        self.store.set_params(self.run_id, new, applied, effective)
        return ControlReply(ok=True, generation=effective,
                            applied={k: v for k, _, v in applied})

    def _current_generation(self) -> int:
        last = self.store.last_generation(self.run_id)
        return last.index if last else 0

    def status(self) -> dict[str, Any]:
        last = self.store.last_generation(self.run_id)
        g = last.index if last else 0
        done = self.store.generation(self.run_id, g - 1) if g else None
        counts = self.store.job_counts(self.run_id, g)
        run = self.store.run(self.run_id)
        stage = last.stage if last else 0
        return {
            "run": self.key, "run_id": self.run_id, "name": run.name, "status": run.status,
            "db": str(self.store.path), "generation": g,
            "stage": stage, "world": last.world if last else None,
            # the weights the stage sets over params' task
            "stage_task": self.prepared.experiment.stages[stage].task or {},
            "workers": dict(sorted(self.dispatcher.workers.items())), "jobs": counts,
            "best": (done.stats or {}).get("best") if done else None,
            "last_generation": done.stats if done else None,
            "params": run.params, "counters": dict(self.dispatcher.counters),
        }



def coordinate(store: RunStore, runs: int | Sequence[RunRef], transport: Transport | Link, *,
               concurrent: int = 1, watch: Watch | Sequence[Watch] | None = None,
               linger_s: float = 0.0, announce: Callable[[str], None] | None = None,
               settings: DispatchSettings = DispatchSettings(), stop_s: float = 10.0) -> None:
    """Drive ``runs`` of ``store`` (one run id, or a sequence) to their end, ``concurrent`` at
    a time, through one transport: a :class:`Transport` is opened here (and closed at the
    end), a :class:`Link` is one the caller opened. One run or a campaign's many: the same path.

    Each run is 'running' while it goes on and ends 'finished', or 'interrupted'
    (:func:`mark_interrupted`) if anything stops it first: Ctrl-C (or SIGTERM turned into
    KeyboardInterrupt) stops every run — concurrent ones at their next tick, waited for up to
    ``stop_s`` — and propagates; the first run that fails stops the others and its error
    propagates. ``watch``: one watch or several (default: the one-run progress view) see
    generations, job ticks and finished runs; ``announce`` gets a line saying where each zenoh
    run listens (an ``Announce`` watch); ``linger_s``: after its last generation a run serves
    open transfer jobs that long."""
    refs: list[RunRef] = [runs] if isinstance(runs, int) else list(runs)
    watches = Watches(list(watch) if isinstance(watch, Sequence)
                      else [watch or RunWatch(store, refs)])
    if announce is not None:
        watches.watches.append(Announce(announce))
    pool: RunPool | None = None
    try:
        with ExitStack() as stack:
            stack.callback(watches.close)
            link = (open_transport(stack, transport, LOCAL_WORK)
                    if isinstance(transport, Transport) else transport)

            def drive(run_id: int, check: Callable[[], None]) -> None:
                serve(store, run_id, link, watches, check, linger_s, settings)

            pool = RunPool(refs, concurrent, drive)
            pool.run(stop_s)
    except BaseException:
        started = pool.started if pool is not None else []
        for run_id in {*started, *(r for r in refs if isinstance(r, int))}:
            mark_interrupted(store, run_id)
        raise


def serve(store: RunStore, run_id: int, link: Link, watch: Watch, check: Callable[[], None],
          linger_s: float = 0.0, settings: DispatchSettings = DispatchSettings()) -> None:
    """One run to its end on ``link``, its hooks told to ``watch``; ``check()`` at every job
    tick raises to stop it."""
    def tick(coord: Coordinator) -> None:
        check()
        watch.tick(coord)

    coord = Coordinator(store, run_id, link, settings,
                        on_generation=lambda r: watch.generation(coord, r), on_tick=tick)
    watch.run_started(coord, link.where)
    coord.run(linger_s)
    watch.run_done(coord)
