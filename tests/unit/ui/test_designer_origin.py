"""The designer's websocket refuses pages of other sites: tried with a real websocket client
speaking viser's protocol against a real designer (the rule itself, case by case, and the Host
rule are in tests/unit/access/test_hosts.py)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import httpx
import pytest
import viser

from app.runtime.session import Session
from app.ui.designer import Designer
from app.ui.request_hook import RequestGuardMissingError, start_guarded_viser
from tests.support.browser_helpers import free_port, running_designer, wait_until
from tests.support.viser_client import try_to_set

STRIDE = "Stride (cm)"


def _ws(designer: Designer) -> str:
    return f"ws://127.0.0.1:{designer.server.get_port()}"


def _own(designer: Designer, name: str = "127.0.0.1") -> str:
    return f"http://{name}:{designer.server.get_port()}"


@contextmanager
def remote_designer(
    session: Session, token: str = "right-token", playing: bool = True, **settings_fields
) -> Iterator[Designer]:
    """A designer bound to every address (reached here through 127.0.0.1), with a token;
    ``playing=False`` opens it paused."""
    from app.api.deps import ApiSettings

    port = free_port()
    settings = ApiSettings.for_host("0.0.0.0", token=token, designer_port=port, **settings_fields)
    with running_designer(
        session, host="0.0.0.0", port=port, settings=settings, realtime=False, playing=playing
    ) as designer:
        yield designer


def test_a_page_of_another_site_gets_no_scene_and_changes_nothing():
    session = Session()
    with running_designer(session, realtime=False) as designer:
        for origin in ("http://evil.example", "https://evil.example:443", "null"):
            attempt = try_to_set(_ws(designer), STRIDE, 6.0, origin=origin)
            assert attempt.status == 403, origin
            assert "another site" in attempt.refusal
            assert attempt.messages == [] and not attempt.sent_update
        assert session.params.stride_m == 0.1
        # The same client with the designer's own Origin does receive the scene and move the
        # stride: the refusal above is the guard's doing, not a client that cannot attack.
        attempt = try_to_set(_ws(designer), STRIDE, 6.0, origin=_own(designer, "localhost"))
        assert attempt.status is None and attempt.sent_update
        assert any(m["type"] == "GuiSliderMessage" for m in attempt.messages)
        wait_until(lambda: session.params.stride_m == pytest.approx(0.06), what="stride 6 cm")


def test_a_client_without_origin_is_not_a_web_page_and_may_connect():
    session = Session()
    with running_designer(session, realtime=False) as designer:
        attempt = try_to_set(_ws(designer), STRIDE, 8.0)
        assert attempt.status is None and attempt.sent_update
        wait_until(lambda: session.params.stride_m == pytest.approx(0.08), what="stride 8 cm")


def test_another_port_of_this_machine_is_another_site():
    session = Session()
    with running_designer(session, realtime=False) as designer:
        other_port = designer.server.get_port() + 1
        attempt = try_to_set(_ws(designer), STRIDE, 6.0, origin=f"http://127.0.0.1:{other_port}")
        assert attempt.status == 403 and attempt.messages == []
        assert session.params.stride_m == 0.1


def test_off_loopback_a_foreign_origin_is_refused_even_with_the_token():
    """Mutation item 3, on the designer: the Origin check holds off loopback too."""
    session = Session()
    with remote_designer(session) as designer:
        bearer = {"Authorization": "Bearer right-token"}
        attempt = try_to_set(
            _ws(designer), STRIDE, 6.0, origin="http://evil.example", headers=bearer
        )
        assert attempt.status == 403 and attempt.messages == []
        assert session.params.stride_m == 0.1
        attempt = try_to_set(_ws(designer), STRIDE, 6.0, origin=_own(designer), headers=bearer)
        assert attempt.status is None and attempt.sent_update
        wait_until(lambda: session.params.stride_m == pytest.approx(0.06), what="stride 6 cm")


def test_the_hook_is_in_viser_and_a_missing_one_stops_the_server():
    """Fails loudly if a viser upgrade starts its server another way: the guard must have run
    on this real server (a refused Origin), and a server started without the hook is stopped
    and refused rather than left running unguarded."""
    seen: list[str] = []

    async def guard(connection, request, viser_handler):
        seen.append(request.path)
        if request.path == "/probe":
            from http import HTTPStatus

            from app.ui.request_hook import http_response

            return http_response(HTTPStatus.IM_A_TEAPOT, "guarded")
        return viser_handler(connection, request)

    port = free_port()
    server = start_guarded_viser(
        guard, lambda: viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    )
    try:
        base = f"http://127.0.0.1:{server.get_port()}"
        assert httpx.get(f"{base}/probe").status_code == 418
        assert httpx.get(f"{base}/").status_code == 200  # viser's own page, through the guard
        assert seen == ["/probe", "/"]
    finally:
        server.stop()

    stopped: list[bool] = []

    class NotViser:  # a server that does not start through websockets' serve()
        def stop(self) -> None:
            stopped.append(True)

    with pytest.raises(RequestGuardMissingError, match="not supported"):
        start_guarded_viser(guard, NotViser)
    assert stopped == [True]


def test_designer_pages_may_not_be_framed_by_another_site():
    with running_designer(realtime=False) as designer:
        reply = httpx.get(f"{_own(designer)}/")
        assert reply.status_code == 200 and "<html" in reply.text.lower()
        assert reply.headers["x-frame-options"] == "DENY"
        assert "frame-ancestors 'none'" in reply.headers["content-security-policy"]
