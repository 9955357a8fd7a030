"""ens3 CLI: campaign (arms × seeds, one coordinator, one DB) and compare (the report)."""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from ens3.cli.main import raise_interrupt, signals_handled
from ens3.cli.service_commands import Insecure, ZenohConfig, open_store
from ens3.common.errors import Ens3Error
from ens3.coordinator.watch import Watch

if TYPE_CHECKING:
    from ens3.common.campaign import Campaign
    from ens3.coordinator.campaign import Cell, PreRegistration, Slot
    from ens3.coordinator.dispatch.transport import Transport
    from ens3.coordinator.evolution import GenerationReport
    from ens3.coordinator.watch import RunView


def campaign(
    campaign_file: Annotated[Path, typer.Argument(help="campaign TOML file")],
    workers: Annotated[int, typer.Option("--workers", "-n", min=0, max=256,
                                         help="local worker processes (0: only remote ones)")]
    = os.cpu_count() or 2,
    db: Annotated[Path | None, typer.Option(help="SQLite file (default: runs/NAME.sqlite)")]
    = None,
    resume: Annotated[bool, typer.Option(help="go on with the campaign already in the DB")]
    = False,
    listen: Annotated[list[str] | None, typer.Option(help="zenoh endpoint to listen on "
                                                     "(default: a free loopback port)")] = None,
    concurrent: Annotated[int | None, typer.Option(min=1, max=256,
                                                   help="runs at a time (default: the file's)")]
    = None,
    zenoh_config: ZenohConfig = None,
    insecure: Insecure = False,
    preregister: Annotated[bool, typer.Option(
        help="only store the pre-registration (file hash and seeds) in the DB; the "
             "same command without it runs the campaign")] = False,
) -> None:
    """Run every arm × seed of a campaign into one DB: one coordinator, several runs at once."""
    # Everything is checked before anything is stored: the campaign file, every arm's
    # experiment, world and module files, and (read-only) that the DB agrees with the file;
    # any problem is one line and leaves the DB as it was.
    try:
        _campaign(campaign_file, workers, db, resume, listen, concurrent, zenoh_config, insecure,
                  preregister)
    except Ens3Error as exc:
        raise Ens3Error(f"campaign: {exc}") from None


def _campaign(campaign_file: Path, workers: int, db: Path | None, resume: bool,
              listen: list[str] | None, concurrent: int | None, zenoh_config: Path | None,
              insecure: bool, preregister: bool = False) -> None:
    from ens3.common.campaign import load_campaign
    from ens3.coordinator.campaign import pre_registration, read_cells
    from ens3.coordinator.store.database import exclusive_use

    spec = load_campaign(campaign_file)
    if concurrent is not None:
        spec = spec.model_copy(update={"concurrent": concurrent})
    cells = read_cells(campaign_file, spec)
    registration = pre_registration(campaign_file, spec)
    path = db or Path("runs") / f"{spec.name}.sqlite"
    with ExitStack() as held:  # the DB is ours until the end: no second campaign drives it
        existed = path.is_file()
        if existed:
            held.enter_context(exclusive_use(path, "campaign"))
        todo, run_ids = _plan(path, campaign_file, cells, resume, registration)
        if preregister:
            if not existed:
                path.parent.mkdir(parents=True, exist_ok=True)
            with open_store(path) as store:
                if not existed:
                    held.enter_context(exclusive_use(path, "campaign"))
                _pre_register(store, registration, already=True)
            return
        if not todo:
            print(f"campaign {spec.name}: all {len(cells)} runs already finished; db {path}")
            return
        lock = None if existed else partial(held.enter_context, exclusive_use(path, "campaign"))
        transport = _transport(workers, listen, zenoh_config, insecure)
        _drive(_Todo(campaign_file, spec, cells, path, todo, run_ids, registration), lock,
               transport)


@dataclass(frozen=True)
class _Todo:
    """A campaign read and checked against its DB: what is left to run."""

    file: Path
    spec: Campaign
    cells: list[Cell]
    path: Path
    todo: list[Cell]
    run_ids: dict[Slot, int]
    registration: PreRegistration


def _transport(workers: int, listen: list[str] | None, zenoh_config: Path | None,
               insecure: bool) -> Transport:
    """The campaign's zenoh transport: --listen (default a free loopback port) or the zenoh
    config's endpoints, with ``workers`` local workers; exposure checked."""
    from ens3.coordinator.dispatch.transport import Transport
    from ens3.deployment.exposure import check_exposure
    from ens3.worker.pool import loopback_endpoint

    if zenoh_config is not None and workers:
        raise Ens3Error("--workers N starts local workers on loopback; with --zenoh-config "
                        "give --workers 0 and start workers with `ens3 worker --zenoh-config`")
    endpoints = listen or ([] if zenoh_config else [loopback_endpoint()])
    check_exposure(endpoints, zenoh_config, insecure)
    return Transport(listen=tuple(endpoints), config_file=zenoh_config, local_workers=workers)


