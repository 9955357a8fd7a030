"""The attacks the workbench once let through, done again in a real browser (Debian's headless
chromium, Playwright) against the real `ens3 ui` of the other workbench tests — each refused by
the server, with nothing changed in either database and nothing written to the save folder.

The attacker's pages are served by a second HTTP server on this machine, reached as
``http://127.0.0.1:PORT`` (another origin of the same site: the workbench's SameSite cookie
IS sent, so only the Origin and Content-Type checks stand in the way) and as
``http://evil.example:PORT`` (another site; chromium resolves the name to 127.0.0.1). That the
server, not the browser, refused a request is read from the workbench's own log line.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import pytest

from tests.integration.helpers import query, wait_for
from tests.workbench.conftest import TOKEN, Live, digest, get_json

PAGES: dict[str, str] = {}  # the attacker's site: path → HTML


class _Attacker(BaseHTTPRequestHandler):
    def do_GET(self) -> None:
        body = PAGES.get(self.path.split("?")[0], "").encode()
        self.send_response(200 if body else 404)
        self.send_header("Content-Type", "text/html; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args: Any) -> None:
        pass


@pytest.fixture(scope="module")
def attacker() -> Iterator[int]:
    """The attacker's web server on a free loopback port; the port."""
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Attacker)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield server.server_address[1]
    finally:
        server.shutdown()
        server.server_close()


def _state(live: Live) -> tuple[Any, ...]:
    """Everything an attack could change: the live run's steering history and parameters,
    the finished database's bytes, the files in the save folder."""
    changes = query(live.db, "SELECT id, key, json(new) FROM param_changes ORDER BY id")
    gamma = query(live.db, "SELECT json_extract(params, '$.selection.gamma') FROM runs")
    saved = sorted(p.name for p in live.save_dir.iterdir()) if live.save_dir.exists() else []
    return changes, gamma, digest(live.finished), saved


def _refusals(live: Live) -> list[str]:
    return [line for line in live.log.read_text().splitlines()
            if line.startswith("workbench: refused")]


def _attack(page: Any, url: str, script: str) -> None:
    """Open an attacker's page at ``url`` running ``script``; wait for it to say it is done
    (its title becomes "done")."""
    path = "/" + url.split("/", 3)[3]
    PAGES[path] = f"<!doctype html><title>attack</title><body><script>{script}</script>"
    page.goto(url)
    page.wait_for_function("document.title === 'done'", timeout=30_000)


STEER = "/api/runs/0/1/steer"
FETCHES = """
const ui = "{ui}";
const steer = JSON.stringify({{assignments: ["selection.gamma=2.5"]}});
const net = JSON.stringify({{genome: {{inputs: 8, outputs: 2}}, name: "pwned"}});
Promise.allSettled([
  fetch(ui + "{steer}", {{method: "POST", mode: "no-cors", credentials: "include",
                         headers: {{"Content-Type": "text/plain"}}, body: steer}}),
  fetch(ui + "/api/networks", {{method: "POST", mode: "no-cors", credentials: "include",
                               headers: {{"Content-Type": "text/plain"}}, body: net}}),
  fetch(ui + "{steer}", {{method: "POST", credentials: "include",
                         headers: {{"Content-Type": "application/json"}}, body: steer}}),
]).then(() => {{ document.title = "done"; }});
"""


@pytest.mark.parametrize("site", ["127.0.0.1", "evil.example"])
def test_a_cross_origin_fetch_changes_nothing(live: Live, page: Any, attacker: int,
                                              site: str) -> None:
    """A page of another origin (same site, with the cookie; or another site) sends the
    steering change and a network to save by no-cors fetch with a text/plain body, and by a
    CORS fetch with JSON: the server refuses the first two (its log says so) and never sees
    the third (its preflight is not granted); gamma, param_changes, the finished database
    and the save folder are as they were."""
    before, seen = _state(live), len(_refusals(live))
    _attack(page, f"http://{site}:{attacker}/fetch-{site}.html",
            FETCHES.format(ui=live.url, steer=STEER))
    wait_for(lambda: len(_refusals(live)) >= seen + 2, timeout=30)
    new = _refusals(live)[seen:]
    assert any(STEER in line for line in new) and any("/api/networks" in line for line in new)
    assert _state(live) == before


def test_a_cross_origin_form_changes_nothing(live: Live, page: Any, attacker: int) -> None:
    """An auto-submitted ``<form enctype=text/plain>`` from another origin of the same site
    (the cookie goes with it) posting a steering change: refused (it comes from another
    origin, and is not JSON), nothing changed."""
    before, seen = _state(live), len(_refusals(live))
    PAGES["/form.html"] = f"""<!doctype html><form id="f" method="POST"
      action="{live.url}{STEER}" enctype="text/plain">
      <input name='{{"assignments": ["selection.gamma=3.1"], "x": "' value='"}}'></form>
      <script>document.getElementById("f").submit();</script>"""
    with page.expect_navigation(url=f"{live.url}{STEER}", timeout=30_000):
        page.goto(f"http://127.0.0.1:{attacker}/form.html")
    assert '"error":"ens3: error: ' in page.inner_text("body")
    assert any(STEER in line for line in _refusals(live)[seen:])
    assert _state(live) == before


