"""The workbench's login nobody can replay (issue 35): the printed URL's one-time code, the
login form's POST, the session that is a cookie *and* a tab secret, weak tokens refused.

The rules in-process (``workbench.login``: pure); the rest against a real ``ens3 ui`` of its
own (a fresh one: the code it prints is good for a minute), in Debian's headless chromium. The
other server on 127.0.0.1 is a real HTTP server on another port, to which the browser sends the
workbench's cookie (cookies are not scoped by port)."""

from __future__ import annotations

import http.client
import random
import re
import sqlite3
import string
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import urlencode, urlsplit

import pytest

from ens3.common.errors import Ens3Error
from ens3.workbench.app import STATIC
from ens3.workbench.login import (
    MAX_CODES,
    LoginCodes,
    Sessions,
    check_token,
    new_token,
    weakness,
)
from tests.integration.helpers import free_port, start, stop, wait_for
from tests.workbench.conftest import CHROMIUM, CHROMIUM_ARGS, TOKEN, log_in

FORM = "application/x-www-form-urlencoded"


# --- the rules, in-process -------------------------------------------------------------------

@pytest.mark.parametrize(("token", "why"), [
    ("a" * 16, "16 characters of lower-case letters ≈ 75 bits of entropy < 128"),
    ("Correct-Horse-7", "≈ 91 bits of entropy < 128"),
    ("0123456789" * 3, "≈ 100 bits of entropy < 128"),
    ("a" * 40, "'aaaaaa' in it: 6 characters in a row repeat or count"),
    ("abcdefghijklmnopqrstuvwxyz0123", "'abcdef' in it"),
    ("password" * 4, "'passwo' occurs twice in it"),
    ("Xk3-Qp9_" * 4, "'Xk3-Qp' occurs twice in it"),
])
def test_a_weak_token_is_refused_saying_why(token: str, why: str) -> None:
    """Under 128 bits by the estimate (length × log2 of the pool of character classes used),
    6 characters in a row that repeat or count, a piece of 6 that occurs twice: each is
    refused with its reason in one line, and the line says how to make a good one."""
    with pytest.raises(Ens3Error) as caught:
        check_token(token, "--token")
    line = str(caught.value)
    assert line.startswith("--token: weak token: ") and why in line and "\n" not in line, line
    assert "secrets.token_urlsafe(32)" in line


def test_odd_characters_or_length_are_refused() -> None:
    """Only the URL-safe characters, at most 256 of them."""
    for token in ("Tr0ub4dor&3xQ9v2LmZ8kW4nB6cY1tH5", "x" * 257, ""):
        with pytest.raises(Ens3Error, match="a token is up to 256 characters of"):
            check_token(token, "ENS3_UI_TOKEN")


def test_random_tokens_pass_and_the_rule_refuses_few_of_them() -> None:
    """Fresh tokens always pass; of 1,000 random ones of each common kind (seeded), 32 hex
    digits (``openssl rand -hex 16``: exactly 128 bits), 43 URL-safe characters, 40 digits,
    at most 0.5 % are refused."""
    for _ in range(50):
        assert weakness(new_token()) is None
    rng = random.Random(35)
    for alphabet, length in (("0123456789abcdef", 32),
                             (string.ascii_letters + string.digits + "-_", 43),
                             (string.digits, 40)):
        refused = sum(weakness("".join(rng.choice(alphabet) for _ in range(length))) is not None
                      for _ in range(1000))
        assert refused <= 5, (alphabet, length, refused)


def test_a_login_code_logs_in_once_within_a_minute() -> None:
    """A code is good once; one 61 s old is not; an unknown one is not; past MAX_CODES
    outstanding the oldest is dropped."""
    now = [1000.0]
    codes = LoginCodes(clock=lambda: now[0])
    first = codes.issue()
    assert codes.redeem(first) and not codes.redeem(first)
    late = codes.issue()
    now[0] += 59.0
    on_time = codes.issue()
    now[0] += 2.0
    assert not codes.redeem(late) and codes.redeem(on_time)
    assert not codes.redeem("made-up-code") and not codes.redeem(first + "x")
    oldest = codes.issue()
    for _ in range(MAX_CODES):
        codes.issue()
    assert not codes.redeem(oldest)


def test_a_session_is_the_cookie_and_its_tab_secret_together() -> None:
    """The cookie alone, or with another session's secret, or made with another token, or
    forged, is no session; the cookie with its own secret is."""
    sessions = Sessions(TOKEN)
    cookie, secret = sessions.new()
    other_cookie, other_secret = sessions.new()
    assert sessions.pair_ok(cookie, secret) and sessions.cookie_ok(cookie)
    assert not sessions.pair_ok(cookie, "") and not sessions.pair_ok(cookie, other_secret)
    assert not sessions.pair_ok(other_cookie, secret)
    assert not Sessions(new_token()).cookie_ok(cookie)
    assert not sessions.cookie_ok(cookie.split(".")[0] + "." + "0" * 64)
    assert secret not in cookie and TOKEN not in cookie


