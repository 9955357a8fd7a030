"""The store seam: the plain records that cross it, and the one protocol both stores fill.

No SQLAlchemy here: the ENS³ loop imports this module. Three vocabularies, three kinds of name:

* wire messages (``common.messages``, pydantic): what travels over zenoh — ``LeasedJob``,
  ``Result``, …;
* ORM rows (``ens3.coordinator.store.models``, one ``…Row`` class per table): private to the store;
* records (here, frozen dataclasses): what goes into a store is ``New…`` (``NewJob``,
  ``NewIndividual``, …), what comes out is ``…Info`` (``RunInfo``, ``MemberInfo``,
  ``LeasedJobInfo``, …). A stored individual reads back as the very record that wrote it
  (``IndividualInfo`` is ``NewIndividual``).

:class:`RunStore` is the one store protocol: everything the ENS³ loop (``Evolution``), the
dispatchers (zenoh and inline) and the ``Coordinator`` ask of a store. The SQLite store
(``ens3.coordinator.store.sqlite.Store``) and the in-memory fake (``ens3.coordinator.store.memory.MemoryStore``) both
fill it, and tests/coordinator/test_store_contract.py runs one suite against both. The analysis
read API (``run_summaries``, ``lineage``, ``history``, …) is the SQLite store's alone, on
purpose: it is SQL reporting over a file opened read-only, which a fake would only re-implement.
"""

from __future__ import annotations

import enum
import json
from collections.abc import Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Protocol

TOUCH_EVERY_S = 5.0  # workers' last_seen granularity: presence is zenoh's job, this row a record
RUN_STATUSES = ("running", "finished", "interrupted", "failed")
TARGETS = ("sim", "robot")
PURPOSES = ("selection", "transfer", "champion")  # champion: validation episodes (rev. suites_tables)
JOB_STATES = ("pending", "leased", "done", "quarantined")
ROLES = ("initial", "elite", "survivor", "child")

# ---- into the store ----------------------------------------------------------------------------


@dataclass(frozen=True)
class NewIndividual:
    number: int
    genome: dict[str, Any]
    parent_number: int | None
    birth_generation: int
    mutations: list[str]
    hidden: int
    synapses: int


IndividualInfo = NewIndividual  # a row of ``individuals`` reads back as the record that wrote it


@dataclass(frozen=True)
class NewMember:
    number: int
    role: str  # 'initial' | 'elite' | 'survivor' | 'child'


@dataclass(frozen=True)
class NewJob:
    run_id: int
    generation: int | None
    number: int
    episode: int
    seed: int
    target: str  # 'sim' | 'robot'
    purpose: str  # 'selection' | 'transfer'
    payload: dict[str, Any]


@dataclass(frozen=True)
class FinishedGeneration:
    index: int
    stats: dict[str, Any]
    fitness: dict[int, float]
    timings: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class EvaluationResult:
    fitness: float
    steps: int
    bumped: bool
    duration_s: float
    target: str = "sim"
    trace: dict[str, Any] | None = None  # stored in ``traces`` if the result is accepted


Submission = tuple[int, str, EvaluationResult]  # (job id, worker id, result)


@dataclass(frozen=True)
class ChampionRecord:
    """A run's champion as the run chose it (ens3/coordinator/champion.py): individual
    ``number``, its ``successes`` of ``episodes`` validation episodes, and every candidate's
    successes per validation world (``scores``: candidates in the order they were ranked
    from, ``{"worlds": [...], "candidates": [{"number": n, "successes": [...]}, ...]}``)."""

    run_id: int
    number: int
    successes: int
    episodes: int
    scores: dict[str, Any]
    chosen_at: float


@dataclass(frozen=True)
class SuiteUse:
    """One consultation of a sealed suite (docs/suites.md): which suite (``suite_hash``, the
    test it sets, and its name), when, by what command, on which network (as named, and the
    hash of its genome) and with what verdict."""

    suite_hash: str
    suite_name: str
    used_at: float
    command: str
    network: str
    network_hash: str
    passed: bool


# ---- out of the store --------------------------------------------------------------------------


@dataclass(frozen=True)
class RunInfo:
    """A row of ``runs``; ``experiment`` and ``params`` decoded."""

    id: int
    name: str
    experiment: dict[str, Any]
    seed: int
    status: str
    code_version: str
    created_at: float
    finished_at: float | None
    params: dict[str, Any]


@dataclass(frozen=True)
class Registration:
    """A row of ``campaigns``: a campaign's pre-registration (its file's hash and text, seeds,
    arms), stored before its first run started."""

    name: str
    file_sha256: str
    file_text: str
    seeds: list[int]
    arms: list[str]
    registered_at: float


@dataclass(frozen=True)
class ParamChangeInfo:
    """A row of ``param_changes``: ``key`` went from ``old`` to ``new`` as of ``generation``."""

    id: int
    key: str
    old: Any
    new: Any
    generation: int
    changed_at: float


@dataclass(frozen=True)
class MemberInfo:
    """An individual as a member of one generation: fitness there (None until scored), role."""

    number: int
    genome: dict[str, Any]
    parent_number: int | None
    birth_generation: int
    mutations: list[str]
    hidden: int
    synapses: int
    fitness: float | None
    role: str


@dataclass(frozen=True)
class GenerationInfo:
    index: int
    stage: int
    world: str
    stats: dict[str, Any] | None
    created_at: float
    completed_at: float | None


@dataclass(frozen=True)
class EvaluationInfo:
    """One accepted episode result."""

    number: int
    episode: int
    fitness: float
    steps: int
    bumped: bool
    worker_id: str
    target: str