def test_the_pages_cannot_be_framed(live: Live, page: Any, attacker: int) -> None:
    """The run page with its steering form, in an iframe of another origin: the browser
    refuses to show it (X-Frame-Options DENY, CSP frame-ancestors 'none'); the frame holds no
    form."""
    responses: list[Any] = []
    page.on("response", lambda r: responses.append(r) if r.url.endswith("/runs/0/1") else None)
    PAGES["/frame.html"] = (f'<!doctype html><iframe id="f" src="{live.url}/runs/0/1"></iframe>'
                            '<script>document.getElementById("f").onload = () => '
                            '{ document.title = "done"; };</script>')
    page.goto(f"http://127.0.0.1:{attacker}/frame.html")
    page.wait_for_function("document.title === 'done'", timeout=30_000)
    framed = [f for f in page.frames if f != page.main_frame]
    assert len(framed) == 1
    assert framed[0].query_selector("#steer") is None
    assert responses and responses[0].headers["x-frame-options"] == "DENY"
    assert "frame-ancestors 'none'" in responses[0].headers["content-security-policy"]


def test_a_rebound_host_name_is_refused(live: Live, page: Any) -> None:
    """``rebind.example`` resolving to 127.0.0.1 (a DNS rebinding): the page, a read of
    ``/api/runs`` (which names the DB path) and a steering change from that origin are all
    refused by the Host check; nothing changed."""
    before = _state(live)
    port = urlsplit(live.url).port
    answer = page.goto(f"http://rebind.example:{port}/runs/0/1")
    assert answer is not None and answer.status == 400
    assert "is not a name this workbench listens as" in page.inner_text("body")
    got = page.evaluate("""async () => {
        const read = await fetch("/api/runs");
        const steer = await fetch("/api/runs/0/1/steer", {method: "POST",
            headers: {"Content-Type": "application/json"},
            body: JSON.stringify({assignments: ["selection.gamma=4.2"]})});
        return [read.status, await read.text(), steer.status];
    }""")
    assert got[0] == 400 and "live.sqlite" not in got[1] and got[2] == 400
    assert _state(live) == before


def test_without_the_token_nothing_is_shown_and_the_login_form_works(live: Live,
                                                                      browser: Any) -> None:
    """A browser that never had the token gets the login form for a page and 401 for /api;
    a ``?token=`` in a URL logs no one in (the token never travels in a URL); a wrong token
    typed into the form is refused; the right one (keyboard only) logs in — the form POSTs
    it — and lands on the page first asked for, whose address holds no secret; the cookie is
    HttpOnly, SameSite=Strict and holds neither the token nor the tab's secret."""
    context = browser.new_context()
    page = context.new_page()
    try:
        answer = page.goto(live.url + "/runs/1/1")
        assert answer is not None and answer.status == 401
        assert page.evaluate("fetch('/api/runs').then(r => r.status)") == 401
        answer = page.goto(live.url + f"/runs/1/1?token={TOKEN}")
        assert answer is not None and answer.status == 401 and context.cookies() == []
        assert page.get_attribute("form", "method") == "post"
        assert page.evaluate("document.activeElement.id") == "token"  # autofocus
        page.keyboard.type("not-the-token")
        with page.expect_navigation():
            page.keyboard.press("Enter")
        assert "wrong token" in page.inner_text("body") and context.cookies() == []
        page.keyboard.type(TOKEN)
        with page.expect_request(lambda r: r.url == live.url + "/login") as sent:
            page.keyboard.press("Enter")
        assert sent.value.method == "POST" and TOKEN in (sent.value.post_data or "")
        page.wait_for_url(live.url + "/runs/1/1", timeout=30_000)
        page.wait_for_selector("body[data-ready]", timeout=30_000)
        cookie = next(c for c in context.cookies() if c["name"].startswith("ens3-workbench-"))
        secret = page.evaluate("sessionStorage.getItem('ens3-session')")
        assert cookie["httpOnly"] and cookie["sameSite"] == "Strict"
        assert secret and TOKEN not in cookie["value"] and secret not in cookie["value"]
    finally:
        context.close()


def test_the_70000_synapse_episode_is_refused_at_once(live: Live, page: Any) -> None:
    """The 2.7 MB request that once kept the server busy for six minutes (1,000 hidden
    neurons, 70,000 synapses, 20,000 steps), sent from a logged-in page: 400 with the cap's
    one line; no episode process ran (the work counters stay); nothing saved."""
    before, work = _state(live), get_json(live.url + "/api/work")[1]
    page.goto(live.url + "/")
    status, error = page.evaluate("""async () => {
        const neurons = [], synapses = [];
        for (let i = 8; i < 1010; i++) neurons.push({id: i, bias: 0});
        for (let k = 0; synapses.length < 70000; k++) {
            synapses.push({source: k % 1010, target: 8 + Math.floor(k / 1010) % 1002, weight: 0.1});
        }
        const genome = {format: "ens3.network/1", inputs: 8, outputs: 2, neurons, synapses};
        const r = await fetch("/api/episode", {method: "POST",
            headers: {"Content-Type": "application/json",
                      "X-Ens3-Session": sessionStorage.getItem("ens3-session")},
            body: JSON.stringify({genome, world: "simple", steps: 20000})});
        return [r.status, (await r.json()).error];
    }""")
    assert status == 400 and error.startswith("ens3: error: too much work for one request"), error
    assert get_json(live.url + "/api/work")[1] == work
    assert _state(live) == before


def test_the_saved_folder_holds_only_what_the_tests_saved(live: Live) -> None:
    """No attack left a file: the save folder has no ``pwned``."""
    assert not (Path(live.save_dir) / "pwned.json").exists()
