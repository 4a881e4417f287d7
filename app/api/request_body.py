"""Hand a body the request guard has read on to the route: a fenced use of Starlette's internals.

Why: the guard (``app.api.app.guard_request``) reads a chunked body itself, to refuse it with a
413 as soon as it passes the limit. A body read from ``request.stream()`` is gone: the route
behind an ``@app.middleware("http")`` would get an empty one. Starlette has no public way to
put it back, but ``Request.body()`` caches what it read in ``request._body``, and the request
that ``BaseHTTPMiddleware`` hands on replays ``_body`` to the route when it is set.
``keep_body`` sets it.

``check_body_handed_on`` (run once by ``create_app``) sends a request through a
``BaseHTTPMiddleware`` that does what the guard does and raises ``RequestBodyUnsupportedError``
if the route behind it does not get the body: a Starlette upgrade that moved the cache fails the
API's start loudly instead of handing every chunked request on empty
(``tests/unit/api/test_request_body.py``).
"""

from __future__ import annotations

import asyncio
import functools
import threading

import starlette
from starlette.middleware.base import BaseHTTPMiddleware, RequestResponseEndpoint
from starlette.requests import Request
from starlette.responses import Response
from starlette.types import Message, Receive, Scope, Send

from app.core.errors import TrotterError

PROBE_BODY = b"trotter body probe"
PROBE_TIMEOUT_S = 5.0


class RequestBodyUnsupportedError(TrotterError, RuntimeError):
    """This Starlette does not hand a body set with ``keep_body`` on to the route."""


def keep_body(request: Request, body: bytes) -> None:
    """Make ``body`` (read from ``request.stream()``) the body the route behind gets."""
    request._body = body


async def _route(scope: Scope, receive: Receive, send: Send) -> None:
    body = await Request(scope, receive).body()
    await send({"type": "http.response.start", "status": 200, "headers": []})
    await send({"type": "http.response.body", "body": body})


async def _guard(request: Request, call_next: RequestResponseEndpoint) -> Response:
    body = b""
    async for chunk in request.stream():
        body += chunk
    keep_body(request, body)
    return await call_next(request)


async def _body_the_route_got() -> bytes:
    chunks = [PROBE_BODY[:5], PROBE_BODY[5:]]
    sent: list[Message] = []
    answered = asyncio.Event()

    async def receive() -> Message:
        if chunks:
            chunk = chunks.pop(0)
            return {"type": "http.request", "body": chunk, "more_body": bool(chunks)}
        await answered.wait()  # the client leaves once it has the whole answer
        return {"type": "http.disconnect"}

    async def send(message: Message) -> None:
        sent.append(message)
        if message["type"] == "http.response.body" and not message.get("more_body", False):
            answered.set()

    scope: Scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": "POST",
        "scheme": "http",
        "path": "/",
        "raw_path": b"/",
        "query_string": b"",
        "headers": [(b"transfer-encoding", b"chunked")],
        "client": ("127.0.0.1", 1),
        "server": ("127.0.0.1", 80),
    }
    middleware = BaseHTTPMiddleware(_route, dispatch=_guard)
    await asyncio.wait_for(middleware(scope, receive, send), PROBE_TIMEOUT_S)
    return b"".join(m.get("body", b"") for m in sent if m["type"] == "http.response.body")


@functools.cache
def check_body_handed_on() -> None:
    """Raise ``RequestBodyUnsupportedError`` unless ``keep_body`` reaches the route (checked on
    a thread of its own, so a caller's running event loop does not matter)."""
    got: list[bytes | BaseException] = []

    def probe() -> None:
        try:
            got.append(asyncio.run(_body_the_route_got()))
        except Exception as exc:  # any failure is this check's answer
            got.append(exc)

    thread = threading.Thread(target=probe, name="request-body-check")
    thread.start()
    thread.join()
    if got != [PROBE_BODY]:
        raise RequestBodyUnsupportedError(
            f"Starlette {starlette.__version__} does not hand a body the request guard read on "
            f"to the route (it got {got[0]!r}): this Starlette version is not supported "
            "(see app/api/request_body.py)"
        )
