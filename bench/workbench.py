"""How fast the workbench's pages load on a 1,000,000-individual database.

    .venv/bin/python bench/workbench.py [--individuals 1000000] [--generations 10000] [--repeat 7]
    .venv/bin/python bench/workbench.py --smoke      # a tiny size: 2,000 individuals, 2 loads

Builds the synthetic lineage database of ``bench/lineage.py`` (its ``build``: 10,000
generations of 100, one line of descent 10,000 deep) and, as the baseline, the same generator
at 1 % of the size (10,000 individuals, 100 generations); serves both read-only from one
workbench (the app of ``ens3 ui``, under uvicorn on a loopback port, in this process, logged
in as a script is: ``Authorization: Bearer TOKEN``); then times, best and median of several
loads:

* over HTTP: the runs list (``/api/runs``: both files), a run page (its HTML and the JSON it
  loads: all 10,000 curve points, the population, stages, changes), the individual page of the
  deepest individual (its genome and its 10,000-step ancestry with fitness);
* in headless Chromium, when there is one: the runs list and the run page, from navigation to
  the page saying it is ready (tables filled, curves drawn);
* the price of running each page's episode in its own child process (``work.Work``: killed
  when its client leaves): a 300-step episode over HTTP beside the same episode computed in
  this process (``episodes.think``).

The goal (issue 12) is < 1 s for the runs list and a run page on the big file; it is printed,
never asserted.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import socket
import statistics
import sys
import tempfile
import threading
import time
import urllib.request
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import uvicorn

from ens3.common.world import load_world
from ens3.workbench import episodes
from ens3.workbench.access import Database
from ens3.workbench.app import Workbench, create_app
from ens3.workbench.guard import Access
from ens3.workbench.login import new_token
from ens3.workbench.work import Work

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--no-sandbox", "--headless", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]


def _lineage_bench() -> Any:
    """bench/lineage.py as a module (bench/ is not a package)."""
    spec = importlib.util.spec_from_file_location("lineage_bench",
                                                  Path(__file__).with_name("lineage.py"))
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


TOKEN = new_token()
LOGIN = {"Authorization": f"Bearer {TOKEN}"}


@contextmanager
def serving(dbs: list[Path]) -> Iterator[str]:
    """The workbench app over ``dbs`` on a free loopback port; its base URL."""
    with ExitStack() as stack:
        databases = [Database(db) for db in dbs]
        for d in databases:
            stack.callback(d.close)
        sock = stack.enter_context(socket.socket())
        sock.bind(("127.0.0.1", 0))
        sock.listen(64)
        access = Access(TOKEN, frozenset({"127.0.0.1"}), sock.getsockname()[1])
        # no episode is run here: the fork server's warm-up would only steal the timed core
        app = create_app(Workbench(databases, Path("."), work=Work(prestart=False)), access)
        server = uvicorn.Server(uvicorn.Config(app, log_level="warning"))
        thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
        thread.start()
        while not server.started:
            time.sleep(0.05)
        try:
            yield f"http://127.0.0.1:{sock.getsockname()[1]}"
        finally:
            server.should_exit = True
            thread.join(10)


def timed(fn: Callable[[], Any], repeat: int) -> tuple[float, float]:
    """(best, median) wall time in ms over ``repeat`` calls after one warm-up."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000)
    return min(times), statistics.median(times)


def fetch(*urls: str) -> Callable[[], int]:
    def load() -> int:
        size = 0
        for url in urls:
            with urllib.request.urlopen(urllib.request.Request(url, headers=LOGIN),
                                        timeout=60) as r:
                size += len(r.read())
        return size
    return load


def http_rows(url: str, big: int, small: int, deepest: dict[int, int],
              repeat: int) -> list[tuple[str, tuple[float, float], tuple[float, float]]]:
    """(what, big file's times, baseline file's times) for each HTTP load."""
    def page(db: int) -> Callable[[], int]:
        return fetch(f"{url}/runs/{db}/1", f"{url}/api/runs/{db}/1")

    def individual(db: int) -> Callable[[], int]:
        return fetch(f"{url}/runs/{db}/1/individuals/{deepest[db]}",
                     f"{url}/api/runs/{db}/1/individuals/{deepest[db]}")

    runs = timed(fetch(f"{url}/api/runs"), repeat)
    return [("runs list (both files: one request)", runs, runs),
            ("run page: HTML + its JSON", timed(page(big), repeat), timed(page(small), repeat)),
            ("individual page of the deepest: HTML + JSON", timed(individual(big), repeat),
             timed(individual(small), repeat))]


