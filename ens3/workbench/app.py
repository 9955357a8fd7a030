"""The workbench's ASGI app (Starlette): pages, JSON endpoints and the live event stream.

Pages are static HTML files whose ES modules fetch the JSON endpoints below; ``guard.Guard``
stands in front of all of them (login, host names, same origin, no framing). Every database is
opened read-only, leaving no file beside it (``access.Database``); edited networks and world
files are written as new files in ``save_dir``, never into a database. Blocking reads and zenoh
queries run in the thread pool so the event loop keeps serving; simulated episodes run in
child processes, bounded and killed when their client leaves (``work.Work``). A user error
anywhere is ``{"error": "ens3: error: …"}`` with status 400 (404 for a database, run or
individual that is not there, 429 when every episode slot is busy): the CLI's one line.
"""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError
from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import ClientDisconnect, Request
from starlette.responses import FileResponse, JSONResponse, Response, StreamingResponse
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from ens3.common.errors import Ens3Error, describe
from ens3.common.world import World, builtin_worlds
from ens3.coordinator.store.sqlite import Store
from ens3.workbench import episodes, queries
from ens3.workbench.access import Database, resolve_world, stage_worlds, world_choices, write_world
from ens3.workbench.guard import Access, Guard
from ens3.workbench.live import Live
from ens3.workbench.netview import network_view, save_new
from ens3.workbench.work import Busy, Crashed, Gone, Work

STATIC = Path(__file__).with_name("static")
MAX_BODY = 4 * 1024 * 1024  # bytes of one request: a network document is a few kB
POLL_S = 0.5  # how often the event stream looks at the database
STATUS_EVERY_S = 2.0  # how often it asks the coordinator for the live status


class NotFound(Ens3Error):
    """A database, run, individual or trace the URL names is not there (HTTP 404)."""


@dataclass
class Workbench:
    """What the app serves: the open databases, where edits go, the live connection (their
    owner, ``ens3 ui``, closes them), the episode slots."""

    databases: list[Database]
    save_dir: Path
    live: Live | None = None
    work: Work = field(default_factory=Work)

    def store(self, db: int) -> Store:
        if not 0 <= db < len(self.databases):
            raise NotFound(f"no database {db} (this workbench has {len(self.databases)})")
        return self.databases[db].current()


class SteerRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    assignments: list[str] = Field(max_length=100)


class WorldFileRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    stage: int = Field(ge=0, le=10_000)


class SaveRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    genome: dict[str, Any]
    name: str = Field(min_length=1, max_length=120)


def _error(exc: Exception) -> JSONResponse:
    codes: dict[type[Exception], int] = {NotFound: 404, Busy: 429, Crashed: 500}
    status = codes.get(type(exc), 400)
    return JSONResponse({"error": f"ens3: error: {exc}"}, status)


def _json(data: Any) -> JSONResponse:
    return JSONResponse(_finite(data))


def _finite(value: Any) -> Any:
    """NaN and infinities as null: JSON has neither, and a browser's JSON.parse refuses them."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


Handler = Callable[[Request], Awaitable[Response]]


def api(fn: Callable[..., Awaitable[Any]]) -> Handler:
    """An endpoint returning JSON; Ens3Error → the one-line error."""
    async def endpoint(request: Request) -> Response:
        try:
            return _json(await fn(request, request.app.state.bench))
        except Ens3Error as exc:
            return _error(exc)
        except (Gone, ClientDisconnect):  # nobody is listening any more
            return Response(status_code=499)
    return endpoint


async def _body(request: Request, model: type[BaseModel]) -> Any:
    """The request's JSON body, bounded in size and validated by ``model``."""
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_BODY:
            raise Ens3Error(f"request body is over {MAX_BODY} bytes")
        chunks.append(chunk)
    try:
        return model.model_validate_json(b"".join(chunks))
    except ValidationError as exc:
        raise Ens3Error(f"request: {describe(exc)}") from None


def _int(request: Request, name: str) -> int:
    value = request.path_params[name]
    if not -(2**63) <= value < 2**63:
        raise NotFound(f"{name} {value} is out of range")
    return int(value)


def _run(request: Request, bench: Workbench) -> tuple[Store, int]:
    store = bench.store(_int(request, "db"))
    run_id = _int(request, "run")
    if run_id not in {r.id for r in store.runs()}:
        raise NotFound(f"{store.path}: no run {run_id}")
    return store, run_id


async def runs(request: Request, bench: Workbench) -> Any:
    def load() -> list[dict[str, Any]]:
        return [{"db": k, "path": str(d.path), "runs": queries.runs_list(bench.store(k))}
                for k, d in enumerate(bench.databases)]
    return {"databases": await run_in_threadpool(load), "live": bench.live is not None}


