"""How a run's jobs reach evaluators: the transports (inline, or a zenoh session with local
workers beside it) and :func:`open_transport`, which opens one for the runs of a process.

What runs in this process or beside it — the inline evaluator, local worker processes — is the
worker's, and dispatch never imports the worker (docs/design.md §1): the orchestration hands it
in as a :class:`LocalWork` (``ens3.coordinator.local.LOCAL_WORK``).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import zenoh

from ens3.common.messages import DEFAULT_BATCH, ControlReply, ControlRequest
from ens3.coordinator.dispatch.dispatcher import DispatchSettings, ZenohDispatcher
from ens3.coordinator.dispatch.inline import InlineDispatcher
from ens3.coordinator.dispatch.protocol import Dispatcher, Evaluator
from ens3.coordinator.store.records import RunStore
from ens3.deployment.revocation import Revocations, beside

WORKER_GRACE_S = 3.0  # local workers, after the coordinator stopped: then killed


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


@dataclass(frozen=True)
class LocalWork:
    """The worker's part a coordinator process runs itself: ``evaluate`` for inline runs;
    ``spawn(endpoints, zenoh_config, n, batch)`` starts local worker processes and
    ``stop(handle, grace_s)`` stops them."""

    evaluate: Evaluator
    spawn: Callable[[list[str], Path | None, int, int], Any]
    stop: Callable[[Any, float], None]


class Served(Protocol):
    """What a link's dispatcher serves: one stored run, with its status and steering."""

    store: RunStore
    run_id: int
    key: str

    def status(self) -> dict[str, Any]: ...
    def control(self, request: ControlRequest) -> ControlReply: ...


@dataclass(frozen=True)
class InlineLink:
    """An opened inline transport: every job is evaluated in this process by ``evaluate``."""

    evaluate: Evaluator
    where: str | None = None

    def dispatcher(self, run: Served, settings: DispatchSettings,
                   tick: Callable[[], None] | None) -> Dispatcher:
        return InlineDispatcher(run.store, run.run_id, self.evaluate, on_job=tick)


@dataclass(frozen=True)
class ZenohLink:
    """An opened zenoh transport: the session every run of the process serves workers on.
    ``held``: per identity, its results that re-computation confirmed, shared by every run's
    dispatcher (``Verifier``): probation is earned once per coordinator process — per run, a
    campaign of 40 runs re-computed every result of 64 workers, each on probation in every
    run."""

    session: zenoh.Session
    where: str
    evaluate: Evaluator  # what verification re-computes episodes with (the workers' code)
    held: Counter[str] = field(default_factory=Counter)
    # the revocation list beside the zenoh config (``ens3 deploy revoke``), shared by every
    # run's dispatcher; None without a config of one's own
    revoked: Revocations | None = None

    def dispatcher(self, run: Served, settings: DispatchSettings,
                   tick: Callable[[], None] | None) -> Dispatcher:
        return ZenohDispatcher(self.session, run.store, run.run_id, run.key, settings,
                               status=run.status, control=run.control, on_tick=tick,
                               held=self.held, revoked=self.revoked, evaluate=self.evaluate)


Link = InlineLink | ZenohLink


def open_transport(stack: ExitStack, t: Transport, local: LocalWork) -> Link:
    """The opened transport ``t``: inline, or a zenoh session with its local workers
    started; all closed by ``stack`` (the session first, then the workers, as they were opened
    the other way).

    Local workers on loopback get a per-run secret (docs/design.md §8): no other local user
    can join. They are stopped with a short grace: once the session is closed, what they are
    evaluating can no longer be delivered (their leases go back to pending on resume)."""
    if t.inline:
        return InlineLink(local.evaluate)
    from ens3.deployment.secrets import is_loopback
    from ens3.deployment.zenoh_config import make_config, open_session

    config_file = t.config_file
    if t.local_workers:
        worker_config = None
        if config_file is None and all(is_loopback(e) for e in t.listen):
            from ens3.deployment.exposure import local_run_configs

            config_file, worker_config = stack.enter_context(local_run_configs(t.listen))
        stack.callback(local.stop, local.spawn(list(t.listen), worker_config,
                                               t.local_workers, t.worker_batch),
                       WORKER_GRACE_S)
    session = open_session(make_config(listen=list(t.listen), connect=list(t.connect),
                                       config_file=config_file))
    stack.callback(session.close)
    revoked = Revocations(beside(t.config_file)) if t.config_file is not None else None
    return ZenohLink(session, ", ".join(t.listen) or "zenoh config", local.evaluate,
                     revoked=revoked)