def _drive(t: _Todo, lock: Callable[[], None] | None, transport: Transport) -> None:
    """The campaign's runs through the one run path, ``spec.concurrent`` at a time."""
    from ens3.coordinator.campaign import runs_to_drive
    from ens3.coordinator.dispatch.transport import open_transport
    from ens3.coordinator.local import LOCAL_WORK
    from ens3.coordinator.runner import coordinate

    spec, endpoints = t.spec, list(transport.listen)
    # from here on SIGTERM is Ctrl-C: the DB is touched, workers are started, all is undone
    with signals_handled([signal.SIGTERM], raise_interrupt), ExitStack() as stack:
        try:
            link = open_transport(stack, transport, LOCAL_WORK)  # a port in use: no DB made
            t.path.parent.mkdir(parents=True, exist_ok=True)
            store = stack.enter_context(open_store(t.path))
            if lock is not None:  # a new DB: ours from its creation
                lock()
            _pre_register(store, t.registration)
            progress = CampaignProgress(len(t.cells), len(t.cells) - len(t.todo))
            where = ", ".join(endpoints) or f"the endpoints of {transport.config_file}"
            print(f"campaign {spec.name}: {len(spec.arms)} arms × {len(spec.seed_list)} seeds, "
                  f"{len(t.todo)} runs to go, {spec.concurrent} at a time; db {t.path}; "
                  f"listening on {where}", flush=True)
            if not transport.local_workers:
                print("no local workers (--workers 0): start them with `ens3 worker --connect "
                      f"{endpoints[0] if endpoints else 'ENDPOINT'}`", flush=True)
            coordinate(store, runs_to_drive(store, t.todo, t.run_ids), link,
                       concurrent=spec.concurrent, watch=progress)
        except KeyboardInterrupt:
            stack.close()  # the workers and the session, before saying it is over
            if t.path.exists():
                print(f"interrupted: campaign {spec.name} is saved in {t.path}; go on with "
                      f"`ens3 campaign {t.file} --db {t.path} --resume`", file=sys.stderr)
            else:
                print(f"interrupted before campaign {spec.name} started: nothing stored",
                      file=sys.stderr)
            raise typer.Exit(130) from None
    print(f"campaign {spec.name}: all {len(t.cells)} runs finished; db {t.path}")


def _pre_register(store: Any, reg: PreRegistration, already: bool = False) -> None:
    """The campaign's file hash, text and seeds into the DB before its first run (a resumed
    campaign has them already, checked by ``_plan``; ``already``: say so)."""
    if store.registration(reg.name) is None:
        store.register_campaign(reg.name, reg.sha256, reg.text, reg.seeds, reg.arms)
        print(f"campaign {reg.name}: pre-registered (sha256 {reg.sha256}, seeds "
              f"{' '.join(map(str, reg.seeds))}); db {store.path}", flush=True)
    elif already:
        print(f"campaign {reg.name}: already pre-registered in {store.path} (sha256 "
              f"{reg.sha256})", flush=True)


def _plan(path: Path, campaign_file: Path, cells: list[Any], resume: bool,
          registration: PreRegistration) -> tuple[list[Any], dict[Any, int]]:
    """What is left to run, decided on the DB opened read-only (nothing written, no file made
    if it is refused)."""
    from ens3.coordinator.campaign import check_registered, plan
    from ens3.coordinator.store.database import current_revision

    if path.exists() and not path.is_file():
        raise Ens3Error(f"{path}: not a file")
    if not path.exists() or current_revision(path) is None:  # none, or made and left empty
        if resume and not path.exists():
            raise Ens3Error(f"{path}: no such database to resume")
        return cells, {}
    with open_store(path, readonly=True) as store:
        # the pre-registration first: it is what a changed file breaks first
        check_registered(store.registration(registration.name), registration, path)
        return plan(store, campaign_file, cells, resume)


class CampaignProgress(Watch):
    """One display for the whole campaign (a ``coordinator.watch.Watch``'s hooks): a line per
    run generation, a count of runs done."""

    def __init__(self, total_runs: int, done: int = 0):
        self.total, self.done = total_runs, done
        self._lock = threading.Lock()

    def generation(self, coord: RunView, r: GenerationReport) -> None:
        s, label = r.stats, coord.label
        with self._lock:
            print(f"[{self.done}/{self.total} runs done] {label:<24} gen {r.generation:>4} "
                  f"stage {r.stage} n={s['size']:<3} best {s['best']:9.2f} mean {s['mean']:9.2f} "
                  f"net {s['best_hidden']}h/{s['best_synapses']}s", flush=True)

    def run_done(self, coord: RunView) -> None:
        label = coord.label
        with self._lock:
            self.done += 1
            print(f"[{self.done}/{self.total} runs done] {label} finished (run {coord.run_id})",
                  flush=True)


