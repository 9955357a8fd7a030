"""The coordinator: a run's ENS³ loop, its store and its dispatcher, glued — the one run path.

``coordinate(store, runs, transport)`` is the single entry point of ``ens3 run`` (inline, or
zenoh with local workers), ``ens3 coordinator`` and ``ens3 campaign`` (a campaign's runs, several
at a time on one session): for each run it sets it 'running', gives back stale leases, drives
the loop, shows progress, and leaves it 'finished' or, if anything stops it early,
'interrupted'.
Starting a run records everything it needs in the DB (the experiment with the worlds and
the seed module resolved), so ``--resume DB`` needs no file but the DB.
"""

from __future__ import annotations

import contextlib
import re
import threading
import time
import uuid
from collections import Counter
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import zenoh

from ens3.common.errors import Ens3Error
from ens3.common.experiment import Experiment, load_experiment, parse_experiment
from ens3.common.live import LiveParams
from ens3.common.messages import DEFAULT_BATCH, ControlReply, ControlRequest
from ens3.common.network import Genome, load_genome
from ens3.common.version import __version__
from ens3.common.world import load_world
from ens3.coordinator.champion import prepare_champion
from ens3.coordinator.dispatch.dispatcher import DispatchSettings, ZenohDispatcher
from ens3.coordinator.dispatch.inline import InlineDispatcher
from ens3.coordinator.dispatch.protocol import Dispatcher
from ens3.coordinator.evolution import Evolution, GenerationReport, transfer_jobs
from ens3.coordinator.progress import RunProgress
from ens3.coordinator.steering import apply_changes
from ens3.coordinator.store.records import RunStore

CODE_VERSION = __version__
WORKER_GRACE_S = 3.0  # local workers, after the coordinator stopped: then killed


@dataclass(frozen=True)
class Prepared:
    """An experiment with its worlds and module read from disk, ready to store."""

    experiment: Experiment
    stage_worlds: list[list[dict[str, Any]]]  # per stage, its worlds in episode order
    module: Genome | None
    champion_worlds: list[dict[str, Any]] = field(default_factory=list)  # [champion]'s

    @property
    def worlds(self) -> list[dict[str, Any]]:
        """Each stage's first world: the one a transfer test or a display uses."""
        return [ws[0] for ws in self.stage_worlds]

    def record(self, key: str) -> dict[str, Any]:
        module = self.module.model_dump(exclude_none=True) if self.module else None
        rec: dict[str, Any] = {"experiment": self.experiment.model_dump(mode="json"),
                               "worlds": self.worlds, "module": module, "key": key}
        if any(len(ws) > 1 for ws in self.stage_worlds):  # else stored as before stages had several
            rec["stage_worlds"] = self.stage_worlds
        if self.champion_worlds:
            rec["champion_worlds"] = self.champion_worlds
        return rec

    @classmethod
    def from_record(cls, rec: dict[str, Any]) -> Prepared:
        module = Genome.model_validate(rec["module"]) if rec.get("module") else None
        return cls(parse_experiment(rec["experiment"], "stored experiment"),
                   stored_stage_worlds(rec), module, rec.get("champion_worlds") or [])


def stored_stage_worlds(rec: dict[str, Any]) -> list[list[dict[str, Any]]]:
    """A stored run's worlds per stage; a run stored with one world per stage has only ``worlds``."""
    return rec.get("stage_worlds") or [[w] for w in rec["worlds"]]


def prepare(path: str | Path, seed: int | None = None) -> Prepared:
    """Read an experiment file; world and module paths are relative to the file."""
    p = Path(path)
    return prepare_experiment(load_experiment(p), p.parent, seed)


def prepare_experiment(exp: Experiment, base: Path, seed: int | None = None) -> Prepared:
    """An experiment read or built in Python (``ens3.api.run_experiment``), its worlds and
    module loaded; their file names are relative to ``base``."""
    if seed is not None:
        exp = exp.model_copy(update={"seed": seed})
    worlds = [[_world(name, base).model_dump(mode="json") for name in s.world_names]
              for s in exp.stages]
    module = None
    if exp.module is not None:
        module = load_genome(_relative(exp.module.network, base))
    return Prepared(exp, worlds, module, prepare_champion(exp, base, worlds))


def _world(name: str, base: Path) -> Any:
    candidate = _relative(name, base)
    return load_world(str(candidate) if candidate.exists() else name)


def _relative(name: str, base: Path) -> Path:
    p = Path(name)
    return p if p.is_absolute() else base / p


def run_key(name: str) -> str:
    """The run's zenoh key segment: readable, and unique across DBs on one zenoh network."""
    slug = re.sub(r"[^A-Za-z0-9_-]+", "-", name).strip("-") or "run"
    return f"{slug}-{uuid.uuid4().hex[:8]}"


def create_run(store: RunStore, prepared: Prepared, generations: int | None = None) -> int:
    exp = prepared.experiment
    params = LiveParams.initial(exp, generations).to_dict()
    record = prepared.record(run_key(exp.name))
    return store.create_run(exp.name, record, exp.seed, CODE_VERSION, params)


