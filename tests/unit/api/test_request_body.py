"""app.api.request_body: the fenced use of Starlette's body cache that hands a body the request
guard read on to the route (the guard itself: tests/unit/api/test_gait_routes.py's chunked-body
test)."""

from __future__ import annotations

import asyncio
import re
from concurrent.futures import ThreadPoolExecutor

import pytest
import starlette

from app.api import request_body
from app.api.request_body import (
    PROBE_BODY,
    RequestBodyUnsupportedError,
    check_body_handed_on,
)
from app.runtime.session import Session


def test_a_body_the_guard_read_reaches_the_route_on_this_starlette():
    # On a thread of its own, as the check runs it: an earlier test may leave a loop running here.
    with ThreadPoolExecutor(1) as pool:
        got = pool.submit(asyncio.run, request_body._body_the_route_got()).result()
    assert got == PROBE_BODY
    check_body_handed_on.__wrapped__()  # uncached: the check itself runs


def test_a_starlette_that_moved_its_body_cache_fails_loudly(monkeypatch):
    monkeypatch.setattr(request_body, "keep_body", lambda request, body: None)
    version = re.escape(starlette.__version__)
    with pytest.raises(RequestBodyUnsupportedError, match=rf"Starlette {version} .*got b''"):
        check_body_handed_on.__wrapped__()


def test_the_api_does_not_start_on_such_a_starlette(monkeypatch):
    def unsupported() -> None:
        raise RequestBodyUnsupportedError("app/api/request_body.py")

    monkeypatch.setattr("app.api.app.check_body_handed_on", unsupported)
    from app.api import create_app

    with pytest.raises(RequestBodyUnsupportedError):
        create_app(Session())
