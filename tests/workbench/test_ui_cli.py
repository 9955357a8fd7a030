"""`ens3 ui` refuses what it cannot serve with one line and exit code 2, before listening; off
loopback it wants TLS or says loudly that it has none.

The refusals run in-process (``ens3.cli.main.main`` with its argv): the same entry point as
the console script, without the start-up cost of a child process. What serves runs as a real
child process."""

from __future__ import annotations

import http.client
import re
import socket
import ssl
import subprocess
import sys
from pathlib import Path
from urllib.parse import urlencode

import pytest

from ens3.cli.main import main
from tests.integration.helpers import ENS3, ens3, free_port, stop, wait_for
from tests.workbench.conftest import TOKEN


def _ens3(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    """(exit code, stderr) of ``ens3 ARGS``."""
    argv = sys.argv
    sys.argv = ["ens3", *args]
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    finally:
        sys.argv = argv
    return code, capsys.readouterr().err


def test_a_missing_or_foreign_database_is_one_line(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """A database that is not there, or a file that is not an ens3 database (left as it was)."""
    code, err = _ens3(capsys, "ui", str(tmp_path / "nope.sqlite"), "--port", "0")
    assert code == 2
    assert err == f"ens3: error: {tmp_path / 'nope.sqlite'}: no such database\n"
    text = tmp_path / "notes.sqlite"
    text.write_text("hello")
    code, err = _ens3(capsys, "ui", str(text), "--port", "0")
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"ens3: error: {text}: not an SQLite database")
    assert text.read_text() == "hello"


def test_a_taken_port_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    """The port is bound before anything else starts: a taken one is named, exit 2."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        code, err = _ens3(capsys, "ui", "--port", str(port))
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"ens3: error: --host/--port: cannot listen on 127.0.0.1:{port}: ")


def test_an_empty_file_is_no_database(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A 0-byte file is named for what it is, not sent to `ens3 db upgrade`."""
    empty = tmp_path / "empty.sqlite"
    empty.touch()
    code, err = _ens3(capsys, "ui", str(empty), "--port", "0")
    assert (code, err) == (2, f"ens3: error: {empty}: empty file: not an ens3 database\n")


@pytest.mark.parametrize(("args", "words"), [
    (["--host", "0.0.0.0"], "--host 0.0.0.0: listening off loopback needs TLS"),
    (["--token", "a" * 16], "--token: weak token: 16 characters of lower-case letters ≈ 75 "
                            "bits of entropy < 128"),
    (["--token", "x" * 30 + "\"<script>"], "--token: a token is up to 256 characters of"),
    (["--certfile", "cert.pem"], "--certfile and --keyfile go together"),
    (["--certfile", "nope.pem", "--keyfile", "nope.key"], "nope.pem: no such file"),
])
def test_unsafe_or_bad_listening_options_are_one_line(
        capsys: pytest.CaptureFixture[str], args: list[str], words: str) -> None:
    """Off loopback without TLS (and without --insecure), a weak or odd token, half a TLS
    pair, a missing certificate: one line, exit 2, nothing listens."""
    code, err = _ens3(capsys, "ui", "--port", "0", *args)
    assert code == 2 and err.count("\n") == 1 and words in err, err


def _end(proc: subprocess.Popen[str]) -> None:
    stop(proc)
    assert proc.stdout is not None
    proc.stdout.close()


def _first_lines(proc: subprocess.Popen[str], count: int) -> list[str]:
    assert proc.stdout is not None
    return [proc.stdout.readline() for _ in range(count)]


def test_insecure_off_loopback_says_so_loudly(tmp_path: Path) -> None:
    """``--host 0.0.0.0 --insecure`` serves, after a warning that the token goes in clear;
    the URL it prints carries a login code, not the token (the next line names the token)."""
    proc = subprocess.Popen([*ENS3, "ui", "--host", "0.0.0.0", "--port", "0", "--insecure"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        warning, url, then = _first_lines(proc, 3)
    finally:
        _end(proc)
    assert warning.startswith("ens3: WARNING: --insecure: the workbench listens on 0.0.0.0 "
                              "without TLS")
    assert re.match(r"workbench: http://0\.0\.0\.0:\d+/login\?code=[A-Za-z0-9_-]{32} ", url), url
    token = re.search(r"log in with the token ([A-Za-z0-9_-]{43}) ", then)
    assert token is not None and token[1] not in url, then


def test_tls_with_a_deploy_certificate(tmp_path: Path) -> None:
    """The coordinator certificate of `ens3 deploy init` serves the workbench over https:
    a client trusting the deployment's CA gets in with the token, and the login cookie is
    Secure (never sent in clear)."""
    ens3("deploy", "init", str(tmp_path / "lab"), "--coordinator", "127.0.0.1")
    coord = tmp_path / "lab" / "coordinator"
    port = free_port()
    proc = subprocess.Popen([*ENS3, "ui", "--port", str(port), "--token", TOKEN,
                             "--certfile", str(coord / "coordinator.pem"),
                             "--keyfile", str(coord / "coordinator.key")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        (line,) = _first_lines(proc, 1)
        assert line.startswith(f"workbench: https://127.0.0.1:{port}/login?code=")
        tls = ssl.create_default_context(cafile=str(coord / "ca.pem"))
        wait_for(lambda: _login(port, tls) is not None, timeout=30, every=0.2)
        cookie = _login(port, tls)
    finally:
        _end(proc)
    assert cookie is not None and "Secure" in cookie and "HttpOnly" in cookie


def _login(port: int, tls: ssl.SSLContext) -> str | None:
    """The Set-Cookie of the login form's POST over https, or None if the server is not up."""
    conn = http.client.HTTPSConnection("127.0.0.1", port, context=tls, timeout=10)
    try:
        conn.request("POST", "/login", body=urlencode({"token": TOKEN}),
                     headers={"Content-Type": "application/x-www-form-urlencoded",
                              "Origin": f"https://127.0.0.1:{port}"})
        return conn.getresponse().getheader("Set-Cookie")
    except OSError:
        return None
    finally:
        conn.close()
