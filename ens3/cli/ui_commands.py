"""ens3 CLI: ``ens3 ui`` — the workbench in a browser (workbench/, docs/workbench.md)."""

from __future__ import annotations

import socket
from contextlib import ExitStack, closing
from pathlib import Path
from typing import Annotated

import typer

from ens3.common.errors import Ens3Error


def ui(
    dbs: Annotated[list[Path] | None, typer.Argument(metavar="DB", help="run databases")]
    = None,
    port: Annotated[int, typer.Option(min=0, max=65535, help="port (0: any free one)")] = 8080,
    host: Annotated[str, typer.Option(help="address to listen on (others reach it only if "
                                     "you give a non-loopback one)")] = "127.0.0.1",
    connect: Annotated[list[str] | None, typer.Option(
        "--connect", "-c", help="zenoh endpoint of live coordinators (status, steering)")] = None,
    zenoh_config: Annotated[Path | None, typer.Option("--zenoh-config",
                                                      help="zenoh config file (JSON5)")] = None,
    save_dir: Annotated[Path, typer.Option(help="where edited networks are saved")]
    = Path("networks"),
) -> None:
    """Serve the workbench: runs, live curves and steering, the network editor, the robot
    thinking. Databases are only read; edited networks are saved as new files."""
    import uvicorn

    from ens3.coordinator.store.sqlite import Store
    from ens3.workbench.app import Workbench, create_app
    from ens3.workbench.live import Live

    with ExitStack() as stack:
        listener = stack.enter_context(_listen(host, port))
        stores = [stack.enter_context(Store.open(db, readonly=True)) for db in dbs or []]
        live = stack.enter_context(closing(Live(connect, zenoh_config))) if connect else None
        shown = f"[{host}]" if ":" in host else host
        print(f"workbench: http://{shown}:{listener.getsockname()[1]}/ — {len(stores)} "
              f"database(s){', live from ' + ', '.join(connect) if connect else ''}; "
              "Ctrl-C stops it", flush=True)
        app = create_app(Workbench(stores, save_dir, live))
        config = uvicorn.Config(app, log_level="warning", timeout_graceful_shutdown=2)
        uvicorn.Server(config).run(sockets=[listener])


def _listen(host: str, port: int) -> socket.socket:
    """The listening socket, bound here so a taken port is one line, not a uvicorn log."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
        sock.listen(128)
    except (OSError, OverflowError) as exc:
        sock.close()
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise Ens3Error(f"--host/--port: cannot listen on {host}:{port}: {reason}") from None
    return sock


def register(app: typer.Typer) -> None:
    """Add ``ens3 ui`` to ``app``."""
    app.command()(ui)
