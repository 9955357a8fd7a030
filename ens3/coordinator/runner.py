"""The coordinator: a run's ENS³ loop, its store and its dispatcher, glued — the one run path.

``coordinate`` is the single entry point of ``ens3 run`` (inline, or zenoh with local workers)
and ``ens3 coordinator``: it sets the run 'running', gives back stale leases, drives the loop,
shows progress, and leaves the run 'finished' or, if anything stops it early, 'interrupted'.
Starting a run records everything it needs in the DB (the experiment with the worlds and
the seed module resolved), so ``--resume DB`` needs no file but the DB.
"""

from __future__ import annotations

import contextlib
import re
import time
import uuid
from collections import Counter
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import zenoh

from ens3 import __version__
from ens3.common.errors import Ens3Error
from ens3.common.experiment import Experiment, load_experiment, parse_experiment
from ens3.common.live import LiveParams
from ens3.common.messages import DEFAULT_BATCH, ControlReply, ControlRequest
from ens3.common.network import Genome, load_genome
from ens3.common.world import load_world
from ens3.coordinator.dispatch.dispatcher import DispatchSettings, ZenohDispatcher
from ens3.coordinator.dispatch.inline import InlineDispatcher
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
    worlds: list[dict[str, Any]]
    module: Genome | None

    def record(self, key: str) -> dict[str, Any]:
        return {"experiment": self.experiment.model_dump(mode="json"), "worlds": self.worlds,
                "module": self.module.model_dump(exclude_none=True) if self.module else None,
                "key": key}

    @classmethod
    def from_record(cls, rec: dict[str, Any]) -> Prepared:
        module = Genome.model_validate(rec["module"]) if rec.get("module") else None
        return cls(parse_experiment(rec["experiment"], "stored experiment"), rec["worlds"],
                   module)


def prepare(path: str | Path, seed: int | None = None) -> Prepared:
    """Read an experiment file; world and module paths are relative to the file."""
    p = Path(path)
    exp = load_experiment(p)
    if seed is not None:
        exp = exp.model_copy(update={"seed": seed})
    worlds = [_world(s.world, p.parent).model_dump(mode="json") for s in exp.stages]
    module = None
    if exp.module is not None:
        module = load_genome(_relative(exp.module.network, p.parent))
    return Prepared(exp, worlds, module)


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


class RunDispatcher(Protocol):
    """What the coordinator needs of a dispatcher (zenoh or inline)."""

    workers: dict[str, str]  # alive worker id -> kind
    counters: Counter[str]

    def wait(self, run_id: int, generation: int) -> None: ...
    def serve(self, seconds: float) -> None: ...
    def close(self) -> None: ...


class Coordinator:
    """Runs one stored run to its end, serving workers over the given zenoh session (None:
    evaluating every job inline, in this process)."""

    def __init__(
        self,
        store: RunStore,
        run_id: int,
        session: zenoh.Session | None,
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
        self.dispatcher: RunDispatcher
        if session is None:
            self.dispatcher = InlineDispatcher(store, run_id, on_job=tick)
        else:
            self.dispatcher = ZenohDispatcher(session, store, run_id, self.key, settings,
                                              status=self.status, control=self.control,
                                              on_tick=tick)
        self.on_generation = on_generation

    def params(self) -> LiveParams:
        return LiveParams.from_dict(self.store.run(self.run_id).params)

    def run(self, linger_s: float = 0.0) -> None:
        """Evolve until done; the run is 'interrupted' if anything stops us early. Then serve
        open transfer jobs (robot tests: outside selection) for up to ``linger_s`` seconds."""
        exp = self.prepared.experiment
        evolution = Evolution(self.store, self.dispatcher, self.run_id, exp,
                              self.prepared.worlds, self.params, self.prepared.module,
                              self._generation_done, self._clear_stage_request)
        self.store.set_run_status(self.run_id, "running")
        self.store.release_run(self.run_id)
        try:
            try:
                evolution.run()
            except BaseException:
                self.store.set_run_status(self.run_id, "interrupted")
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
        world = self.prepared.worlds[last.stage if last else 0]
        jobs = transfer_jobs(self.run_id, self.prepared.experiment, ind, world,
                             self.params().task, episodes, g)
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
        return {
            "run": self.key, "run_id": self.run_id, "name": run.name, "status": run.status,
            "db": str(self.store.path), "generation": g,
            "stage": last.stage if last else 0, "world": last.world if last else None,
            "workers": dict(sorted(self.dispatcher.workers.items())), "jobs": counts,
            "best": (done.stats or {}).get("best") if done else None,
            "last_generation": done.stats if done else None,
            "params": run.params, "counters": dict(self.dispatcher.counters),
        }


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


def coordinate(store: RunStore, run_id: int, transport: Transport, linger_s: float = 0.0,
               announce: Callable[[str], None] = print) -> None:
    """Run ``run_id`` of ``store`` to its end through the coordinator, whatever the transport.

    The run is 'running' while this goes on; it ends 'finished', or 'interrupted' if anything
    (Ctrl-C, SIGTERM turned into KeyboardInterrupt, an error) stops it first — the exception
    then propagates. ``announce`` gets the one line saying where a zenoh coordinator listens.
    """
    progress = RunProgress(int(store.run(run_id).params["generations"]))
    try:
        with ExitStack() as stack:
            stack.callback(progress.close)
            session = open_transport(stack, transport)
            coord = Coordinator(store, run_id, session,
                                on_generation=_reporter(progress, store, run_id),
                                on_tick=_ticker(progress))
            if session is not None:
                where = ", ".join(transport.listen) or "zenoh config"
                announce(f"coordinator: run {coord.key} (id {run_id}) in {store.path}, "
                         f"listening on {where}")
            coord.run(linger_s)
    except BaseException:
        # the failure that stopped the run is what the user must see, not a second one here
        with contextlib.suppress(Exception):
            if store.run(run_id).status != "finished":
                store.set_run_status(run_id, "interrupted")
        raise


def open_transport(stack: ExitStack, t: Transport) -> zenoh.Session | None:
    """The zenoh session of ``t`` (None inline), its local workers started; all closed by
    ``stack`` (the session first, then the workers, as they were opened the other way).

    Local workers on loopback get a per-run secret (docs/design.md §8): no other local user
    can join.
    They are stopped with a short grace: once the session is closed, what they are evaluating
    can no longer be delivered (their leases go back to pending on resume)."""
    if t.inline:
        return None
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
    return session


def _reporter(
    progress: RunProgress, store: RunStore, run_id: int
) -> Callable[[GenerationReport], None]:
    """The per-generation report that feeds the live view (with the evaluations it took)."""

    def report(r: GenerationReport) -> None:
        progress.generation(r, store.job_counts(run_id, r.generation, "selection")["done"])

    return report


def _ticker(progress: RunProgress, every_s: float = 0.25) -> Callable[[Coordinator], None]:
    """The live view's job counter, refreshed at most every ``every_s`` (a count per tick)."""
    last = [0.0]

    def tick(coord: Coordinator) -> None:
        now = time.monotonic()
        if now - last[0] < every_s:
            return
        last[0] = now
        counts = coord.store.job_counts(coord.run_id, coord.generation, "selection")
        progress.jobs(coord.generation, counts["done"] + counts["quarantined"],
                      sum(counts.values()))

    return tick