# --- a real `ens3 ui`, a real browser ---------------------------------------------------------

@dataclass
class Fresh:
    url: str
    login_url: str  # the URL it printed


@pytest.fixture(scope="module")
def fresh(tmp_path_factory: pytest.TempPathFactory,
          finished_db: tuple[Path, int]) -> Iterator[Fresh]:
    """``ens3 ui`` of the finished database, just started: the login URL it printed."""
    log = tmp_path_factory.mktemp("fresh") / "ui.log"
    port = free_port()
    ui = start("ui", str(finished_db[0]), "--port", str(port), "--token", TOKEN, log=log)
    try:
        wait_for(lambda: "login?code=" in log.read_text(), timeout=60, alive=[ui], log=log)
        found = re.search(r"(http://\S+/login\?code=\S+)", log.read_text())
        assert found is not None
        url = f"http://127.0.0.1:{port}"
        wait_for(lambda: _status(url, "/login") == 200, timeout=60, every=0.2, alive=[ui])
        yield Fresh(url, found[1])
    finally:
        stop(ui)


def _request(url: str, method: str, path: str, body: bytes | None = None,
             headers: dict[str, str] | None = None) -> tuple[int, dict[str, str], str]:
    """(status, headers, text) of one request, with exactly ``headers``."""
    conn = http.client.HTTPConnection(urlsplit(url).netloc, timeout=30)
    try:
        conn.request(method, path, body=body, headers=headers or {})
        answer = conn.getresponse()
        return answer.status, {k.lower(): v for k, v in answer.getheaders()}, \
            answer.read().decode()
    finally:
        conn.close()


def _status(url: str, path: str) -> int:
    try:
        return _request(url, "GET", path)[0]
    except OSError:
        return 0


@pytest.fixture
def persistent(browser: Any, tmp_path: Path) -> Iterator[tuple[Any, Path]]:
    """A chromium with a profile on disk (a History file, as a person's browser keeps)."""
    profile = tmp_path / "profile"
    context = browser.browser_type.launch_persistent_context(
        str(profile), executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
    try:
        yield context, profile
    finally:
        context.close()


def _history(profile: Path) -> list[str]:
    """Every URL in chromium's History database of ``profile`` (read once chromium closed)."""
    con = sqlite3.connect(f"file:{profile / 'Default' / 'History'}?mode=ro", uri=True)
    try:
        return [row[0] for row in con.execute("SELECT url FROM urls")]
    finally:
        con.close()


def test_the_login_url_kept_in_the_history_logs_no_one_in_again(
        fresh: Fresh, persistent: tuple[Any, Path], browser: Any) -> None:
    """The printed URL logs a browser in (it lands on the runs list, which loads); chromium's
    History keeps that URL, and opened from there — in another browser — it logs no one in:
    the login form (401) saying the link was used, no cookie, ``/api`` 401."""
    context, profile = persistent
    page = context.new_page()
    page.goto(fresh.login_url)
    page.wait_for_url(fresh.url + "/", timeout=30_000)
    page.wait_for_selector("body[data-ready]", timeout=30_000)
    assert page.locator("table.runs a").count() == 1
    context.close()
    kept = [u for u in _history(profile) if "code=" in u]
    assert kept == [fresh.login_url], _history(profile)

    other = browser.new_context()
    try:
        again = other.new_page()
        answer = again.goto(kept[0])
        assert answer is not None and answer.status == 401
        assert "this login link was used already" in again.inner_text("body")
        assert other.cookies() == []
        assert again.evaluate("fetch('/api/runs').then(r => r.status)") == 401
    finally:
        other.close()


SEEN: list[dict[str, str]] = []  # the request headers the other local server received


class _Other(BaseHTTPRequestHandler):
    def do_GET(self) -> None:
        SEEN.append({k.lower(): v for k, v in self.headers.items()})
        body = b"<!doctype html><title>another local server</title>"
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args: Any) -> None:
        pass


@pytest.fixture
def other_server() -> Iterator[int]:
    """Another HTTP server on 127.0.0.1 (another port): the port."""
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Other)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        yield server.server_address[1]
    finally:
        server.shutdown()
        server.server_close()


