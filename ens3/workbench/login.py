"""The workbench's login: the token and what it is traded for (docs/workbench.md, "Logging in").

* **The token** is the one secret the operator holds: random per start, or given
  (``--token``, ``ENS3_UI_TOKEN``) and then refused at start-up if it is weak (``weakness``).
  Scripts send it as ``Authorization: Bearer``; a person types it into the login form, which
  POSTs it. It never goes into a URL.
* **A login code** is what the printed URL carries: random, good once, for a minute
  (``LoginCodes``). The URL stays in the browser's History; used again it logs no one in.
* **A session** is what a login (code or token) gives the browser: a cookie holding a random
  session id and a MAC of it (HttpOnly, so the page's scripts never see it), and a **tab secret**
  derived from the id with another MAC, which the login answer hands to the page's script once;
  the script keeps it in ``sessionStorage`` and sends it in the ``X-Ens3-Session`` header.
  ``/api`` takes the pair only. Cookies are not scoped by port, so the browser sends the cookie
  to every other server on 127.0.0.1 too; replayed from there it is no login, since the secret
  is in this origin's storage only (another port is another origin), and a browser never adds a
  custom header to a request of another origin's page without a CORS preflight this server
  never grants. The MACs are keyed by the token: the sessions of a workbench restarted with the
  same token stay valid, and nothing about them is stored.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import re
import secrets
import time
from collections import OrderedDict
from collections.abc import Callable

from ens3.common.errors import Ens3Error

TOKEN_ENV = "ENS3_UI_TOKEN"
TOKEN_RE = re.compile(r"[A-Za-z0-9._~-]{1,256}")
MIN_BITS = 128  # estimated entropy a token must have
CLASSES = (("lower-case letters", 26, str.islower), ("upper-case letters", 26, str.isupper),
           ("digits", 10, str.isdigit), ("symbols", 4, lambda c: c in "._~-"))
RUN = 6  # this many characters in a row that are the same or step by one (aaaaaa, abcdef, 654321)
PIECE = 6  # a piece of this many characters occurring twice (abcdefabcdef, passwordpassword)
CODE_TTL_S = 60.0
MAX_CODES = 64  # outstanding login codes kept (the oldest is dropped)
SESSION_HEADER = "x-ens3-session"
_SID_RE = re.compile(r"[A-Za-z0-9_-]{22,64}\.[0-9a-f]{64}")


def new_token() -> str:
    """A fresh login token: 32 random bytes, URL-safe (~256 bits; checked as a given one is)."""
    while True:
        token = secrets.token_urlsafe(32)
        if weakness(token) is None:  # all but never loops: a random token is not patterned
            return token


def entropy_bits(token: str) -> float:
    """The estimate: length × log2 of the pool, the pool being the sizes of the character
    classes the token uses (26 lower-case, 26 upper-case, 10 digits, 4 symbols)."""
    pool = sum(size for _, size, test in CLASSES if any(test(c) for c in token))
    return len(token) * math.log2(pool) if pool else 0.0


def weakness(token: str) -> str | None:
    """Why ``token`` is too weak to guard the workbench, or None. The rule
    (docs/workbench.md): its estimated entropy (``entropy_bits``) is at least 128 bits (22 of
    every class, 25 lower-case letters and digits, 28 lower-case letters, 39 digits); no
    ``RUN`` characters in a row are the same or step by one; no piece of ``PIECE`` characters
    occurs twice. A random token breaks the last two with odds far below one in a thousand."""
    bits = entropy_bits(token)
    if bits < MIN_BITS:
        used = [name for name, _, test in CLASSES if any(test(c) for c in token)]
        return (f"{len(token)} characters of {' and '.join(used) or 'nothing'} ≈ {bits:.0f} "
                f"bits of entropy < {MIN_BITS}")
    codes = [ord(c) for c in token]
    for i in range(len(codes) - RUN + 1):
        steps = {b - a for a, b in zip(codes[i:i + RUN - 1], codes[i + 1:i + RUN], strict=True)}
        if len(steps) == 1 and steps <= {-1, 0, 1}:
            return f"{token[i:i + RUN]!r} in it: {RUN} characters in a row repeat or count"
    seen: set[str] = set()
    for i in range(len(token) - PIECE + 1):
        piece = token[i:i + PIECE]
        if piece in seen:
            return f"{piece!r} occurs twice in it: a token must not repeat itself"
        seen.add(piece)
    return None


def check_token(token: str, where: str) -> str:
    """A token given by ``--token`` or the environment: URL-safe, bounded, and not weak."""
    if not TOKEN_RE.fullmatch(token):
        raise Ens3Error(f"{where}: a token is up to 256 characters of A-Z a-z 0-9 . _ ~ -")
    why = weakness(token)
    if why is not None:
        raise Ens3Error(f"{where}: weak token: {why}; make one with `python -c \"import "
                        "secrets; print(secrets.token_urlsafe(32))\"`")
    return token


class LoginCodes:
    """One-time login codes: each logs in once, within ``ttl`` seconds of being issued."""

    def __init__(self, ttl: float = CODE_TTL_S, clock: Callable[[], float] = time.monotonic):
        self.ttl, self.clock = ttl, clock
        self._codes: OrderedDict[str, float] = OrderedDict()  # digest → when issued

    def issue(self) -> str:
        code = secrets.token_urlsafe(24)
        self._codes[_digest(code)] = self.clock()
        while len(self._codes) > MAX_CODES:
            self._codes.popitem(last=False)
        return code

    def redeem(self, code: str) -> bool:
        """True once for a code issued less than ``ttl`` ago; it is spent either way."""
        issued = self._codes.pop(_digest(code), None)
        return issued is not None and self.clock() - issued < self.ttl


def _digest(code: str) -> str:
    # looked up by digest: a dict lookup on the code itself would be a timing oracle
    return hashlib.sha256(code.encode("utf-8", "replace")).hexdigest()


class Sessions:
    """Session cookies and their tab secrets, made and checked with keys derived from the token."""

    def __init__(self, token: str):
        self._cookie_key = _derive(token, b"ens3 workbench session cookie")
        self._tab_key = _derive(token, b"ens3 workbench tab secret")

    def new(self) -> tuple[str, str]:
        """(cookie value, tab secret) of a fresh session."""
        sid = secrets.token_urlsafe(32)
        return f"{sid}.{self._mac(self._cookie_key, sid)}", self._tab(sid)

    def cookie_ok(self, value: str) -> bool:
        """The cookie is one this workbench made (what a page shell needs: they hold no data)."""
        if not _SID_RE.fullmatch(value):
            return False
        sid, mac = value.split(".")
        return hmac.compare_digest(mac, self._mac(self._cookie_key, sid))

    def pair_ok(self, cookie: str, secret: str) -> bool:
        """The cookie is ours and the secret is its tab secret (what ``/api`` needs)."""
        return self.cookie_ok(cookie) and hmac.compare_digest(
            secret.encode("utf-8", "replace"), self._tab(cookie.split(".")[0]).encode())

    def _tab(self, sid: str) -> str:
        return self._mac(self._tab_key, sid)

    @staticmethod
    def _mac(key: bytes, sid: str) -> str:
        return hmac.new(key, sid.encode(), hashlib.sha256).hexdigest()


def _derive(token: str, purpose: bytes) -> bytes:
    return hmac.new(token.encode(), purpose, hashlib.sha256).digest()
