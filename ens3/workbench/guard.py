"""Who may use the workbench, and from where: the login token, the names it answers to, same-origin
state changes, no framing (docs/workbench.md, "Security").

One ASGI middleware in front of every route, checking in this order:

1. **Host.** The Host header must be a name the server listens as (the rule of Starlette's
   ``TrustedHostMiddleware``): a page of ``http://rebind.example:PORT`` whose DNS name was
   rebound to 127.0.0.1 is refused before any route runs.
2. **Login**, as Jupyter does it: ``ens3 ui`` makes a random token per start and prints the
   URL with ``?token=…``; the first visit exchanges it for an HttpOnly, SameSite=Strict cookie
   and is redirected to the same URL without the token (so it leaves the address bar and the
   history). Scripts send ``Authorization: Bearer TOKEN``. Without either, ``/api`` answers
   401 and a page shows a login form. ``/static`` (the app's own CSS and JS) is public.
3. **Same origin** for anything that is not GET/HEAD: the body must be
   ``application/json`` (a cross-origin ``<form>`` or no-cors ``fetch`` cannot send that
   without a CORS preflight this server never grants), and the request must come from the
   workbench's own pages: an ``Origin`` equal to its own, or, without one,
   ``Sec-Fetch-Site: same-origin``. A request with neither is a script's: it must carry the
   token in ``Authorization`` (a browser never adds that header on another site's behalf).
   ``/api`` reads from another site (``Sec-Fetch-Site`` cross-site or same-site) are refused
   too: they could not read the answer, but they would cost the server the work.
4. **Headers** on every answer, refusals included: ``X-Frame-Options: DENY`` and a CSP with
   ``frame-ancestors 'none'`` (no page of another origin can frame the steering form),
   scripts, styles and connections from this origin only, no referrer.

Every refusal is one line on stderr (``workbench: refused …``) so an operator sees attempts.
"""

from __future__ import annotations

import hashlib
import hmac
import re
import secrets
import sys
from collections.abc import Awaitable, Callable, MutableMapping
from dataclasses import dataclass
from html import escape
from http.cookies import SimpleCookie
from typing import Any
from urllib.parse import parse_qsl, urlencode

from starlette.responses import JSONResponse, PlainTextResponse, RedirectResponse, Response

from ens3.common.errors import Ens3Error

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

TOKEN_ENV = "ENS3_UI_TOKEN"
TOKEN_RE = re.compile(r"[A-Za-z0-9._~-]{16,256}")
SAFE_METHODS = {"GET", "HEAD", "OPTIONS"}
CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
       "connect-src 'self'; form-action 'self'; base-uri 'none'; object-src 'none'; "
       "frame-ancestors 'none'")
HEADERS = [(b"x-frame-options", b"DENY"), (b"content-security-policy", CSP.encode()),
           (b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"no-referrer")]
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")


def new_token() -> str:
    """A fresh login token: 32 random bytes, URL-safe (what Jupyter's is, in strength)."""
    return secrets.token_urlsafe(32)


def check_token(token: str, where: str) -> str:
    """A token given by ``--token`` or the environment, bounded and URL-safe."""
    if not TOKEN_RE.fullmatch(token):
        raise Ens3Error(f"{where}: a token is 16 to 256 characters of A-Z a-z 0-9 . _ ~ -")
    return token


@dataclass(frozen=True)
class Access:
    """What the guard checks against: the token, the host names, the scheme and port."""

    token: str
    hosts: frozenset[str]  # names (without port) the Host header may carry
    port: int
    tls: bool = False

    @property
    def cookie_name(self) -> str:
        # cookies are per host, not per port: two workbenches on one machine keep their own
        return f"ens3-workbench-{self.port}"

    @property
    def cookie_value(self) -> str:
        """Derived from the token, not the token itself: the cookie jar never holds it."""
        return hmac.new(self.token.encode(), b"ens3 workbench session", hashlib.sha256).hexdigest()


def host_names(host: str, extra: list[str], local: list[str]) -> frozenset[str]:
    """The names a server listening on ``host`` answers to: the address itself, the loopback
    names when it is loopback or every address, ``local`` (this machine's names and
    addresses) when it is reachable from outside, and the ``extra`` ones given."""
    names = {host.strip("[]").lower(), *(e.lower() for e in extra)}
    if host in ("0.0.0.0", "::", "") or is_loopback(host):
        names.update(LOOPBACK_NAMES)
    if not is_loopback(host):
        names.update(n.lower() for n in local)
    return frozenset(names)


def is_loopback(host: str) -> bool:
    h = host.strip("[]").lower()
    return h in ("localhost", "::1") or h.startswith("127.")


def _host_name(header: str) -> str:
    """``example:8080`` → ``example``, ``[::1]:8080`` → ``::1``."""
    if header.startswith("["):
        return header[1:].split("]", 1)[0].lower()
    return header.rsplit(":", 1)[0].lower() if header.count(":") == 1 else header.lower()