async def run_page_data(request: Request, bench: Workbench) -> Any:
    store, run_id = _run(request, bench)
    data = await run_in_threadpool(queries.run_overview, store, run_id)
    return {**data, "db": _int(request, "db"), "path": str(store.path),
            "live": bench.live is not None}


async def individual(request: Request, bench: Workbench) -> Any:
    store, run_id = _run(request, bench)
    number = _int(request, "number")
    try:
        data = await run_in_threadpool(queries.individual, store, run_id, number)
    except Ens3Error as exc:
        raise NotFound(str(exc)) from None
    genome = episodes.checked_genome(data["genome"])
    header = await run_in_threadpool(queries.run_header, store, run_id)
    worlds = await run_in_threadpool(world_choices, store, run_id)
    return {**data, "view": network_view(genome), "run": header, "worlds": worlds}


async def trace(request: Request, bench: Workbench) -> Any:
    store, run_id = _run(request, bench)
    try:
        record = await run_in_threadpool(queries.stored_trace, store, run_id,
                                         _int(request, "job"))
    except Ens3Error as exc:
        raise NotFound(str(exc)) from None
    return await run_in_threadpool(episodes.stored_episode, record)


async def worlds(request: Request, bench: Workbench) -> Any:
    return {"worlds": builtin_worlds()}


def _world(bench: Workbench, req: episodes.EpisodeRequest) -> World:
    """The world a request names: ``stage:K`` of its run (db, run), or a built-in."""
    store = None
    if req.db is not None and req.run is not None:
        store = bench.store(req.db)
        if req.run not in {r.id for r in store.runs()}:
            raise NotFound(f"{store.path}: no run {req.run}")
    return resolve_world(req.world, store, req.run)


async def episode(request: Request, bench: Workbench) -> Any:
    """One traced episode, checked here (a bad or too costly one is refused before any child
    starts), run in a child process (``work.Work``)."""
    req = await _body(request, episodes.EpisodeRequest)
    await run_in_threadpool(episodes.check_episode, req)  # parsing a big network takes a while
    world = await run_in_threadpool(_world, bench, req)
    return await bench.work.run(request, episodes.think, req, world)


async def lesion(request: Request, bench: Workbench) -> Any:
    req = await _body(request, episodes.EpisodeRequest)
    await run_in_threadpool(episodes.check_lesion, req)
    world = await run_in_threadpool(_world, bench, req)
    return await bench.work.run(request, episodes.lesion_table, req, world)


async def work(request: Request, bench: Workbench) -> Any:
    """The episode slots: how many, and the counters of what ran."""
    return {"slots": bench.work.slots, **bench.work.counts}


async def world_file(request: Request, bench: Workbench) -> Any:
    """Write the world a run's stage stored as a TOML file in ``save_dir``: what
    ``ens3 evaluate NET --world FILE`` needs to replay a stored world."""
    store, run_id = _run(request, bench)
    req = await _body(request, WorldFileRequest)

    def write() -> Path:
        stored = stage_worlds(store, run_id)
        if req.stage >= len(stored):
            raise Ens3Error(f"run {run_id} has {len(stored)} stage world(s)")
        world = resolve_world(f"stage:{req.stage}", store, run_id)
        return write_world(world, bench.save_dir, run_id, req.stage)
    return {"path": str(await run_in_threadpool(write))}


async def validate(request: Request, bench: Workbench) -> Any:
    req = await _body(request, SaveRequest)
    return {"genome": episodes.checked_genome(req.genome).model_dump(exclude_none=True)}


async def save(request: Request, bench: Workbench) -> Any:
    req = await _body(request, SaveRequest)
    genome = episodes.checked_genome(req.genome)
    path = await run_in_threadpool(save_new, genome, bench.save_dir, req.name)
    return {"path": str(path)}


async def steer(request: Request, bench: Workbench) -> Any:
    store, run_id = _run(request, bench)
    req = await _body(request, SteerRequest)
    if not [a for a in req.assignments if a.strip()]:
        raise Ens3Error("nothing to set: give one KEY=VALUE per line, e.g. selection.gamma=1.5")
    if bench.live is None:
        raise Ens3Error("not connected: start the workbench with `ens3 ui DB --connect "
                        "ENDPOINT` to steer a live run")
    key = (await run_in_threadpool(store.run, run_id)).experiment.get("key")
    return await run_in_threadpool(bench.live.steer, str(key or ""), req.assignments)


