"""Who may use the workbench, and from where: the login, the names it answers to, same-origin
state changes, no framing (docs/workbench.md, "Security model").

One ASGI middleware in front of every route, checking in this order:

1. **Host.** The Host header must be a name the server listens as (the rule of Starlette's
   ``TrustedHostMiddleware``): a page of ``http://rebind.example:PORT`` whose DNS name was
   rebound to 127.0.0.1 is refused before any route runs.
2. **Login** (``login``: what is traded for what). ``/login?code=…`` (the URL ``ens3 ui``
   prints) logs in once, within a minute; ``POST /login`` takes the token typed into the form
   (a form body, from this origin only). Either answers with the session: an HttpOnly,
   SameSite=Strict cookie, and a page whose script keeps the tab secret in ``sessionStorage``
   and goes on to the page asked for. ``/api`` takes the cookie *with* the tab secret in the
   ``X-Ens3-Session`` header, or, from a script, ``Authorization: Bearer TOKEN``; anything
   else is 401. A page shell (static HTML that holds no data) takes the cookie alone; without
   it, the login form. ``/static`` (the app's own CSS and JS) is public.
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
   scripts, styles and connections from this origin only, no referrer (a login code never
   leaves in a Referer).

Every refusal is one line on stderr (``workbench: refused …``) so an operator sees attempts.
"""

from __future__ import annotations

import hmac
import sys
from collections.abc import Awaitable, Callable, MutableMapping
from dataclasses import dataclass
from http.cookies import SimpleCookie
from typing import Any
from urllib.parse import parse_qsl

from starlette.responses import JSONResponse, PlainTextResponse, Response

from ens3.workbench.login import SESSION_HEADER, LoginCodes, Sessions
from ens3.workbench.loginpage import form_page, local_next, logged_in_page

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

SAFE_METHODS = {"GET", "HEAD", "OPTIONS"}
LOGIN_PATH = "/login"
FORM_TYPE = "application/x-www-form-urlencoded"
MAX_FORM = 4096  # bytes of a login form's body: a token and where to go next
CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
       "connect-src 'self'; form-action 'self'; base-uri 'none'; object-src 'none'; "
       "frame-ancestors 'none'")
HEADERS = [(b"x-frame-options", b"DENY"), (b"content-security-policy", CSP.encode()),
           (b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"no-referrer")]
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")


