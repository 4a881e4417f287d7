"""Who may do what on the designer's port: the guard that ``request_hook`` runs on every request.

In order:

1. A ``Host`` that is not a name of this designer (DNS rebinding): 421, on every path
   (``app.access.hosts``, the rule the API applies too).
2. ``STOP_PATH``: the emergency stop, open to everyone (no token, any Origin): it cannot move a
   servo. It is a GET (websockets serves nothing else) that needs an ``X-Trotter-Stop`` header,
   so a link, a prefetch or a plain page of another site cannot fire it; the lock page's STOP
   button sends it.
3. A websocket handshake, or the unlock route, from a page of another site: 403 (the Origin
   rule of ``app.access.hosts``: browsers apply no CORS to websockets, so without it a page of
   any site could connect to ws://127.0.0.1:8080 and press "Upload & play").
4. ``UNLOCK_PATH``: the lock page's token, answered by ``token_gate``.
5. A websocket handshake without the token or a session, on a designer with a token: 401
   (429 once its address has offered too many wrong tokens, ``app.access.wrong_tokens``).
6. The page itself (``/``) for a browser without the token: the lock page instead of viser's.
7. Everything else is viser's (its client's static files), sent with headers that forbid
   framing the designer in another site's page, where a user could be tricked into clicking.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from http import HTTPStatus

from websockets.asyncio.server import ServerConnection
from websockets.http11 import Request, Response

from app.access.framing import NO_FRAMING
from app.access.hosts import HostPolicy
from app.access.wrong_tokens import WrongTokens
from app.ui.request_hook import RequestHandler, answer, http_response
from app.ui.token_gate import LOCK_PAGE_PATHS, UNLOCK_PATH, TokenGate

STOP_PATH = "/trotter/stop"
STOP_HEADER = "X-Trotter-Stop"


class DesignerAccess:
    """The designer's request guard: Host and Origin checks, token gate, the open STOP route."""

    def __init__(
        self,
        bind_host: str,
        token: str | None,
        stop: Callable[[], None],
        wrong_tokens: WrongTokens | None = None,
    ) -> None:
        self.hosts = HostPolicy.for_bind(bind_host)
        self.gate = TokenGate(token, wrong_tokens)
        self._stop = stop

    async def __call__(
        self, connection: ServerConnection, request: Request, viser_handler: RequestHandler | None
    ) -> Response | None:
        path = request.path.partition("?")[0]
        websocket = request.headers.get("Upgrade", "").lower() == "websocket"
        local = (str(connection.local_address[0]), int(connection.local_address[1]))
        port = local[1]
        refusal = self.hosts.host_refusal(request.headers.get_all("Host"), local)
        if refusal is not None:
            return http_response(HTTPStatus.MISDIRECTED_REQUEST, refusal)
        if path == STOP_PATH:
            return await self._emergency_stop(request)
        if websocket or path == UNLOCK_PATH:
            refusal = self.hosts.origin_refusal(request.headers.get("Origin"), local)
            if refusal is not None:
                return http_response(HTTPStatus.FORBIDDEN, refusal)
        if path == UNLOCK_PATH:
            return self.gate.unlock(connection, request)
        unlocked = self.gate.allows(connection, request, port)
        if websocket:
            if unlocked is True:
                return None  # websockets accepts the handshake; viser takes the connection
            if isinstance(unlocked, str):  # too many wrong tokens from this address
                return http_response(HTTPStatus.TOO_MANY_REQUESTS, unlocked)
            return http_response(
                HTTPStatus.UNAUTHORIZED,
                "this designer needs its token: open it in a browser, or send "
                "'Authorization: Bearer <token>'",
            )
        if unlocked is not True and path in LOCK_PAGE_PATHS:
            return self.gate.lock_page()
        response = await answer(viser_handler(connection, request)) if viser_handler else None
        if response is not None:
            for name, value in NO_FRAMING:
                response.headers[name] = value
        return response

    async def _emergency_stop(self, request: Request) -> Response:
        if STOP_HEADER not in request.headers:
            return http_response(
                HTTPStatus.BAD_REQUEST, f"send the {STOP_HEADER} header to stop the servos"
            )
        try:
            # Off the event loop: a stop waits for the stream thread to end.
            await asyncio.to_thread(self._stop)
        except Exception as exc:  # a stop that fails must say so, not drop the connection
            return http_response(HTTPStatus.BAD_GATEWAY, f"stop failed: {exc}".splitlines()[0])
        return http_response(HTTPStatus.OK, "Stopped: the servo stream has ended.")
