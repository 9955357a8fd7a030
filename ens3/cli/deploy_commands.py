"""ens3 CLI: deployment credentials — deploy init, add-worker, add-operator, revoke."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ens3.common.errors import Ens3Error

Dir = Annotated[Path, typer.Argument(help="deployment directory")]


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
) -> None:
    """A new worker identity; the coordinator's access control names it (restart it)."""
    _add(root, name, "robot-worker" if robot else "worker")


def add_operator(root: Dir, name: Annotated[str, typer.Argument()]) -> None:
    """A new operator identity (may `ens3 set` and `ens3 transfer`)."""
    _add(root, name, "operator")


def _add(root: Path, name: str, role: str) -> None:
    from ens3.deployment import plan as deployment

    path = deployment.add(root, name, role)
    print(f"{path}/zenoh.json5")
    print(f"{root}/coordinator/zenoh.json5 rewritten: copy it to the coordinator and restart it")


def revoke(root: Dir, name: Annotated[str, typer.Argument()]) -> None:
    """Remove an identity: the coordinator's access control denies it from its next start."""
    from ens3.deployment import plan as deployment

    if not (root / "deploy.json").is_file():
        raise Ens3Error(f"{root}: not a deployment made by `ens3 deploy init`")
    cn = deployment.revoke(root, name)
    print(f"revoked {cn}; {root}/coordinator/zenoh.json5 rewritten: copy it to the "
          "coordinator and restart it")


def register(app: typer.Typer) -> None:
    """Add the ``deploy`` group to ``app``."""
    deploy_app = typer.Typer(help="Credentials and zenoh configs for a coordinator, workers "
                                  "and operators on several hosts (docs/deploy.md).",
                             no_args_is_help=True)
    deploy_app.command("init")(init)
    deploy_app.command("add-worker")(add_worker)
    deploy_app.command("add-operator")(add_operator)
    deploy_app.command("revoke")(revoke)
    app.add_typer(deploy_app, name="deploy")