@dataclass(frozen=True)
class Access:
    """What the guard checks against: the token, the host names, the scheme and port."""

    token: str
    hosts: frozenset[str]  # names (without port) the Host header may carry
    port: int
    tls: bool = False

    @property
    def cookie_name(self) -> str:
        # two workbenches on one machine keep their own (the browser sends both to each)
        return f"ens3-workbench-{self.port}"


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
    """The middleware (module docstring). ``log`` receives each refusal's one line; ``codes``
    issues the login codes (``ens3 ui`` prints the first)."""

    def __init__(self, app: ASGIApp, access: Access,
                 log: Callable[[str], None] | None = None):
        self.app, self.access = app, access
        self.log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self.codes = LoginCodes()
        self.sessions = Sessions(access.token)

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
        if answer is None and scope["path"] == LOGIN_PATH:  # a form's POST, checked
            answer = await self._form_login(scope, receive)
        if answer is None:
            await self.app(scope, receive, send_with_headers)
        else:
            await answer(scope, receive, send_with_headers)

    def check(self, scope: Scope, headers: dict[str, str]) -> Response | None:
        """None to let the request through, else the refusal (or the login's answer)."""
        method, path = scope["method"], scope["path"]
        host = headers.get("host", "")
        if _host_name(host) not in self.access.hosts:
            return self._refuse(400, scope, f"Host {host[:100]!r} is not a name this "
                                "workbench listens as (see --allow-host)")
        if path == LOGIN_PATH:
            return self._login(scope, headers)
        if path.startswith("/static/") and method in SAFE_METHODS:
            return None
        by_header = self._bearer(headers)
        cookie = self._cookie(headers)
        if path.startswith("/api/"):
            secret = headers.get(SESSION_HEADER, "")
            if not (by_header or (cookie and self.sessions.pair_ok(cookie, secret))):
                return self._refuse(401, scope, "not logged in: open the URL `ens3 ui` printed, "
                                    "or log in at /login, or send Authorization: Bearer TOKEN")
        elif not (by_header or (cookie and self.sessions.cookie_ok(cookie))):
            return form_page(_target(scope), note=None, status=401)
        fetch_site = headers.get("sec-fetch-site")
        if path.startswith("/api/") and fetch_site in ("cross-site", "same-site"):
            return self._refuse(403, scope, f"a request from another site ({fetch_site}); "
                                "only the workbench's own pages may call it")
        if method not in SAFE_METHODS:
            return self._state_change(scope, headers, by_header)
        return None

    def _login(self, scope: Scope, headers: dict[str, str]) -> Response | None:
        """``/login``: GET with a code (the printed URL) or without (the form); POST (the form
        sent), whose checks are made here and whose body ``_form_login`` reads."""
        query = dict(parse_qsl(scope.get("query_string", b"").decode("latin-1")))
        after = local_next(query.get("next"))
        if scope["method"] in ("GET", "HEAD"):
            if "code" not in query:
                return form_page(after, note=None, status=200)
            if self.codes.redeem(query["code"]):
                return self._session(after)
            self.log(f"workbench: refused GET {LOGIN_PATH}: a login code used already or "
                     "expired")
            return form_page(after, status=401, note="this login link was used already or "
                             "is over a minute old: log in with the token")
        if scope["method"] != "POST":
            return self._refuse(405, scope, f"{scope['method']} {LOGIN_PATH}: GET or POST only")
        kind = headers.get("content-type", "").split(";", 1)[0].strip().lower()
        if kind != FORM_TYPE:
            return self._refuse(415, scope, f"Content-Type {kind[:60]!r}: the login takes the "
                                "form's body only")
        return self._same_origin(scope, headers, by_header=False)

    async def _form_login(self, scope: Scope, receive: Receive) -> Response:
        """The login form's body: the right token → the session; else the form again."""
        body, more = b"", True
        while more:
            message = await receive()
            body += message.get("body", b"")
            more = message.get("more_body", False)
            if len(body) > MAX_FORM:
                return self._refuse(413, scope, f"a login form of over {MAX_FORM} bytes")
        form = dict(parse_qsl(body.decode("utf-8", "replace")))
        after = local_next(form.get("next"))
        if not hmac.compare_digest(form.get("token", "").encode("utf-8", "replace"),
                                   self.access.token.encode()):
            self.log(f"workbench: refused POST {LOGIN_PATH}: wrong token")
            return form_page(after, note="wrong token", status=401)
        return self._session(after)

    def _session(self, after: str) -> Response:
        """A fresh session: the cookie, and the page handing the tab its secret."""
        cookie, secret = self.sessions.new()
        answer = logged_in_page(secret, after)
        answer.set_cookie(self.access.cookie_name, cookie, httponly=True, samesite="strict",
                          secure=self.access.tls, path="/")
        return answer

    def _state_change(self, scope: Scope, headers: dict[str, str],
                      by_header: bool) -> Response | None:
        kind = headers.get("content-type", "").split(";", 1)[0].strip().lower()
        if kind != "application/json":
            return self._refuse(415, scope, f"Content-Type {kind[:60]!r}: changes take "
                                "application/json only")
        return self._same_origin(scope, headers, by_header)

    def _same_origin(self, scope: Scope, headers: dict[str, str],
                     by_header: bool) -> Response | None:
        origin, fetch_site = headers.get("origin"), headers.get("sec-fetch-site")
        own = f"{'https' if self.access.tls else 'http'}://{headers.get('host', '')}"
        if origin is not None and origin != "null":
            if origin.lower() != own.lower():
                return self._refuse(403, scope, f"Origin {origin[:100]!r} is not this "
                                    f"workbench ({own})")
        elif fetch_site is not None:  # a form's POST says Origin: null under no-referrer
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
            value.strip().encode("utf-8", "replace"), self.access.token.encode())

    def _cookie(self, headers: dict[str, str]) -> str | None:
        jar: SimpleCookie = SimpleCookie()
        try:
            jar.load(headers.get("cookie", ""))
        except Exception:  # a malformed Cookie header is simply no login
            return None
        got = jar.get(self.access.cookie_name)
        return None if got is None else got.value

    def _refuse(self, status: int, scope: Scope, why: str) -> Response:
        self.log(f"workbench: refused {scope['method']} {scope['path'][:200]}: {why}")
        if scope["path"].startswith("/api/"):
            return JSONResponse({"error": f"ens3: error: {why}"}, status)
        return PlainTextResponse(f"ens3: error: {why}\n", status)


def _target(scope: Scope) -> str:
    """The page asked for, to go on to once logged in: its path only (the pages take no
    query, and an old ``?token=`` must not ride along into the next URL and the History)."""
    return local_next(scope["path"])
