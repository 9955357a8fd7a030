"""ens3 CLI: deployment credentials — deploy init, add-worker, add-operator, add-router,
revoke — and ``ens3 router``, one router of a deployment's mesh."""

from __future__ import annotations

import signal
import threading
from pathlib import Path
from typing import Annotated

import typer

from ens3.common.errors import Ens3Error

Dir = Annotated[Path, typer.Argument(help="deployment directory")]
Via = Annotated[str | None, typer.Option(help="the router it connects to (`add-router`); "
                                              "default: the coordinator")]


def _names(value: str) -> list[str]:
    return [n.strip() for n in value.split(",") if n.strip()]


def init(
    root: Dir,
    coordinator: Annotated[str, typer.Option(help="HOST[,HOST…]: names or addresses workers "
                                                  "and operators dial")],
    port: Annotated[int, typer.Option(min=1, max=65535)] = 7447,
    workers: Annotated[str, typer.Option(help="worker names, comma-separated")] = "worker1",
    robot_workers: Annotated[str, typer.Option(help="robot-worker names")] = "",
    operators: Annotated[str, typer.Option(help="operator names")] = "operator",
) -> None:
    """A CA, the coordinator's certificate, one per identity, and a zenoh config per role."""
    from ens3.deployment import plan as deployment

    made = deployment.init(root, _names(coordinator), port, _names(workers),
                           _names(robot_workers), _names(operators))
    for path in made:
        print(f"{path}/zenoh.json5")
    print(f"{root}/ca/ca.key is the CA's key: keep it here, copy only the role directories")


def add_worker(
    root: Dir, name: Annotated[str, typer.Argument(help="the new worker's name")],
    robot: Annotated[bool, typer.Option(help="a robot-worker")] = False,
    via: Via = None,
) -> None:
    """A new worker identity; the coordinator's access control names it (restart it)."""
    _add(root, name, "robot-worker" if robot else "worker", via)


def add_operator(root: Dir, name: Annotated[str, typer.Argument()], via: Via = None) -> None:
    """A new operator identity (may `ens3 set` and `ens3 transfer`)."""
    _add(root, name, "operator", via)


def add_router(
    root: Dir, name: Annotated[str, typer.Argument(help="the new router's name")],
    host: Annotated[str, typer.Option(help="HOST[,HOST…]: names or addresses it is dialed "
                                           "at")],
    upstream: Annotated[str, typer.Option(help="what it dials: `coordinator` or a router "
                                               "made before")] = "coordinator",
    port: Annotated[int, typer.Option(min=1, max=65535)] = 7447,
) -> None:
    """A router for another site: hosts there attach to it with `add-worker --via NAME`."""
    from ens3.deployment import plan as deployment

    path = deployment.add_router(root, name, _names(host), upstream, port)
    print(f"{path}/zenoh.json5  (run it there: ens3 router --zenoh-config zenoh.json5)")
    _rewritten(root)


def _add(root: Path, name: str, role: str, via: str | None = None) -> None:
    from ens3.deployment import plan as deployment

    path = deployment.add(root, name, role, via)
    print(f"{path}/zenoh.json5")
    _rewritten(root)


def _rewritten(root: Path) -> None:
    routers = "" if not (root / "routers").is_dir() else " and routers/*/zenoh.json5"
    print(f"{root}/coordinator/zenoh.json5{routers} rewritten: copy each to its host and "
          "restart it")


def revoke(root: Dir, name: Annotated[str, typer.Argument()]) -> None:
    """Remove an identity: a running coordinator refuses it within seconds (it watches
    coordinator/revoked.txt), the access control denies it from its next start."""
    from ens3.deployment import plan as deployment

    if not (root / "deploy.json").is_file():
        raise Ens3Error(f"{root}: not a deployment made by `ens3 deploy init`")
    cn = deployment.revoke(root, name)
    print(f"revoked {cn}: a coordinator running on {root}/coordinator/zenoh.json5 refuses it "
          f"within seconds (elsewhere, copy {root}/coordinator/revoked.txt beside its "
          "zenoh.json5); the zenoh.json5 rewritten denies it from the next start")


def router(
    zenoh_config: Annotated[Path, typer.Option(help="a router's config "
                                                    "(DIR/routers/NAME/zenoh.json5)")],
    listen: Annotated[list[str] | None, typer.Option(help="zenoh endpoint to listen on "
                                                          "(replaces the config's)")] = None,
    connect: Annotated[list[str] | None, typer.Option(help="router to dial (replaces the "
                                                           "config's)")] = None,
    insecure: Annotated[bool, typer.Option(help="allow listening off loopback or dialing "
                                                "in clear")] = False,
) -> None:
    """Run one zenoh router of a deployment's mesh until Ctrl-C (no zenohd needed)."""
    from ens3.cli.main import signals_handled
    from ens3.deployment.exposure import check_exposure
    from ens3.deployment.router import serve

    check_exposure(listen or [], zenoh_config, insecure, connect or ())
    stop = threading.Event()
    with signals_handled([signal.SIGINT, signal.SIGTERM], lambda *_: stop.set()):
        print(f"routing with {zenoh_config}; Ctrl-C stops it", flush=True)
        serve(zenoh_config, stop, listen, connect)


def register(app: typer.Typer) -> None:
    """Add the ``deploy`` group to ``app``."""
    deploy_app = typer.Typer(help="Credentials and zenoh configs for a coordinator, workers "
                                  "and operators on several hosts (docs/deploy.md).",
                             no_args_is_help=True)
    deploy_app.command("init")(init)
    deploy_app.command("add-worker")(add_worker)
    deploy_app.command("add-operator")(add_operator)
    deploy_app.command("add-router")(add_router)
    deploy_app.command("revoke")(revoke)
    app.add_typer(deploy_app, name="deploy")
    app.command("router")(router)