def browser_rows(url: str, big: int, small: int,
                 repeat: int) -> list[tuple[str, tuple[float, float], tuple[float, float]]]:
    """The same pages in headless Chromium, from navigation to ``body[data-ready]``."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(f"{url}/login")  # the login, as a person does: the session for every load
        page.fill("#token", TOKEN)
        with page.expect_navigation(url=f"{url}/"):
            page.press("#token", "Enter")

        def load(path: str) -> Callable[[], None]:
            def go() -> None:
                page.goto(url + path)
                page.wait_for_selector("body[data-ready]", timeout=60_000)
            return go

        runs = timed(load("/"), repeat)
        rows = [("browser: runs list, until ready", runs, runs),
                ("browser: run page, until drawn", timed(load(f"/runs/{big}/1"), repeat),
                 timed(load(f"/runs/{small}/1"), repeat))]
        browser.close()
    return rows


def episode_row(url: str, repeat: int) -> tuple[float, float]:
    """(best ms over HTTP, best ms in this process) of one 300-step episode of a small net."""
    genome = {"format": "ens3.network/1", "inputs": 8, "outputs": 2,
              "neurons": [{"id": 8, "bias": 0.1}, {"id": 9, "bias": 0.1}],
              "synapses": [{"source": s, "target": t, "weight": 0.3 * (-1) ** s}
                           for s in range(8) for t in (8, 9)]}
    body = {"genome": genome, "world": "open_arena", "seed": 1, "steps": 300}
    data = json.dumps(body).encode()

    def over_http() -> None:
        req = urllib.request.Request(f"{url}/api/episode", data=data,
                                     headers={"Content-Type": "application/json", **LOGIN})
        with urllib.request.urlopen(req, timeout=120) as r:
            r.read()

    def here() -> None:
        episodes.think(episodes.EpisodeRequest.model_validate(body), load_world("open_arena"))
    return timed(over_http, repeat)[0], timed(here, repeat)[0]


def report(rows: list[tuple[str, tuple[float, float], tuple[float, float]]]) -> None:
    print(f"  {'load':46s} {'1M best':>9s} {'median':>8s} {'10k best':>9s} {'median':>8s} "
          f"{'ratio':>6s}")
    for what, (b, bm), (s, sm) in rows:
        print(f"  {what:46s} {b:9.1f} {bm:8.1f} {s:9.1f} {sm:8.1f} {b / s:6.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--individuals", type=int, default=1_000_000)
    ap.add_argument("--generations", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--smoke", action="store_true",
                    help="a tiny size (2,000 individuals, 200 generations, 2 loads)")
    args = ap.parse_args()
    if args.smoke:
        args.individuals, args.generations, args.repeat = 2_000, 200, 2
    lineage = _lineage_bench()
    with tempfile.TemporaryDirectory() as tmp:
        big, small = Path(tmp) / "big.sqlite", Path(tmp) / "small.sqlite"
        t0 = time.perf_counter()
        lineage.build(big, args.individuals, args.generations)
        lineage.build(small, args.individuals // 100, args.generations // 100)
        print(f"built in {time.perf_counter() - t0:.1f} s: {args.individuals} individuals "
              f"({big.stat().st_size / 1e6:.0f} MB) and {args.individuals // 100} (baseline)")
        per_gen = args.individuals // args.generations
        deepest = {0: (args.generations - 1) * per_gen,
                   1: (args.generations // 100 - 1) * per_gen}
        with serving([big, small]) as url:
            rows = http_rows(url, 0, 1, deepest, args.repeat)
            if CHROMIUM.exists():
                rows += browser_rows(url, 0, 1, args.repeat)
            else:
                print("no /usr/bin/chromium: browser loads not measured", file=sys.stderr)
            child, here = episode_row(url, args.repeat)
    print("times in ms; ratio = 1M file / 10k file")
    report(rows)
    print(f"  episode of 300 steps: over HTTP in a child process {child:.1f} ms best, in this "
          f"process {here:.1f} ms best: ratio {child / here:.1f}")
    for what, (best, _), _ in rows:
        if what.startswith(("runs list", "run page", "browser")):
            verdict = "met" if best < 1000 else "MISSED"
            print(f"goal: {what} < 1 s on 1,000,000 individuals: {verdict} ({best:.0f} ms)")


if __name__ == "__main__":
    main()
