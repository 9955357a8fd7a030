"""The login's two pages: the form (it POSTs the token) and the answer to a login, which hands
the tab its secret (``login``) and goes on to the page asked for. Neither holds any data of a run.
"""

from __future__ import annotations

import re
from html import escape

from starlette.responses import Response

_LOCAL = re.compile(r"/(?![/\\])[A-Za-z0-9/._~%-]{0,500}")
_NO_STORE = {"Cache-Control": "no-store"}


def local_next(where: str | None) -> str:
    """Where to go once logged in: a path of this server (never another site's URL, never the
    login itself), else ``/``."""
    if where and _LOCAL.fullmatch(where) and not where.startswith("/login"):
        return where
    return "/"


def _page(title: str, body: str, head: str = "") -> str:
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>ens3 workbench — {title}</title>
<link rel="icon" href="data:,"><link rel="stylesheet" href="/static/style.css">{head}</head>
<body><header><h1>ens3 workbench</h1></header><main><section>{body}</section></main></body></html>
"""


def form_page(after: str, note: str | None, status: int) -> Response:
    """The login form: it POSTs the token (never puts it in a URL) and where to go next."""
    alert = f'<p class="error" role="alert">ens3: error: {escape(note)}</p>' if note else ""
    body = f"""<h2>Log in</h2>{alert}
<p>Open the URL <code>ens3 ui</code> printed (its login code works once, for a minute), or type
the token here.</p>
<form method="post" action="/login"><input type="hidden" name="next" value="{escape(after)}">
<label for="token">token</label>
<input id="token" name="token" type="password" autocomplete="off" required autofocus>
<button type="submit">log in</button></form>"""
    return Response(_page("log in", body), status, media_type="text/html", headers=_NO_STORE)


def logged_in_page(secret: str, after: str) -> Response:
    """The answer to a login: its script (static/js/login.js) keeps the tab secret in
    ``sessionStorage`` and replaces this page (and the login URL) in the History by ``after``."""
    head = (f'<meta name="ens3-session" content="{escape(secret)}">'
            f'<meta name="ens3-next" content="{escape(after)}">'
            '<script type="module" src="/static/js/login.js"></script>')
    body = f'<p>logged in: on to <a href="{escape(after)}">{escape(after)}</a>…</p>'
    return Response(_page("logged in", body, head), 200, media_type="text/html",
                    headers=_NO_STORE)