@dataclass(frozen=True)
class LeasedJobInfo:
    """A job the store has just leased to a worker, until ``deadline``.

    The payload comes as the JSON text the store holds: a lease reply splices it in as it is,
    and decoding every payload of a lease cost more than the rest of it. What the lease book
    checks a result against — the job's steps, whether it asked for a trace, its task — comes
    beside it, read by SQLite; ``payload`` decodes the whole on demand (the inline link)."""

    id: int
    run_id: int
    payload_json: str
    deadline: float
    target: str = "sim"
    steps: int = 0
    trace: bool = False
    task_json: str = "{}"

    @cached_property
    def payload(self) -> dict[str, Any]:
        return dict(json.loads(self.payload_json))

    @classmethod
    def of(cls, job_id: int, run_id: int, payload: dict[str, Any], deadline: float,
           target: str = "sim") -> LeasedJobInfo:
        """The record of a lease of a job with this (decoded) payload."""
        return cls(job_id, run_id, json.dumps(payload), deadline, target,
                   int(payload.get("steps", 0)), bool(payload.get("trace", False)),
                   json.dumps(payload.get("task", {})))


@dataclass(frozen=True)
class DoneJobInfo:
    """A done selection job with its accepted result: what verification re-computes."""

    id: int
    number: int
    episode: int
    payload: dict[str, Any]
    worker_id: str
    fitness: float
    steps: int
    target: str
    bumped: bool = False


@dataclass(frozen=True)
class WorkerInfo:
    """A row of ``workers``."""

    id: str
    kind: str
    host: str
    first_seen: float
    last_seen: float
    jobs_done: int


@dataclass(frozen=True)
class TrustInfo:
    """A row of ``trust``: results of the identity that held up to re-computation, and why
    it is quarantined (None: it is not)."""

    identity: str
    held: int
    quarantined: str | None
    updated_at: float


class SubmitOutcome(enum.Enum):
    ACCEPTED = "accepted"
    DUPLICATE = "duplicate"
    LATE = "late"
    UNKNOWN = "unknown"


# ---- the protocol ------------------------------------------------------------------------------


class RunStore(Protocol):
    """What the loop, the dispatchers and the coordinator need of a store (see module doc).

    Every method is one transaction in the SQLite store; the semantics are pinned by the
    contract suite, not by this listing.
    """

    path: Path

    # runs
    def create_run(self, name: str, experiment: dict[str, Any], seed: int, code_version: str,
                   params: dict[str, Any]) -> int: ...
    def run(self, run_id: int) -> RunInfo: ...
    def runs(self) -> list[RunInfo]: ...
    def set_run_status(self, run_id: int, status: str) -> None: ...
    def set_params(self, run_id: int, params: dict[str, Any],
                   changes: Sequence[tuple[str, Any, Any]], generation: int) -> None: ...
    def param_changes(self, run_id: int) -> list[ParamChangeInfo]: ...

    # generations and individuals
    def start_generation(
        self, run_id: int, index: int, stage: int, world: str,
        new_individuals: Sequence[NewIndividual], members: Sequence[NewMember],
        jobs: Sequence[NewJob], finish: FinishedGeneration | None = None,
    ) -> bool: ...
    def finish_generation(self, run_id: int, index: int, stats: dict[str, Any],
                          fitness: dict[int, float], timings: dict[str, Any]) -> None: ...
    def generation(self, run_id: int, index: int) -> GenerationInfo | None: ...
    def last_generation(self, run_id: int) -> GenerationInfo | None: ...
    def members(self, run_id: int, generation: int) -> list[MemberInfo]: ...
    def individual(self, run_id: int, number: int) -> IndividualInfo | None: ...
    def next_number(self, run_id: int) -> int: ...
    def evaluations(self, run_id: int, generation: int | None,
                    purpose: str = "selection") -> list[EvaluationInfo]: ...

    # the job queue
    def create_jobs(self, jobs: Sequence[NewJob]) -> list[int]: ...
    def lease(self, worker_id: str, capabilities: set[str], max_jobs: int, lease_s: float = 60.0,
              now: float | None = None, run_id: int | None = None,
              exclude: Sequence[int] = ()) -> list[LeasedJobInfo]: ...
    def submit_many(self, items: Sequence[Submission],
                    now: float | None = None) -> list[SubmitOutcome]: ...
    def fail(self, job_id: int, worker_id: str, error: str, now: float,
             max_attempts: int) -> str: ...
    def release_worker(self, worker_id: str, max_attempts: int | None = None) -> int: ...
    def release_run(self, run_id: int) -> int: ...
    def reap_expired(self, now: float, max_attempts: int) -> int: ...
    def pending(self, run_id: int) -> int: ...
    def generation_done(self, run_id: int, generation: int) -> bool: ...
    def job_counts(self, run_id: int, generation: int | None = None,
                   purpose: str | None = None) -> dict[str, int]: ...
    # verification (ens3/coordinator/dispatch/verify.py)
    def done_jobs(self, run_id: int, generation: int) -> list[DoneJobInfo]: ...
    def discard(self, run_id: int, generation: int, worker_id: str, why: str) -> int: ...

    # the champion chosen at the end of a run (ens3/coordinator/champion.py)
    def set_champion(self, champion: ChampionRecord) -> None: ...
    def champion(self, run_id: int) -> ChampionRecord | None: ...

    # workers
    def touch_worker(self, worker_id: str, kind: str, host: str, now: float) -> None: ...
    def batch(self) -> AbstractContextManager[None]: ...
    def workers(self) -> list[WorkerInfo]: ...
    def release_jobs(self, worker_id: str, job_ids: Sequence[int]) -> int: ...
    # trust (verification's probation and quarantine, kept across restarts)
    def trust(self) -> dict[str, TrustInfo]: ...
    def record_trust(self, identity: str, held: int | None = None,
                     quarantined: str | None = None) -> None: ...
    def clear_trust(self, identity: str) -> bool: ...