def resumable_run(store: RunStore) -> int:
    """The newest run of the file that is not finished; Ens3Error if there is none."""
    runs = [r for r in store.runs() if r.status != "finished"]
    if not runs:
        raise Ens3Error(f"{store.path}: no unfinished run to resume")
    tag = runs[-1].experiment.get("campaign")
    if tag:  # its campaign goes on with all its runs, in the one process that holds the DB
        raise Ens3Error(f"{store.path}: run {runs[-1].id} belongs to campaign {tag['name']!r}: "
                        f"go on with `ens3 campaign CAMPAIGN.toml --db {store.path} --resume`")
    return runs[-1].id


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


def mark_interrupted(store: RunStore, run_id: int) -> None:
    """The one place a run becomes 'interrupted': stopped before its end (Ctrl-C, SIGTERM, an
    error, a campaign stopping). A finished run stays finished; a failure to write this is not
    what the user must see (the failure that stopped the run is), so it is swallowed."""
    with contextlib.suppress(Exception):
        if store.run(run_id).status != "finished":
            store.set_run_status(run_id, "interrupted")


# ---- the one run path ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Transport:
    """How a run's jobs reach workers: ``inline`` (evaluated in this process, no zenoh), or a
    zenoh session listening on ``listen`` / connecting to ``connect`` (or set up by
    ``config_file``), with ``local_workers`` sim worker processes spawned here on ``listen``,
    each leasing ``worker_batch`` jobs at a time."""

    inline: bool = False
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    config_file: Path | None = None
    local_workers: int = 0
    worker_batch: int = DEFAULT_BATCH


class InlineLink:
    """An opened inline transport: every job is evaluated in this process."""

    where: str | None = None

    def dispatcher(self, coord: Coordinator, settings: DispatchSettings,
                   tick: Callable[[], None] | None) -> Dispatcher:
        return InlineDispatcher(coord.store, coord.run_id, on_job=tick)


@dataclass(frozen=True)
class ZenohLink:
    """An opened zenoh transport: the session every run of the process serves workers on.
    ``held``: per identity, its results that re-computation confirmed, shared by every run's
    dispatcher (``Verifier``): probation is earned once per coordinator process — per run, a
    campaign of 40 runs re-computed every result of 64 workers, each on probation in every
    run."""

    session: zenoh.Session
    where: str
    held: Counter[str] = field(default_factory=Counter)

    def dispatcher(self, coord: Coordinator, settings: DispatchSettings,
                   tick: Callable[[], None] | None) -> Dispatcher:
        return ZenohDispatcher(self.session, coord.store, coord.run_id, coord.key, settings,
                               status=coord.status, control=coord.control, on_tick=tick,
                               held=self.held)


Link = InlineLink | ZenohLink
# A run to drive: its id, or how to create it (called when its turn comes, so ids follow the
# order runs start in).
RunRef = int | Callable[[], int]


class Watch(Protocol):
    """What a display sees of the runs ``coordinate`` drives (called from their threads)."""

    def generation(self, coord: Coordinator, report: GenerationReport) -> None: ...
    def tick(self, coord: Coordinator) -> None: ...
    def run_done(self, coord: Coordinator) -> None: ...
    def close(self) -> None: ...


def coordinate(store: RunStore, runs: int | Sequence[RunRef], transport: Transport | Link, *,
               concurrent: int = 1, watch: Watch | None = None, linger_s: float = 0.0,
               announce: Callable[[str], None] | None = None,
               settings: DispatchSettings = DispatchSettings(), stop_s: float = 10.0) -> None:
    """Drive ``runs`` of ``store`` (one run id, or a sequence) to their end, ``concurrent`` at
    a time, through one transport: a :class:`Transport` is opened here (and closed at the
    end), a :class:`Link` is one the caller opened. One run or a campaign's many: the same path.

    Each run is 'running' while it goes on and ends 'finished', or 'interrupted'
    (:func:`mark_interrupted`) if anything stops it first: Ctrl-C (or SIGTERM turned into
    KeyboardInterrupt) stops every run — concurrent ones at their next tick, waited for up to
    ``stop_s`` — and propagates; the first run that fails stops the others and its error
    propagates. ``announce`` gets a line saying where each zenoh run listens. ``watch``
    (default: the one-run progress view) sees generations, job ticks and finished runs;
    ``linger_s``: after its last generation a run serves open transfer jobs that long."""
    refs: list[RunRef] = [runs] if isinstance(runs, int) else list(runs)
    watch = watch or RunWatch(store, refs)
    pool = _Pool(store, refs, concurrent, watch, linger_s, announce, settings)
    try:
        with ExitStack() as stack:
            stack.callback(watch.close)
            pool.link = (open_transport(stack, transport) if isinstance(transport, Transport)
                         else transport)
            pool.run(stop_s)
    except BaseException:
        for run_id in {*pool.started, *(r for r in refs if isinstance(r, int))}:
            mark_interrupted(store, run_id)
        raise


class _Stopped(Exception):
    """Raised inside a run's serving loop when the other runs are asked to stop."""