def test_the_cookie_replayed_from_another_local_server_reads_nothing(
        fresh: Fresh, browser: Any, other_server: int) -> None:
    """A logged-in browser visits another server on 127.0.0.1: it sends that server the
    workbench's cookie (cookies are not scoped by port), and that page cannot read the tab
    secret (sessionStorage is the workbench origin's). Replayed, the cookie gets 401 from
    ``/api/runs`` — alone, with the workbench's own Origin and Sec-Fetch-Site, with a guessed
    secret — and a page shell, which is the static file and holds no data."""
    context = browser.new_context()
    try:
        page = context.new_page()
        log_in(page, fresh.url)
        page.wait_for_selector("body[data-ready]", timeout=30_000)
        assert page.locator("table.runs a").count() == 1  # this tab reads the runs
        page.goto(f"http://127.0.0.1:{other_server}/")
        assert page.evaluate("sessionStorage.getItem('ens3-session')") is None
    finally:
        context.close()
    cookie = SEEN[-1].get("cookie", "")
    port = urlsplit(fresh.url).port
    assert f"ens3-workbench-{port}=" in cookie
    own = {"Origin": fresh.url, "Sec-Fetch-Site": "same-origin"}
    for extra in ({}, own, {**own, "X-Ens3-Session": cookie.rsplit(".", 1)[-1]},
                  {**own, "X-Ens3-Session": "0" * 64}):
        status, _, text = _request(fresh.url, "GET", "/api/runs",
                                   headers={"Cookie": cookie, **extra})
        assert status == 401 and "not logged in" in text and "finished" not in text, extra
    status, _, text = _request(fresh.url, "GET", "/", headers={"Cookie": cookie})
    assert status == 200 and text == (STATIC / "runs.html").read_text()


def test_the_login_form_posts_from_this_origin_only(fresh: Fresh) -> None:
    """The form's method is POST; a token in a GET logs no one in; a POST from another
    origin, without Origin, of another type or too big is refused, without a cookie; the
    right token POSTed from this origin gives the cookie and, in the answer only, the tab
    secret: the pair reads ``/api/runs``, the cookie alone does not; where it goes next is a
    path of this server, never another site."""
    status, _, text = _request(fresh.url, "GET", "/login")
    assert status == 200 and '<form method="post" action="/login">' in text
    status, headers, _ = _request(fresh.url, "GET", f"/login?token={TOKEN}")
    assert "set-cookie" not in headers
    body = urlencode({"token": TOKEN, "next": "//evil.example/x"}).encode()
    port = urlsplit(fresh.url).port or 0
    for hdrs, code in (({"Content-Type": FORM, "Origin": f"http://127.0.0.1:{port + 1}"}, 403),
                       ({"Content-Type": FORM, "Origin": "http://evil.example"}, 403),
                       ({"Content-Type": FORM, "Sec-Fetch-Site": "same-site"}, 403),
                       ({"Content-Type": FORM, "Origin": "null"}, 403),
                       ({"Content-Type": FORM, "Origin": "null", "Sec-Fetch-Site": "cross-site"},
                        403),
                       ({"Content-Type": FORM}, 403),
                       ({"Content-Type": "text/plain", "Origin": fresh.url}, 415)):
        status, headers, _ = _request(fresh.url, "POST", "/login", body, hdrs)
        assert status == code and "set-cookie" not in headers, hdrs
    status, headers, _ = _request(fresh.url, "POST", "/login", b"token=" + b"x" * 5000,
                                  {"Content-Type": FORM, "Origin": fresh.url})
    assert status == 413 and "set-cookie" not in headers
    status, headers, text = _request(fresh.url, "POST", "/login", body,
                                     {"Content-Type": FORM, "Origin": fresh.url})
    assert status == 200 and "set-cookie" in headers
    cookie = headers["set-cookie"].split(";", 1)[0]
    secret = re.search(r'<meta name="ens3-session" content="([0-9a-f]{64})">', text)
    assert secret is not None and '<meta name="ens3-next" content="/">' in text
    read = _request(fresh.url, "GET", "/api/runs",
                    headers={"Cookie": cookie, "X-Ens3-Session": secret[1]})
    assert read[0] == 200 and "finished" in read[2]
    assert _request(fresh.url, "GET", "/api/runs", headers={"Cookie": cookie})[0] == 401


def test_a_new_tab_gets_the_secret_from_an_open_one_else_logs_in(fresh: Fresh,
                                                                 browser: Any) -> None:
    """A tab opened without the secret (its sessionStorage is its own) asks the workbench's
    open tabs for it and shows the run; with no tab of the workbench open, it goes to the
    login form, to come back to the page asked for."""
    context = browser.new_context()
    try:
        first = context.new_page()
        log_in(first, fresh.url)
        second = context.new_page()
        second.goto(fresh.url + "/runs/0/1")
        second.wait_for_selector("body[data-ready]", timeout=30_000)
        assert second.evaluate("sessionStorage.getItem('ens3-session')") == \
            first.evaluate("sessionStorage.getItem('ens3-session')")
        first.close()
        second.close()
        third = context.new_page()
        third.goto(fresh.url + "/runs/0/1")
        third.wait_for_url(fresh.url + "/login?next=%2Fruns%2F0%2F1", timeout=30_000)
        third.fill("#token", TOKEN)
        third.press("#token", "Enter")
        third.wait_for_url(fresh.url + "/runs/0/1", timeout=30_000)
        third.wait_for_selector("body[data-ready]", timeout=30_000)
    finally:
        context.close()