def compare(
    db: Annotated[Path, typer.Argument(help="campaign DB (made by `ens3 campaign`)")],
    out: Annotated[Path, typer.Option("-o", "--out", help="directory for report.md and figures")],
    as_json: Annotated[bool, typer.Option("--json", help="also print the summary as JSON")]
    = False,
    retest: Annotated[bool, typer.Option(help="re-test champions in the held-out worlds")]
    = True,
    threshold: Annotated[float | None, typer.Option(
        help="best fitness that counts as solved (default: the campaign file's)")] = None,
    campaign_name: Annotated[str | None, typer.Option(
        "--campaign", help="which campaign, if the DB holds several")] = None,
    suite: Annotated[list[Path] | None, typer.Option(
        "--suite", help="also judge every champion on this suite file (repeatable)")] = None,
    interim: Annotated[bool, typer.Option(
        help="an interim look at a campaign not finished: only its finished runs, and no "
             "sealed suite of the campaign consulted (they stay for the final report)")]
    = False,
) -> None:
    """Compare a campaign's arms: pass rates on suites with intervals, curves, budget to
    threshold on a fixed re-evaluation, held-out re-tests, Fisher and U tests (Holm)."""
    try:
        _compare(db, out, as_json, retest, threshold, campaign_name, suite or [], interim)
    except Ens3Error as exc:
        raise Ens3Error(f"compare: {exc}") from None


def _compare(db: Path, out: Path, as_json: bool, retest: bool, threshold: float | None,
             campaign_name: str | None, suites: list[Path], interim: bool = False) -> None:
    import json
    import math

    from ens3.analysis.compare import (
        judge_suites,
        load_runs,
        preregistration,
        reevaluate,
        summarise,
    )
    from ens3.analysis.compare import retest as run_retest
    from ens3.analysis.comparereport import champions_figure, curves_figure, report_markdown

    if threshold is not None and not math.isfinite(threshold):
        raise Ens3Error(f"--threshold: must be a finite number, got {threshold}")
    if out.exists() and not out.is_dir():
        raise Ens3Error(f"{out}: exists and is not a directory")
    runs, tag, records = load_runs(db, campaign_name)
    if threshold is not None:
        tag = {**tag, "threshold": threshold}
    if interim:
        runs, tag = _interim(runs, tag)
    out.mkdir(parents=True, exist_ok=True)
    judged = {}
    if retest:  # every re-run on this machine's simulator: held-out, fixed best, suites
        run_retest(db, runs, records, tag)
        reevaluate(db, runs, records, tag)
        judged = judge_suites(db, runs, records, tag, suites)
    elif suites:
        raise Ens3Error("--suite: judging champions on a suite re-runs them; drop --no-retest")
    summary = {**summarise(runs, tag, records, judged),
               "preregistration": preregistration(db, tag["name"])}
    figures = ["curves.png", "champions.png"]
    curves_figure(runs, summary, out / figures[0])
    champions_figure(runs, summary, out / figures[1])
    if interim:
        summary["interim"] = True
    command = f"ens3 compare {db} -o {out}" + (" --interim" if interim else "")
    (out / "report.md").write_text(report_markdown(summary, figures, command))
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    unfinished = sum(r.status != "finished" for r in runs)
    if as_json:
        print(json.dumps(summary, indent=1))
    else:
        print(f"{out / 'report.md'}: {len(runs)} runs in {len(summary['arms'])} arms")
    if unfinished:
        print(f"ens3: compare: {unfinished} of {len(runs)} runs not finished (still running or "
              "interrupted): counted with their last completed generation", file=sys.stderr)


def _interim(runs: list[Any], tag: dict[str, Any]) -> tuple[list[Any], dict[str, Any]]:
    """An interim look: the seeds every arm has finished (so the arms stay on the same seeds),
    and the campaign's sealed suites left out (a peek would spend them before the final
    report)."""
    from ens3.common.suite import load_suite

    arms = {r.arm for r in runs}
    finished = {(r.arm, r.seed) for r in runs if r.status == "finished"}
    seeds = {s for _, s in finished if all((a, s) in finished for a in arms)}
    done = [r for r in runs if r.seed in seeds]
    if not done:
        raise Ens3Error("--interim: no seed has finished in every arm yet")
    kept = [ref for ref in tag.get("suites") or []
            if isinstance(ref, dict) and isinstance(ref.get("path"), str)
            and not load_suite(ref["path"]).sealed]
    return done, {**tag, "suites": kept}


def register(app: typer.Typer) -> None:
    """Add the campaign commands to ``app``."""
    app.command()(campaign)
    app.command()(compare)
