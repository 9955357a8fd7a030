"""ens3 CLI: ``ens3 ui`` — the workbench in a browser (workbench/, docs/workbench.md)."""

from __future__ import annotations

import os
import socket
import sys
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
                                     "you give a non-loopback one: TLS needed then)")]
    = "127.0.0.1",
    connect: Annotated[list[str] | None, typer.Option(
        "--connect", "-c", help="zenoh endpoint of live coordinators (status, steering)")] = None,
    zenoh_config: Annotated[Path | None, typer.Option("--zenoh-config",
                                                      help="zenoh config file (JSON5)")] = None,
    save_dir: Annotated[Path, typer.Option(help="where edited networks are saved")]
    = Path("networks"),
    token: Annotated[str | None, typer.Option(
        help="login token, ≥ 128 bits (default: $ENS3_UI_TOKEN, else a fresh random one)")]
    = None,
    certfile: Annotated[Path | None, typer.Option(
        help="TLS certificate (PEM), e.g. DEPLOY/coordinator/coordinator.pem of `ens3 deploy`")]
    = None,
    keyfile: Annotated[Path | None, typer.Option(help="its private key (PEM)")] = None,
    insecure: Annotated[bool, typer.Option(
        help="listen off loopback without TLS (the token crosses the network in clear), or "
             "dial a remote coordinator (--connect) in clear")]
    = False,
    allow_host: Annotated[list[str] | None, typer.Option(
        "--allow-host", help="another name the workbench may be reached as (Host header)")]
    = None,
    jobs: Annotated[int | None, typer.Option(
        min=1, max=256, help="episode requests run at once (default: the cores)")] = None,
) -> None:
    """Serve the workbench: runs, live curves and steering, the network editor, the robot
    thinking. Databases are only read; edited networks are saved as new files. The printed URL
    logs in once, within a minute (a login code); then the login form takes the token."""
    import uvicorn

    from ens3.workbench.access import Database
    from ens3.workbench.app import Workbench, create_app
    from ens3.workbench.guard import Access, host_names
    from ens3.workbench.live import Live
    from ens3.workbench.login import TOKEN_ENV, check_token, new_token
    from ens3.workbench.work import Work

    tls = _tls(host, certfile, keyfile, insecure)
    if connect:
        from ens3.deployment.exposure import check_exposure

        check_exposure([], zenoh_config, insecure, connect)
    given = token if token is not None else os.environ.get(TOKEN_ENV)
    secret = check_token(given, "--token" if token is not None else TOKEN_ENV) if given \
        else new_token()
    with ExitStack() as stack:
        listener = stack.enter_context(_listen(host, port))
        bound = listener.getsockname()[1]
        databases = []
        for db in dbs or []:
            databases.append(Database(db))
            stack.callback(databases[-1].close)
        live = stack.enter_context(closing(Live(connect, zenoh_config))) if connect else None
        access = Access(secret, host_names(host, allow_host or [], _local_names()), bound,
                        tls is not None)
        app = create_app(Workbench(databases, save_dir, live, Work(jobs)), access)
        shown = f"[{host}]" if ":" in host else host
        scheme = "https" if tls else "http"
        code = app.codes.issue()  # the URL logs in once, within a minute: History keeps it
        print(f"workbench: {scheme}://{shown}:{bound}/login?code={code} — {len(databases)} "
              f"database(s){', live from ' + ', '.join(connect) if connect else ''}; "
              "Ctrl-C stops it", flush=True)
        token_is = f"the token of {'--token' if token is not None else TOKEN_ENV}" \
            if given else f"the token {secret}"
        print(f"workbench: the link logs in once, within a minute; then log in with {token_is}"
              " (scripts: Authorization: Bearer TOKEN)", flush=True)
        config = uvicorn.Config(app, log_level="warning", timeout_graceful_shutdown=2,
                                ssl_certfile=tls[0] if tls else None,
                                ssl_keyfile=tls[1] if tls else None)
        _load_tls(config)
        uvicorn.Server(config).run(sockets=[listener])


def _tls(host: str, certfile: Path | None, keyfile: Path | None,
         insecure: bool) -> tuple[str, str] | None:
    """The certificate and key to serve with, or None; refuse (one line) to listen off
    loopback in clear unless ``--insecure`` says so, loudly."""
    from ens3.workbench.guard import is_loopback

    if (certfile is None) != (keyfile is None):
        raise Ens3Error("--certfile and --keyfile go together")
    for f in (certfile, keyfile):
        if f is not None and not f.is_file():
            raise Ens3Error(f"{f}: no such file")
    if certfile is not None and keyfile is not None:
        return str(certfile), str(keyfile)
    if is_loopback(host):
        return None
    if not insecure:
        raise Ens3Error(f"--host {host}: listening off loopback needs TLS (--certfile/--keyfile, "
                        "e.g. the coordinator certificate of `ens3 deploy init`), or --insecure "
                        "to send the login token in clear")
    print(f"ens3: WARNING: --insecure: the workbench listens on {host} without TLS — anyone "
          "on the network path can read the login token and the cookie, then read every "
          "database and steer the runs", file=sys.stderr, flush=True)
    return None


def _load_tls(config: object) -> None:
    """Load the certificate now, so a bad one is one line, not a uvicorn traceback."""
    import ssl

    try:
        config.load()  # type: ignore[attr-defined]
    except (ssl.SSLError, OSError, ValueError) as exc:
        raise Ens3Error(f"--certfile/--keyfile: cannot use them: {exc}") from None


def _local_names() -> list[str]:
    """This machine's names and addresses (what a Host header may say off loopback)."""
    names = {socket.gethostname(), socket.getfqdn()}
    try:
        for info in socket.getaddrinfo(socket.gethostname(), None):
            names.add(str(info[4][0]))
    except OSError:
        pass
    return sorted(names)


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