async def events(request: Request) -> Response:
    """Server-sent events for the run page: ``update`` (new curve points, the population, the
    stages and changes) whenever the database moves, ``status`` (the coordinator's live
    status) every few seconds with ``--connect``."""
    bench: Workbench = request.app.state.bench
    try:
        store, run_id = _run(request, bench)
        after = int(request.query_params.get("after", "-1"))
    except (Ens3Error, ValueError) as exc:
        return _error(exc if isinstance(exc, Ens3Error) else Ens3Error(f"after: {exc}"))
    return StreamingResponse(_stream(request, bench, store, run_id, after),
                             media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})


async def _stream(request: Request, bench: Workbench, store: Store, run_id: int,
                  after: int) -> AsyncIterator[str]:
    """The event stream; a database that fails under it (a storage fault, a file replaced)
    ends the stream with one ``fault`` event carrying the line, not a traceback."""
    try:
        async for event in _events(request, bench, store, run_id, after):
            yield event
    except Ens3Error as exc:
        yield _event("fault", {"error": f"ens3: error: {exc}"})


async def _events(request: Request, bench: Workbench, store: Store, run_id: int,
                  after: int) -> AsyncIterator[str]:
    """A run that is not running gets its update once and an ``end`` event (the page then
    closes the stream): nothing is polled for a run that cannot move."""
    seen: tuple[Any, ...] | None = None
    key = (await run_in_threadpool(store.run, run_id)).experiment.get("key")
    next_status = 0.0
    loop = asyncio.get_running_loop()
    yield ": connected\n\n"
    while not await request.is_disconnected():
        store = bench.store(_int(request, "db"))  # reopened if a writer appeared
        now = await run_in_threadpool(queries.version, store, run_id)
        if now != seen:
            seen = now
            update = await run_in_threadpool(_update, store, run_id, after)
            if update["curve"]:
                after = update["curve"][-1][0]
            yield _event("update", update)
        if now[2] != "running":
            yield _event("end", {"status": now[2]})
            return
        if bench.live is not None and loop.time() >= next_status:
            next_status = loop.time() + STATUS_EVERY_S
            yield _event("status", await run_in_threadpool(_status, bench.live, key))
        await asyncio.sleep(POLL_S)


def _update(store: Store, run_id: int, after: int) -> dict[str, Any]:
    return {"run": queries.run_header(store, run_id),
            "curve": queries.curve(store, run_id, after),
            "population": queries.population(store, run_id),
            "stages": queries.stage_changes(store, run_id),
            "changes": queries.param_changes(store, run_id)}


def _status(live: Live, key: str | None) -> dict[str, Any]:
    try:
        return {"status": live.status(key)}
    except Ens3Error as exc:
        return {"error": f"ens3: error: {exc}"}


def _event(name: str, data: Any) -> str:
    return f"event: {name}\ndata: {json.dumps(_finite(data), separators=(',', ':'))}\n\n"


def page(name: str) -> Callable[[Request], Awaitable[Response]]:
    async def endpoint(request: Request) -> Response:
        return FileResponse(STATIC / name, headers={"Cache-Control": "no-cache"})
    return endpoint


def create_app(bench: Workbench, access: Access) -> Guard:
    """The app serving ``bench`` behind the guard of ``access``; ``app.state.bench`` holds
    ``bench``."""
    run = "/api/runs/{db:int}/{run:int}"
    routes = [
        Route("/", page("runs.html")),
        Route("/runs/{db:int}/{run:int}", page("run.html")),
        Route("/runs/{db:int}/{run:int}/individuals/{number:int}", page("individual.html")),
        Route("/runs/{db:int}/{run:int}/traces/{job:int}", page("trace.html")),
        Route("/api/runs", api(runs)),
        Route(run, api(run_page_data)),
        Route(f"{run}/events", events),
        Route(f"{run}/individuals/{{number:int}}", api(individual)),
        Route(f"{run}/traces/{{job:int}}", api(trace)),
        Route(f"{run}/steer", api(steer), methods=["POST"]),
        Route(f"{run}/worlds", api(world_file), methods=["POST"]),
        Route("/api/work", api(work)),
        Route("/api/worlds", api(worlds)),
        Route("/api/episode", api(episode), methods=["POST"]),
        Route("/api/lesion", api(lesion), methods=["POST"]),
        Route("/api/networks/validate", api(validate), methods=["POST"]),
        Route("/api/networks", api(save), methods=["POST"]),
        Mount("/static", StaticFiles(directory=STATIC), name="static"),
    ]

    @asynccontextmanager
    async def lifespan(_: Starlette) -> AsyncIterator[None]:
        warm = asyncio.ensure_future(bench.work.start())
        yield
        warm.cancel()

    app = Starlette(routes=routes, lifespan=lifespan)
    app.state.bench = bench
    return Guard(app, access)
