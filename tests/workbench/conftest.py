"""Fixtures of the workbench tests: real run databases, a real `ens3 ui` process, Chromium.

* ``finished_db``: tests/integration/tiny.toml run inline (tests/analysis/rundb.py), plus one
  stored robot episode (a transfer job whose result carried a trace, as a robot-worker sends).
* ``live``: a run being written while the tests watch — ``ens3 run`` (coordinator + one worker
  process on a loopback zenoh port) with 1000 generations — and ``ens3 ui`` serving it and the
  finished DB with ``--connect`` to that coordinator. Both are real processes; both stop at the
  end of the session.
  It runs with a known login token (``TOKEN``, as ``--token``) and one episode slot
  (``--jobs 1``, so the tests can fill it); ``get_json``/``post_json`` log in as a script does
  (``Authorization: Bearer``), the ``page`` fixture as a person does (``log_in``: the token
  typed into the login form, which POSTs it).
* ``browser``: Debian's chromium driven by Playwright (never a downloaded browser), resolving
  ``rebind.example`` and ``evil.example`` to 127.0.0.1 (a DNS rebinding, and another site on
  this machine). Where there is none the browser tests skip and say why.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sqlite3
import urllib.error
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.coordinator.store.records import EvaluationResult, NewJob
from ens3.coordinator.store.sqlite import Store
from ens3.worker.evaluate import evaluate_episode
from ens3.worker.robot.tracejson import trace_to_dict
from tests.analysis.rundb import build_run_db
from tests.integration.helpers import TINY, free_port, generations_done, start, stop, wait_for

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--headless", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--host-resolver-rules=MAP rebind.example 127.0.0.1, MAP evil.example 127.0.0.1"]
TOKEN = "workbench-tests-" + hashlib.sha256(str(os.getpid()).encode()).hexdigest()[:24]
LOGIN = {"Authorization": f"Bearer {TOKEN}"}
SCREENSHOTS = "ENS3_SCREENSHOTS"  # a folder: the browser tests save their screenshots there


@dataclass
class Live:
    url: str  # the workbench
    endpoint: str  # the coordinator's zenoh endpoint
    db: Path  # the run being written (database 0 of the workbench)
    finished: Path  # the finished run with a stored trace (database 1)
    finished_digest: str  # its hash before the workbench opened it
    trace_job: int
    save_dir: Path
    log: Path  # the workbench's output: its refusals, one line each


def add_stored_trace(db: Path) -> int:
    """A robot transfer job for the best of the last generation, its result stored with the
    trace of a simulated episode (what a robot-worker's result carries); the job id."""
    with Store.open(db) as store:
        run = store.latest_run()
        assert run is not None
        best = store.best(run.id)
        assert best is not None
        member = best[1]
        world = load_world("simple")
        result = evaluate_episode(Genome.model_validate(member.genome), world, RobotConfig(),
                                  TaskConfig(kind="obstacle", steps=300), seed=11, trace=True)
        assert result.trace is not None
        payload = {"world": world.model_dump(mode="json", by_alias=True)}
        (job,) = store.create_jobs([NewJob(run.id, None, member.number, 0, 11, "robot",
                                           "transfer", payload)])
        store.lease("khepera-1", {"robot"}, 1)
        store.submit(job, "khepera-1", EvaluationResult(
            result.fitness, result.steps, result.bumped, 1.0, "robot",
            trace_to_dict(result.trace)))
    return job


@pytest.fixture(scope="session")
def finished_db(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    """A finished tiny run with one stored robot episode: (path, its job id)."""
    db = build_run_db(tmp_path_factory.mktemp("workbench") / "finished.sqlite")
    return db, add_stored_trace(db)


def digest(db: Path) -> str:
    """A hash of the database file and its WAL, if any (what 'untouched' means)."""
    h = hashlib.sha256()
    for p in (db, db.with_name(db.name + "-wal")):
        if p.exists():
            h.update(p.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope="session")
def live(tmp_path_factory: pytest.TempPathFactory,
         finished_db: tuple[Path, int]) -> Iterator[Live]:
    tmp = tmp_path_factory.mktemp("live")
    db, port = tmp / "live.sqlite", free_port()
    before = digest(finished_db[0])
    endpoint = f"tcp/127.0.0.1:{port}"
    run = start("run", str(TINY), "--workers", "1", "--port", str(port), "--db", str(db),
                "--generations", "1000", log=tmp / "run.log")
    ui = None
    try:
        wait_for(lambda: generations_done(db) >= 1, timeout=90)
        ui_port = free_port()
        ui = start("ui", str(db), str(finished_db[0]), "--port", str(ui_port), "--connect",
                   endpoint, "--save-dir", str(tmp / "networks"), "--token", TOKEN,
                   "--jobs", "1", log=tmp / "ui.log")
        url = f"http://127.0.0.1:{ui_port}"
        wait_for(lambda: _answers(url), timeout=60, every=0.2)
        yield Live(url, endpoint, db, finished_db[0], before, finished_db[1], tmp / "networks",
                   tmp / "ui.log")
    finally:
        if ui is not None:
            stop(ui)
        stop(run)


def _answers(url: str) -> bool:
    try:
        with urllib.request.urlopen(urllib.request.Request(url + "/api/runs", headers=LOGIN),
                                    timeout=2) as r:
            return bool(r.status == 200)
    except OSError:
        return False


def quiet_query(db: Path, sql: str, *params: Any) -> list[tuple[Any, ...]]:
    """Rows of ``sql`` on a database no writer has open, read ``immutable=1``: unlike a
    ``mode=ro`` read it leaves no ``-wal``/``-shm`` beside the file (which the tests check the
    workbench does not leave either)."""
    con = sqlite3.connect(f"file:{db}?mode=ro&immutable=1", uri=True)
    try:
        return con.execute(sql, params).fetchall()
    finally:
        con.close()


def get_json(url: str, headers: dict[str, str] | None = None) -> tuple[int, Any]:
    """(status, decoded body) of a GET, logged in (or with exactly ``headers``)."""
    req = urllib.request.Request(url, headers=LOGIN if headers is None else headers)
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def post_json(url: str, body: Any, raw: bytes | None = None,
              headers: dict[str, str] | None = None) -> tuple[int, Any]:
    """(status, decoded body) of a POST of ``body`` as JSON (or of ``raw`` bytes), logged in
    (or with exactly ``headers``)."""
    data = raw if raw is not None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, headers={"Content-Type": "application/json",
                                                          **LOGIN} if headers is None else headers)
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


@pytest.fixture(scope="session")
def browser() -> Iterator[Any]:
    """Headless Debian chromium under Playwright, or a skip saying what is missing."""
    if not CHROMIUM.exists() and shutil.which("chromium") is None:
        pytest.skip("no browser: /usr/bin/chromium is not installed (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("no browser driver: the playwright package is not installed")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


def log_in(page: Any, url: str, token: str = TOKEN) -> None:
    """Log ``page`` in as a person does: the login form, the token typed, Enter; back at the
    runs list, its tab holding the session's secret."""
    page.goto(f"{url}/login")
    page.fill("#token", token)
    page.press("#token", "Enter")
    page.wait_for_url(f"{url}/", timeout=30_000)


@pytest.fixture
def page(browser: Any, live: Live) -> Iterator[Any]:
    """A fresh page, logged in (``log_in``), that records every console error and uncaught
    exception in ``page.errors``."""
    context = browser.new_context(viewport={"width": 1400, "height": 1000},
                                  accept_downloads=True)
    pg = context.new_page()
    log_in(pg, live.url)
    pg.errors = []
    pg.on("console", lambda m: pg.errors.append(m.text) if m.type == "error" else None)
    pg.on("pageerror", lambda e: pg.errors.append(str(e)))
    try:
        yield pg
    finally:
        context.close()


def screenshot(element: Any, name: str | None = None) -> bytes:
    """A PNG of ``element``; with a ``name``, also saved as ``$ENS3_SCREENSHOTS/name`` if that
    is set (the README's live-run picture)."""
    png = bytes(element.screenshot())
    folder = os.environ.get(SCREENSHOTS)
    if folder and name:
        Path(folder).mkdir(parents=True, exist_ok=True)
        (Path(folder) / name).write_bytes(png)
    return png
