"""ens3 CLI: transfer tests — queue champions for the robot, and compare sim with robot."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from ens3.cli.service_commands import (
    Insecure,
    OptConnect,
    ZenohConfig,
    _endpoints,
    _where,
    open_store,
)
from ens3.common import keys
from ens3.common.errors import Ens3Error
from ens3.common.messages import ControlReply, ControlRequest, TransferRequest, decode, encode
from ens3.coordinator.client import query
from ens3.coordinator.netref import find_individual, split_db_ref


def transfer(
    individual: Annotated[str, typer.Argument(help="DB:ID (or DB:best) of the individual to test")],
    connect: OptConnect = None,
    episodes: Annotated[int, typer.Option(min=1, max=100)] = 1,
    zenoh_config: ZenohConfig = None,
    insecure: Insecure = False,
) -> None:
    """Queue robot episodes for an individual of a live run (a robot-worker runs them)."""
    endpoints = _endpoints(connect, zenoh_config, insecure)  # the config's own endpoints will do
    db, number, run_key = _individual(individual)
    payload = encode(ControlRequest(transfer=TransferRequest(number=number, episodes=episodes)))
    replies = query(endpoints, zenoh_config, keys.control(run_key), payload)
    if not replies:
        raise Ens3Error(f"the coordinator of run {run_key} ({db}) did not answer on "
                        f"{_where(endpoints, zenoh_config)}: is it running?")
    reply = decode(ControlReply, replies[0])
    if not reply.ok:
        raise Ens3Error(f"rejected: {reply.error}")
    print(f"queued {len(reply.jobs)} robot job(s) for individual {number} of run {run_key}: "
          f"{', '.join(map(str, reply.jobs))}")


def _individual(ref: str) -> tuple[Path, int, str]:
    """(DB, individual number, run key) for ``DB:ID``, ``DB:RUN/ID`` or ``DB:best``."""
    parts = split_db_ref(ref)
    if parts is None:
        raise Ens3Error(f"{ref!r}: expected DB:ID, e.g. runs/x.sqlite:42 or runs/x.sqlite:best")
    path, who = parts
    with open_store(path, readonly=True) as store:
        run_id, ind = find_individual(store, who)
        return path, ind.number, str(store.run(run_id).experiment["key"])


def transfer_report_cmd(
    db: Annotated[Path, typer.Argument(help="SQLite file")],
    run: Annotated[int | None, typer.Option("--run", help="run id (default: the latest)")] = None,
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Sim vs robot fitness, steps and bumps for every individual tested on the robot, and
    which robot model the run was evolved with (a robot file's name and hash, or default)."""
    from ens3.common.robot import model_name
    from ens3.coordinator.reports import pick_run, transfer_report

    with open_store(db, readonly=True) as store:
        info = pick_run(store, run)
        rows = transfer_report(store, info.id)
        model = model_name(store.run(info.id).experiment.get("robot"))
    if as_json:
        print(json.dumps([{**_finite(r.to_dict()), "model": model} for r in rows], indent=1))
        return
    if not rows:
        print(f"run {info.id}: no individual has been tested on the robot yet (model: {model})")
        return
    table = Table(title=f"transfer tests, run {info.id} ({info.name}), evolved with model: "
                        f"{model}")
    for col in ("individual", "sim fitness", "robot fitness", "robot/sim", "sim steps",
                "robot steps", "sim bumps", "robot bumps"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(str(r.number), f"{r.sim_fitness:.1f}", f"{r.robot_fitness:.1f}",
                      f"{r.ratio:.2f}", f"{r.sim_steps:.0f}", f"{r.robot_steps:.0f}",
                      f"{r.sim_bumps}/{r.sim_episodes}", f"{r.robot_bumps}/{r.robot_episodes}")
    Console().print(table)


def _finite(d: dict[str, Any]) -> dict[str, Any]:
    """JSON has no NaN: an absent figure is null."""
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in d.items()}


def register(app: typer.Typer) -> None:
    """Add the transfer-test commands to ``app``."""
    app.command()(transfer)
    app.command("transfer-report")(transfer_report_cmd)