class _Pool:
    """The runs of one ``coordinate`` call, taken in order by ``concurrent`` drivers (this
    thread alone when 1). Why threads: each ``Coordinator`` already is a complete serving
    loop; the work between zenoh messages is small, SQLite serialises the writers, and a run's
    lineage depends on its seed only, never on which runs share the process."""

    def __init__(self, store: RunStore, runs: list[RunRef], concurrent: int, watch: Watch,
                 linger_s: float, announce: Callable[[str], None] | None,
                 settings: DispatchSettings):
        self.store, self.watch, self.linger_s = store, watch, linger_s
        self.announce, self.settings = announce, settings
        self.todo, self.concurrent = iter(runs), max(1, min(concurrent, len(runs)))
        self.link: Link = InlineLink()
        self.started: list[int] = []
        self.stopping = threading.Event()
        self._lock = threading.Lock()
        self._errors: list[BaseException] = []

    def run(self, stop_s: float) -> None:
        if self.concurrent == 1:  # one driver: this thread, where Ctrl-C arrives
            self._drive()
            return
        threads = [threading.Thread(target=self._drive, daemon=True, name=f"run-{i}")
                   for i in range(self.concurrent)]
        for t in threads:
            t.start()
        try:
            for t in threads:
                while t.is_alive():
                    t.join(0.2)
        except KeyboardInterrupt:
            self.stopping.set()
            deadline = time.monotonic() + stop_s
            for t in threads:
                t.join(max(0.0, deadline - time.monotonic()))
            raise
        if self._errors:
            raise self._errors[0]

    def _drive(self) -> None:
        while not self.stopping.is_set():
            with self._lock:  # runs are created in the order they are taken
                ref = next(self.todo, None)
                if ref is None or self.stopping.is_set():
                    return
                run_id = ref if isinstance(ref, int) else ref()
                self.started.append(run_id)
            try:
                self._serve(run_id)
            except _Stopped:
                return
            except BaseException as exc:  # a failing run stops the others, loudly
                if self.concurrent == 1:
                    raise
                self._errors.append(exc)
                self.stopping.set()
                return

    def _serve(self, run_id: int) -> None:
        def tick(coord: Coordinator) -> None:
            if self.stopping.is_set():
                raise _Stopped
            self.watch.tick(coord)

        coord = Coordinator(self.store, run_id, self.link, self.settings,
                            on_generation=lambda r: self.watch.generation(coord, r),
                            on_tick=tick)
        if self.announce and self.link.where is not None:
            self.announce(f"coordinator: run {coord.key} (id {run_id}) in "
                          f"{self.store.path}, listening on {self.link.where}")
        coord.run(self.linger_s)
        self.watch.run_done(coord)


def open_transport(stack: ExitStack, t: Transport) -> Link:
    """The opened transport ``t``: inline, or a zenoh session with its local workers
    started; all closed by ``stack`` (the session first, then the workers, as they were opened
    the other way).

    Local workers on loopback get a per-run secret (docs/design.md §8): no other local user
    can join. They are stopped with a short grace: once the session is closed, what they are
    evaluating can no longer be delivered (their leases go back to pending on resume)."""
    if t.inline:
        return InlineLink()
    from ens3.deployment.secrets import is_loopback
    from ens3.deployment.zenoh_config import make_config, open_session
    from ens3.worker.pool import spawn_workers, stop_workers

    config_file = t.config_file
    if t.local_workers:
        worker_config = None
        if config_file is None and all(is_loopback(e) for e in t.listen):
            from ens3.deployment.exposure import local_run_configs

            config_file, worker_config = stack.enter_context(local_run_configs(t.listen))
        stack.callback(stop_workers, spawn_workers(list(t.listen), worker_config,
                                                   t.local_workers, t.worker_batch),
                       WORKER_GRACE_S)
    session = open_session(make_config(listen=list(t.listen), connect=list(t.connect),
                                       config_file=config_file))
    stack.callback(session.close)
    return ZenohLink(session, ", ".join(t.listen) or "zenoh config")


class RunWatch:
    """The progress view of one run (``RunProgress``: a bar on a terminal, lines elsewhere)."""

    def __init__(self, store: RunStore, runs: Sequence[RunRef], every_s: float = 0.25):
        first = next((r for r in runs if isinstance(r, int)), None)
        total = int(store.run(first).params["generations"]) if first is not None else 0
        self.progress, self.every_s, self._last = RunProgress(total), every_s, 0.0

    def generation(self, coord: Coordinator, r: GenerationReport) -> None:
        """The per-generation report, with the evaluations it took."""
        done = coord.store.job_counts(coord.run_id, r.generation, "selection")["done"]
        self.progress.generation(r, done)

    def tick(self, coord: Coordinator) -> None:
        """The job counter, refreshed at most every ``every_s`` (a count per tick)."""
        now = time.monotonic()
        if now - self._last < self.every_s:
            return
        self._last = now
        counts = coord.store.job_counts(coord.run_id, coord.generation, "selection")
        self.progress.jobs(coord.generation, counts["done"] + counts["quarantined"],
                           sum(counts.values()))

    def run_done(self, coord: Coordinator) -> None:
        pass

    def close(self) -> None:
        self.progress.close()
