"""Bounded work: the episodes and lesion studies pages ask for, each in a child process that is
killed the moment its client goes away.

* At most ``slots`` (default: the machine's cores) run at once; one more is refused at once
  with 429 (``Busy``), never queued: a queue would let a page pile up work nobody waits for.
* Each runs in its own process, forked from a fork server that has the simulator imported
  (``multiprocessing``'s ``forkserver``: a clean process, not a fork of this threaded server).
  The request's ``http.disconnect`` kills it (SIGKILL): the work stops within milliseconds
  and its memory is given back, whatever the simulator is doing.
* Counters (``running``, ``finished``, ``cancelled``, ``refused``) are what ``GET /api/work``
  shows.
"""

from __future__ import annotations

import asyncio
import multiprocessing
import os
from collections.abc import Callable
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from typing import Any

from starlette.concurrency import run_in_threadpool
from starlette.requests import Request

from ens3.common.errors import Ens3Error

# Imported once, in the fork server: the simulator with its kernels loaded (``warm``), and what
# the program's main script imports (the ``ens3`` console script, a bench), which each child
# re-imports when it re-runs that script (Python 3.11's forkserver ignores "__main__" here).
PRELOAD = ["ens3.cli.main", "uvicorn", "ens3.workbench.app", "ens3.workbench.warm"]


class Busy(Ens3Error):
    """Every slot is taken (HTTP 429)."""


class Crashed(Ens3Error):
    """The child failed with a bug, not a user error (HTTP 500, one line)."""


class Gone(Exception):
    """The client disconnected; its work was killed."""


class Work:
    """The slots and the children (module docstring)."""

    def __init__(self, slots: int | None = None, prestart: bool = True):
        self.slots = slots or os.cpu_count() or 1
        self.prestart = prestart  # start the fork server with the app (``start``)
        self.counts = {"running": 0, "finished": 0, "cancelled": 0, "refused": 0}
        self._ctx = multiprocessing.get_context("forkserver")
        self._ctx.set_forkserver_preload(PRELOAD)

    async def start(self) -> None:
        """Start the fork server now (it loads the simulator: seconds), not on a first request."""
        if not self.prestart:
            return
        proc = self._ctx.Process(target=_noop, daemon=True)
        await run_in_threadpool(proc.start)
        await run_in_threadpool(proc.join)

    async def run(self, request: Request, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)`` in a child; its value, its Ens3Error, or Gone if the client left."""
        if self.counts["running"] >= self.slots:
            self.counts["refused"] += 1
            raise Busy(f"busy: {self.slots} episode request(s) are running (--jobs); try again "
                       "when one has finished")
        self.counts["running"] += 1
        try:
            return await self._in_child(request, fn, args)
        finally:
            self.counts["running"] -= 1

    async def _in_child(self, request: Request, fn: Callable[..., Any],
                        args: tuple[Any, ...]) -> Any:
        reader, writer = self._ctx.Pipe(duplex=False)
        proc = self._ctx.Process(target=_child, args=(fn, args, writer), daemon=True)
        await run_in_threadpool(proc.start)
        writer.close()
        result = asyncio.ensure_future(run_in_threadpool(_collect, proc, reader))
        gone = asyncio.ensure_future(_disconnect(request))
        try:
            await asyncio.wait({result, gone}, return_when=asyncio.FIRST_COMPLETED)
            if not result.done():
                proc.kill()
                await asyncio.wait({result})
                self.counts["cancelled"] += 1
                raise Gone()
        finally:
            gone.cancel()
            reader.close()
        kind, value = result.result()
        self.counts["finished"] += 1
        if kind == "error":
            raise Ens3Error(value)
        if kind == "crash":
            raise Crashed(f"internal error in the episode process: {value}")
        if kind == "killed":
            raise Crashed("the episode process died (out of memory?)")
        return value


async def _disconnect(request: Request) -> None:
    """Returns when the client goes away (the body is read by then: ``receive`` now waits
    for nothing but the disconnect)."""
    while (await request.receive())["type"] != "http.disconnect":
        pass


def _collect(proc: BaseProcess, reader: Connection) -> tuple[str, Any]:
    """The child's ``(kind, value)``; ``("killed", None)`` if it died without one."""
    wait([reader, proc.sentinel])
    try:
        got: tuple[str, Any] = reader.recv() if reader.poll() else ("killed", None)
    except (EOFError, OSError):
        got = ("killed", None)
    proc.join()
    return got


def _noop() -> None:
    pass


def _child(fn: Callable[..., Any], args: tuple[Any, ...], writer: Connection) -> None:
    try:
        out: tuple[str, Any] = ("ok", fn(*args))
    except Ens3Error as exc:
        out = ("error", str(exc))
    except Exception as exc:  # a bug: reported to the server, which answers 500
        out = ("crash", f"{type(exc).__name__}: {exc}")
    writer.send(out)
    writer.close()
