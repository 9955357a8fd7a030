"""ens3 CLI: the service — run, coordinator, worker, status, set, db.

Argument handling only: the run itself goes through ``ens3.coordinator.runner.coordinate``, the one
run path of ``ens3 run`` (inline or with local workers) and ``ens3 coordinator``.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
from datetime import datetime
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from ens3.cli.main import raise_interrupt, signals_handled
from ens3.common.errors import Ens3Error
from ens3.common.messages import DEFAULT_BATCH
from ens3.coordinator.client import query, send_changes, status_replies

if TYPE_CHECKING:
    from ens3.coordinator.dispatch.transport import Transport
    from ens3.coordinator.store.sqlite import Store

Connect = Annotated[list[str], typer.Option("--connect", "-c", help="zenoh endpoint, e.g. tcp/HOST:7447")]
ZenohConfig = Annotated[Path | None, typer.Option("--zenoh-config", help="zenoh config file (JSON5; `ens3 deploy init` makes them)")]
OptConnect = Annotated[list[str] | None, typer.Option("--connect", "-c", help="zenoh endpoint, e.g. tls/HOST:7447 (default: the --zenoh-config's)")]
Insecure = Annotated[bool, typer.Option("--insecure", help="allow listening off loopback without TLS and mutual authentication, or dialing a remote router in clear")]


def _endpoints(connect: list[str] | None, zenoh_config: Path | None,
               insecure: bool = False) -> list[str]:
    """The --connect endpoints; none is fine if the zenoh config names its own. Clear text
    to anything but this host is refused unless ``insecure`` (``check_exposure``)."""
    from ens3.deployment.exposure import check_exposure

    if not connect and zenoh_config is None:
        raise Ens3Error("need --connect ENDPOINT or --zenoh-config FILE")
    check_exposure([], zenoh_config, insecure, connect or ())
    return list(connect or [])


def _where(connect: list[str], zenoh_config: Path | None) -> str:
    return ", ".join(connect) or f"the endpoints of {zenoh_config}"


def run(
    experiment: Annotated[Path | None, typer.Argument(help="experiment TOML file")] = None,
    workers: Annotated[int, typer.Option("--workers", "-n", min=1, help="local worker processes")] = os.cpu_count() or 2,
    db: Annotated[Path | None, typer.Option(help="SQLite file (default: runs/NAME-TIME.sqlite)")] = None,
    seed: Annotated[int | None, typer.Option(min=0, help="run seed (default: the file's)")] = None,
    generations: Annotated[int | None, typer.Option(min=1)] = None,
    inline: Annotated[bool, typer.Option(help="evaluate in this process: no zenoh, no workers")] = False,
    port: Annotated[int, typer.Option(min=0, max=65535, help="loopback port (0: any free)")] = 0,
    resume: Annotated[Path | None, typer.Option(help="go on with the unfinished run in this DB")] = None,
    batch: Annotated[int, typer.Option(min=1, max=1024, help="jobs per lease: episodes a worker steps in lockstep")] = DEFAULT_BATCH,
) -> None:
    """Run an experiment: the coordinator on loopback plus local workers, the DB under runs/."""
    from ens3.coordinator.dispatch.transport import Transport
    from ens3.coordinator.runs import create_run, prepare, resumable_run
    from ens3.worker.pool import loopback_endpoint

    if resume is not None:
        _refuse_new_run_options(experiment, seed, generations)
        store = open_store(resume)
    else:
        if experiment is None:
            raise Ens3Error("need an EXPERIMENT file (or --resume DB)")
        prepared = prepare(experiment, seed)
        store = open_store(db or _default_db(prepared.experiment.name))
    with store:
        run_id = resumable_run(store) if resume else create_run(store, prepared, generations)
        transport = (Transport(inline=True) if inline else
                     Transport(listen=(loopback_endpoint(port),), local_workers=workers,
                               worker_batch=batch))
        _coordinate(store, run_id, transport)


def _default_db(name: str) -> Path:
    Path("runs").mkdir(exist_ok=True)
    return Path("runs") / f"{name}-{datetime.now():%Y%m%d-%H%M%S}.sqlite"


def open_store(path: Path, readonly: bool = False) -> Store:
    from ens3.coordinator.store.sqlite import Store

    return Store.open(path, readonly=readonly)


def _coordinate(store: Store, run_id: int, transport: Transport, linger: float = 0.0) -> None:
    """The run through the coordinator; SIGTERM acts as Ctrl-C while it goes on (the previous
    handler is back afterwards): the run is saved 'interrupted', a line says how to go on,
    exit 130. Then the one-paragraph summary."""
    from ens3.coordinator.runner import coordinate

    try:
        with signals_handled([signal.SIGTERM], raise_interrupt):
            coordinate(store, [run_id], transport, linger_s=linger, announce=_say)
    except KeyboardInterrupt:
        print(f"interrupted: run {run_id} is saved in {store.path}; go on with "
              f"`ens3 run --resume {store.path}` (or `ens3 coordinator --resume …`)",
              file=sys.stderr)
        raise typer.Exit(130) from None
    _summary(store, run_id)


def _say(line: str) -> None:
    print(line, flush=True)


def _summary(store: Store, run_id: int) -> None:
    info = store.run(run_id)
    last = store.last_generation(run_id)
    stats = (last.stats or {}) if last else {}
    print(f"run {run_id} {info.status}: {last.index + 1 if last else 0} generations, "
          f"best fitness {stats.get('best', float('nan')):.2f} (individual "
          f"{stats.get('best_individual')}, {stats.get('best_hidden')} hidden, "
          f"{stats.get('best_synapses')} synapses)")
    if (champion := store.champion(run_id)) is not None:  # [champion]: docs/experiment.md
        print(f"champion: individual {champion.number} ({champion.successes}/"
              f"{champion.episodes} validation episodes; ens3 export {store.path} champion)")
    print(f"database: {store.path}")


def coordinator(
    experiment: Annotated[Path | None, typer.Argument(help="experiment TOML (omit with --resume)")] = None,
    db: Annotated[Path | None, typer.Option(help="SQLite file")] = None,
    resume: Annotated[Path | None, typer.Option(help="resume the last run in this DB")] = None,
    listen: Annotated[list[str] | None, typer.Option(help="zenoh endpoint to listen on")] = None,
    connect: Annotated[list[str] | None, typer.Option("--connect", help="zenoh router to connect to")] = None,
    zenoh_config: ZenohConfig = None,
    seed: Annotated[int | None, typer.Option(min=0)] = None,
    generations: Annotated[int | None, typer.Option(min=1)] = None,
    linger: Annotated[float, typer.Option(min=0, help="after the last generation, serve open "
                                          "robot transfer jobs for up to this many seconds")] = 0.0,
    insecure: Insecure = False,
) -> None:
    """Run a coordinator alone; workers on any host join with `ens3 worker --connect`."""
    from ens3.coordinator.dispatch.transport import Transport
    from ens3.coordinator.runs import create_run, prepare, resumable_run
    from ens3.deployment.exposure import check_exposure

    if resume is not None:
        _refuse_new_run_options(experiment, seed, generations)
        path = resume
    elif experiment is None or db is None:
        raise Ens3Error("need EXPERIMENT and --db PATH (or --resume DB)")
    else:
        prepared, path = prepare(experiment, seed), db
    # a zenoh config listens where it says; without one a new run listens on loopback
    default = [] if zenoh_config else ["tcp/127.0.0.1:7447"]
    check_exposure(listen or default, zenoh_config, insecure, connect or ())
    transport = Transport(listen=tuple(listen or default), connect=tuple(connect or ()),
                          config_file=zenoh_config)
    with open_store(path) as store:
        run_id = resumable_run(store) if resume else create_run(store, prepared, generations)
        _coordinate(store, run_id, transport, linger)


def _refuse_new_run_options(experiment: Path | None, seed: int | None,
                            generations: int | None) -> None:
    if experiment is not None:
        raise Ens3Error("give an experiment file or --resume DB, not both")
    if seed is not None or generations is not None:
        raise Ens3Error("--seed and --generations are for a new run; a resumed run keeps "
                        "its own (change generations with `ens3 set generations=N`)")


def worker(
    connect: OptConnect = None,
    n: Annotated[int, typer.Option("-n", min=1, help="worker processes")] = 1,
    zenoh_config: ZenohConfig = None,
    batch: Annotated[int, typer.Option(min=1, max=1024, help="jobs per lease: episodes a worker steps in lockstep")] = DEFAULT_BATCH,
    insecure: Insecure = False,
) -> None:
    """Start N stateless sim workers serving whichever runs announce work."""
    from ens3.deployment.zenoh_config import make_config
    from ens3.worker.pool import spawn_workers, stop_workers

    endpoints = _endpoints(connect, zenoh_config, insecure)
    make_config(connect=endpoints, config_file=zenoh_config)  # fail here, not in N children
    stopping = threading.Event()
    with signals_handled([signal.SIGINT, signal.SIGTERM], lambda *_: stopping.set()):
        procs = spawn_workers(endpoints, zenoh_config, n, batch)
        print(f"{n} worker(s) connecting to {_where(endpoints, zenoh_config)}; Ctrl-C stops "
              "them", flush=True)
        try:
            while not stopping.wait(0.5) and any(p.is_alive() for p in procs):
                pass
        finally:
            stop_workers(procs)


def status(
    connect: OptConnect = None,
    run_key: Annotated[str | None, typer.Option("--run", help="run key (default: all runs)")] = None,
    as_json: Annotated[bool, typer.Option("--json")] = False,
    zenoh_config: ZenohConfig = None,
    insecure: Insecure = False,
) -> None:
    """Where a live run is: generation, stage, workers, jobs by state, best fitness, parameters."""
    endpoints = _endpoints(connect, zenoh_config, insecure)
    replies = status_replies(partial(query, endpoints, zenoh_config), run_key)
    if not replies:
        raise Ens3Error(f"no coordinator answered on {_where(endpoints, zenoh_config)}"
                        + (f" for run {run_key}" if run_key else ""))
    if as_json:
        print(json.dumps(replies if run_key is None and len(replies) > 1 else replies[0], indent=1))
        return
    for s in replies:
        _print_status(s)


def _print_status(s: dict[str, Any]) -> None:
    jobs = ", ".join(f"{k} {v}" for k, v in s["jobs"].items())
    best = "—" if s["best"] is None else f"{s['best']:.2f}"
    print(f"run {s['run']} ({s['name']}, {s['status']}) db {s['db']}")
    print(f"  generation {s['generation']} of {s['params']['generations']}, stage {s['stage']} "
          f"({s['world']}), best fitness {best}")
    print(f"  workers alive {len(s['workers'])}: {', '.join(s['workers']) or '—'}")
    print(f"  jobs: {jobs}")
    counters = ", ".join(f"{k} {v}" for k, v in sorted(s["counters"].items()) if v)
    print(f"  counters: {counters or '—'}")
    for section in ("variation", "selection"):
        vals = ", ".join(f"{k}={v}" for k, v in s["params"][section].items())
        print(f"  {section}: {vals}")
    own = s.get("stage_task") or {}  # a stage's weights replace the run's while it lasts
    task = {**s["params"]["task"], **own}
    print("  task: " + ", ".join(f"{k}={v}" + (" (stage)" if k in own else "")
                                 for k, v in task.items()))


def set_params(
    assignments: Annotated[list[str], typer.Argument(help="KEY=VALUE, e.g. selection.gamma=2")],
    connect: OptConnect = None,
    run_key: Annotated[str | None, typer.Option("--run", help="run key (needed if several runs)")] = None,
    zenoh_config: ZenohConfig = None,
    insecure: Insecure = False,
) -> None:
    """Change variation, selection or stage parameters of a live run (from the next generation)."""
    endpoints = _endpoints(connect, zenoh_config, insecure)
    reply = send_changes(partial(query, endpoints, zenoh_config), assignments, run_key,
                         _where(endpoints, zenoh_config))
    for k, v in reply.applied.items():
        print(f"{k} = {json.dumps(v)}  (from generation {reply.generation})")


def db_upgrade(db: Annotated[Path, typer.Argument(help="SQLite file")]) -> None:
    """Bring a lineage DB's schema up to date (the coordinator also does this at start)."""
    from ens3.coordinator.store.sqlite import upgrade_db

    if not db.is_file():
        raise Ens3Error(f"{db}: no such database")
    before, after = upgrade_db(db, check_poison=False)
    if before == after:
        print(f"{db}: schema already at revision {after}")
    else:
        print(f"{db}: schema upgraded from revision {before} to {after}")



def db_repair(db: Annotated[Path, typer.Argument(help="SQLite file")]) -> None:
    """Make a run poisoned by an older ens3 resumable: impossible results are dropped (their
    jobs run again), invalid live parameters go back to the experiment's values."""
    from ens3.coordinator.store.database import upgrade_db
    from ens3.coordinator.store.repair import repair

    upgrade_db(db, check_poison=False) if db.is_file() else None
    fixed = repair(db)
    for p in fixed:
        print(f"run {p.run_id}: {p.what}: {p.reason}: "
              + ("evaluation dropped, job pending again" if p.job_id is not None
                 else f"reset to {json.dumps(p.reset_to[2])}"))
    print(f"{db}: {len(fixed)} item(s) repaired" if fixed else f"{db}: nothing to repair")


def register(app: typer.Typer) -> None:
    """Add the service commands (and the ``db`` group) to ``app``."""
    app.command()(run)
    app.command()(coordinator)
    app.command()(worker)
    app.command()(status)
    app.command("set")(set_params)
    db_app = typer.Typer(help="The lineage database.", no_args_is_help=True)
    db_app.command("upgrade")(db_upgrade)
    db_app.command("repair")(db_repair)
    app.add_typer(db_app, name="db")
