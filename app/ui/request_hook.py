"""The one hook into viser's server: a guard that sees every HTTP request before viser does.

viser has no option to screen requests. Its server (``viser.infra._infra.WebsockServer``)
starts the ``websockets`` library's ``websockets.asyncio.server.serve(...)`` from its own thread,
passing its static-file handler as ``process_request``; that is where websockets lets a server
answer a request itself, websocket handshakes included, before anything is accepted.
``start_guarded_viser`` puts ``guard`` in front of that handler: while the viser server starts,
``websockets.asyncio.server.serve`` is replaced by a wrapper that swaps viser's
``process_request`` for the guard (and hands the guard viser's handler to call on), then
restored. A lock keeps two designers from starting at once.

If a viser upgrade starts its server some other way, the guard would silently never run:
instead the new server is stopped and ``RequestGuardMissingError`` raised, so the designer never
runs unguarded (and ``tests/unit/ui/test_designer_origin.py`` fails on such an upgrade).
"""

from __future__ import annotations

import email.utils
import inspect
import threading
from collections.abc import Awaitable, Callable
from http import HTTPStatus
from typing import Any, Protocol, TypeVar

import viser
import websockets.asyncio.server
from websockets.asyncio.server import ServerConnection
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

from app.core.errors import TrotterError

ResponseLike = Response | None | Awaitable[Response | None]
RequestHandler = Callable[[ServerConnection, Request], ResponseLike]


class RequestGuard(Protocol):
    """Answers a request itself (a ``Response``), or lets it through (None, or viser's answer)."""

    def __call__(
        self, connection: ServerConnection, request: Request, viser_handler: RequestHandler | None
    ) -> Awaitable[Response | None]: ...


class RequestGuardMissingError(TrotterError, RuntimeError):
    """viser started its server without going through the hook (a viser upgrade moved it)."""


class _Server(Protocol):
    def stop(self) -> None: ...


ServerT = TypeVar("ServerT", bound=_Server)
_starting = threading.Lock()


def http_response(
    status: HTTPStatus,
    body: str | bytes = "",
    content_type: str = "text/plain; charset=utf-8",
    headers: tuple[tuple[str, str], ...] = (),
) -> Response:
    """An HTTP answer of the guard's own, that no cache keeps; the connection closes after it."""
    payload = body.encode() if isinstance(body, str) else body
    return Response(
        status.value,
        status.phrase,
        Headers(
            [
                ("Date", email.utils.formatdate(usegmt=True)),
                ("Connection", "close"),
                ("Content-Length", str(len(payload))),
                ("Content-Type", content_type),
                ("Cache-Control", "no-store"),
                *headers,
            ]
        ),
        payload,
    )


async def answer(response: ResponseLike) -> Response | None:
    """A handler's answer, awaited when it is a coroutine (websockets allows both)."""
    return await response if inspect.isawaitable(response) else response


def _guarded(guard: RequestGuard, viser_handler: RequestHandler | None) -> RequestHandler:
    async def process_request(connection: ServerConnection, request: Request) -> Response | None:
        return await guard(connection, request, viser_handler)

    return process_request


def start_guarded_viser(guard: RequestGuard, start: Callable[[], ServerT]) -> ServerT:
    """``start()`` (which builds a ``viser.ViserServer``), with ``guard`` screening its requests.

    Raises ``RequestGuardMissingError`` (after stopping the server) if viser did not start its
    websocket server through ``websockets.asyncio.server.serve`` during ``start()``.
    """
    installed: list[bool] = []
    with _starting:
        original = websockets.asyncio.server.serve

        def serve(
            handler: Callable[..., Any],
            *args: Any,
            process_request: RequestHandler | None = None,
            **kwargs: Any,
        ) -> Any:
            if getattr(handler, "__module__", "").startswith("viser."):
                process_request = _guarded(guard, process_request)
                installed.append(True)
            return original(handler, *args, process_request=process_request, **kwargs)

        websockets.asyncio.server.serve = serve  # type: ignore[misc,assignment]  # while viser starts
        try:
            server = start()
        finally:
            websockets.asyncio.server.serve = original  # type: ignore[misc]  # and put back
    if not installed:
        server.stop()
        raise RequestGuardMissingError(
            f"viser {viser.__version__} did not start its server through "
            "websockets.asyncio.server.serve, so the designer's request guard (Origin and token "
            "checks) cannot run: this viser version is not supported (see app/ui/request_hook.py)"
        )
    return server