class Guard:
    """The middleware (module docstring). ``log`` receives each refusal's one line."""

    def __init__(self, app: ASGIApp, access: Access,
                 log: Callable[[str], None] | None = None):
        self.app, self.access = app, access
        self.log = log or (lambda line: print(line, file=sys.stderr, flush=True))

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            if scope["type"] == "lifespan":
                await self.app(scope, receive, send)
            return  # no websockets here
        headers = {k.decode("latin-1").lower(): v.decode("latin-1")
                   for k, v in scope.get("headers", [])}

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                message["headers"] = [*message.get("headers", []), *HEADERS]
            await send(message)

        answer = self.check(scope, headers)
        if answer is None:
            await self.app(scope, receive, send_with_headers)
        else:
            await answer(scope, receive, send_with_headers)

    def check(self, scope: Scope, headers: dict[str, str]) -> Response | None:
        """None to let the request through, else the refusal (or the login redirect)."""
        method, path = scope["method"], scope["path"]
        host = headers.get("host", "")
        if _host_name(host) not in self.access.hosts:
            return self._refuse(400, scope, f"Host {host[:100]!r} is not a name this "
                                "workbench listens as (see --allow-host)")
        query = dict(parse_qsl(scope.get("query_string", b"").decode("latin-1")))
        if "token" in query and method == "GET" and not path.startswith("/api/"):
            return self._login(scope, query)
        if path.startswith("/static/") and method in SAFE_METHODS:
            return None
        by_header = self._bearer(headers)
        if not (by_header or self._cookie(headers)):
            if path.startswith("/api/"):
                return self._refuse(401, scope, "not logged in: open the URL `ens3 ui` printed "
                                    "(with ?token=…), or send Authorization: Bearer TOKEN")
            return _login_page(path, wrong=False)
        fetch_site = headers.get("sec-fetch-site")
        if path.startswith("/api/") and fetch_site in ("cross-site", "same-site"):
            return self._refuse(403, scope, f"a request from another site ({fetch_site}); "
                                "only the workbench's own pages may call it")
        if method not in SAFE_METHODS:
            return self._state_change(scope, headers, by_header)
        return None

    def _state_change(self, scope: Scope, headers: dict[str, str],
                      by_header: bool) -> Response | None:
        kind = headers.get("content-type", "").split(";", 1)[0].strip().lower()
        if kind != "application/json":
            return self._refuse(415, scope, f"Content-Type {kind[:60]!r}: changes take "
                                "application/json only")
        origin, fetch_site = headers.get("origin"), headers.get("sec-fetch-site")
        own = f"{'https' if self.access.tls else 'http'}://{headers.get('host', '')}"
        if origin is not None:
            if origin.lower() != own.lower():
                return self._refuse(403, scope, f"Origin {origin[:100]!r} is not this "
                                    f"workbench ({own})")
        elif fetch_site is not None:
            if fetch_site != "same-origin":
                return self._refuse(403, scope, f"Sec-Fetch-Site {fetch_site[:30]!r}: only "
                                    "the workbench's own pages may change anything")
        elif not by_header:
            return self._refuse(403, scope, "no Origin: a script must send "
                                "Authorization: Bearer TOKEN")
        return None

    def _bearer(self, headers: dict[str, str]) -> bool:
        scheme, _, value = headers.get("authorization", "").partition(" ")
        return scheme.lower() in ("bearer", "token") and hmac.compare_digest(
            value.strip().encode(), self.access.token.encode())

    def _cookie(self, headers: dict[str, str]) -> bool:
        jar: SimpleCookie = SimpleCookie()
        try:
            jar.load(headers.get("cookie", ""))
        except Exception:  # a malformed Cookie header is simply no login
            return False
        got = jar.get(self.access.cookie_name)
        return got is not None and hmac.compare_digest(got.value.encode(),
                                                       self.access.cookie_value.encode())

    def _login(self, scope: Scope, query: dict[str, str]) -> Response:
        """``?token=…``: right → the cookie and a redirect to the URL without it."""
        if not hmac.compare_digest(query["token"].encode(), self.access.token.encode()):
            self.log(f"workbench: refused {scope['method']} {scope['path']}: wrong token")
            return _login_page(scope["path"], wrong=True)
        rest = urlencode([(k, v) for k, v in query.items() if k != "token"])
        to = scope["path"] + (f"?{rest}" if rest else "")
        answer = RedirectResponse(to, status_code=303, headers={"Cache-Control": "no-store"})
        answer.set_cookie(self.access.cookie_name, self.access.cookie_value, httponly=True,
                          samesite="strict", secure=self.access.tls, path="/")
        return answer

    def _refuse(self, status: int, scope: Scope, why: str) -> Response:
        self.log(f"workbench: refused {scope['method']} {scope['path'][:200]}: {why}")
        if scope["path"].startswith("/api/"):
            return JSONResponse({"error": f"ens3: error: {why}"}, status)
        return PlainTextResponse(f"ens3: error: {why}\n", status)


def _login_page(path: str, wrong: bool) -> Response:
    """A page asked for without the cookie: a form that sends the token to the same page."""
    note = ('<p class="error" role="alert">ens3: error: wrong token</p>' if wrong else "")
    html = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>ens3 workbench — log in</title>
<link rel="icon" href="data:,"><link rel="stylesheet" href="/static/style.css"></head>
<body><header><h1>ens3 workbench</h1></header><main><section><h2>Log in</h2>{note}
<p>Open the URL <code>ens3 ui</code> printed (it ends in <code>?token=…</code>), or paste its
token here.</p>
<form method="get" action="{escape(path)}"><label for="token">token</label>
<input id="token" name="token" type="password" autocomplete="off" required autofocus>
<button type="submit">log in</button></form></section></main></body></html>
"""
    return Response(html, 401, media_type="text/html", headers={"Cache-Control": "no-store"})
