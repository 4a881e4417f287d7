"""The designer's token gate: off loopback, a browser gets the controls only after the token.

A designer with a token (every server off loopback, or one given ``--token``) answers a browser
that has not given it with a lock page (``lock_page.html``): a token field and the STOP button,
nothing else; and it refuses such a browser's websocket handshake (401), so the viser client,
the scene and every panel, present or added later, stay out of its reach, and no message of
its reaches a callback. The lock page sends the token once, in an ``Authorization`` header
(never in a URL), to ``UNLOCK_PATH``; the right token gets a random session id in an HttpOnly,
SameSite=Strict cookie, which the browser then sends with every request and websocket
handshake to this designer: every tab of that browser is unlocked, a reload needs no token,
and page scripts cannot read the cookie. The token itself is never stored in the browser; a
session lasts until the browser closes or the server restarts. Programs (a Python websocket
client) may send ``Authorization: Bearer <token>`` with the handshake instead. The refused
handshake is what keeps a browser out; the lock page only tells its user what to do.

Tokens are compared in constant time; the server keeps only a hash of each session id.
"""

from __future__ import annotations

import hashlib
import secrets
import threading
from collections import OrderedDict
from http import HTTPStatus
from http.cookies import CookieError, SimpleCookie
from pathlib import Path

from websockets.asyncio.server import ServerConnection
from websockets.http11 import Request, Response

from app.access.wrong_tokens import WrongTokens
from app.ui.request_hook import http_response

UNLOCK_PATH = "/trotter/unlock"
LOCK_PAGE_PATHS = frozenset({"/", "/index.html"})
COOKIE_PREFIX = "trotter_session_"
MAX_SESSIONS = 1000
LOCK_PAGE_HTML = (Path(__file__).with_name("lock_page.html")).read_bytes()


def _same_secret(given: str, expected: str) -> bool:
    # Header values arrive as text with surrogate escapes for non-ASCII bytes.
    encode = "utf-8", "surrogateescape"
    return secrets.compare_digest(given.encode(*encode), expected.encode(*encode))


class TokenGate:
    """Who may use the designer: everyone without a token, else holders of it or a session.

    Wrong tokens count against the address that sent them (``app.access.wrong_tokens``); an address
    over the limit has every token it offers refused unseen until its wait is over."""

    def __init__(self, token: str | None, wrong_tokens: WrongTokens | None = None) -> None:
        self._token = token
        self._sessions: OrderedDict[str, None] = OrderedDict()  # sha256 of each session id
        self._lock = threading.Lock()
        self.wrong_tokens = wrong_tokens or WrongTokens()

    def allows(self, connection: ServerConnection, request: Request, port: int) -> bool | str:
        """Whether this request comes from a holder of the token or an unlocked browser, or
        why its token was refused unseen (its address offered too many wrong ones)."""
        if self._token is None:
            return True
        matches = self._bearer_matches(connection, request)
        if matches is True:
            return True
        session = self._session_cookie(request, port)
        if session is not None:
            with self._lock:
                if _digest(session) in self._sessions:
                    return True
        return matches

    def unlock(self, connection: ServerConnection, request: Request) -> Response:
        """Answer the lock page's token: a session cookie (204), or 401 with the reason."""
        if self._token is None:
            return http_response(HTTPStatus.NO_CONTENT)
        if not request.headers.get("Authorization", "").partition(" ")[2].strip():
            return http_response(HTTPStatus.UNAUTHORIZED, "enter the token")
        matches = self._bearer_matches(connection, request)
        if isinstance(matches, str):
            return http_response(HTTPStatus.TOO_MANY_REQUESTS, matches)
        if not matches:
            return http_response(
                HTTPStatus.UNAUTHORIZED, "wrong token: give the one trotter serve printed"
            )
        session = secrets.token_urlsafe(32)
        with self._lock:
            self._sessions[_digest(session)] = None
            while len(self._sessions) > MAX_SESSIONS:
                self._sessions.popitem(last=False)
        cookie = f"{_cookie_name(connection)}={session}; Path=/; HttpOnly; SameSite=Strict"
        return http_response(HTTPStatus.NO_CONTENT, headers=(("Set-Cookie", cookie),))

    @staticmethod
    def lock_page() -> Response:
        return http_response(HTTPStatus.OK, LOCK_PAGE_HTML, "text/html; charset=utf-8")

    def _bearer_matches(self, connection: ServerConnection, request: Request) -> bool | str:
        """Whether the request's bearer token is the token (False without one), or why it
        is refused unseen: its address offered too many wrong ones."""
        assert self._token is not None
        scheme, _, credentials = request.headers.get("Authorization", "").partition(" ")
        credentials = credentials.strip()
        if scheme.lower() != "bearer" or not credentials:
            return False
        address = str(connection.remote_address[0])
        refusal = self.wrong_tokens.refusal(address)
        if refusal is not None:
            return refusal
        if _same_secret(credentials, self._token):
            return True
        self.wrong_tokens.record(address)
        return False

    @staticmethod
    def _session_cookie(request: Request, port: int) -> str | None:
        name = f"{COOKIE_PREFIX}{port}"
        for header in request.headers.get_all("Cookie"):
            cookies: SimpleCookie = SimpleCookie()
            try:
                cookies.load(header)
            except CookieError:
                continue
            if name in cookies:
                return cookies[name].value
        return None


def _cookie_name(connection: ServerConnection) -> str:
    # Cookies do not tell ports apart: one per designer port, so two designers on one host
    # do not log each other out.
    return f"{COOKIE_PREFIX}{connection.local_address[1]}"


def _digest(session: str) -> str:
    return hashlib.sha256(session.encode("utf-8", "surrogateescape")).hexdigest()
