"""Off loopback the designer is locked until the browser gives the token: in real Chromium, a
token-less browser sees only the token prompt and the STOP button and changes nothing, a wrong
token is refused with a visible message, the right one unlocks every tab of that browser (and
survives a reload) through a session cookie, never the token in a URL; STOP works locked."""

from __future__ import annotations

import re

import httpx
import pytest

from app.runtime.session import Session
from app.servo.streamer import StreamState
from app.ui.token_gate import COOKIE_PREFIX
from tests.support.browser_helpers import (
    PAGE_TIMEOUT_MS,
    running_designer,
    slider_thumb,
    wait_until,
)
from tests.support.viser_client import try_to_set
from tests.unit.ui.test_designer_origin import remote_designer

TOKEN = "right-token"
STRIDE = "Stride (cm)"


def _url(designer) -> str:
    return f"http://127.0.0.1:{designer.server.get_port()}"


def _locked_page(context, designer):
    page = context.new_page()
    page.set_default_timeout(PAGE_TIMEOUT_MS)
    page.goto(_url(designer))
    page.get_by_label("Token").wait_for()
    return page


def _assert_locked(page) -> None:
    """The lock page and nothing else: its one inline script, none of viser's client loaded
    (so no viser client can connect from this page, now or later)."""
    page.get_by_role("button", name="STOP servos").wait_for()
    assert page.evaluate("[...document.scripts].map((script) => script.src)") == [""]
    assert page.get_by_text(STRIDE, exact=True).count() == 0
    assert page.locator("canvas").count() == 0
    assert page.get_by_role("button", name="Unlock the designer").is_visible()


@pytest.mark.browser
def test_token_prompt_refuses_a_wrong_token_and_the_right_one_unlocks(chromium):
    session = Session()
    with remote_designer(session, token=TOKEN, playing=False) as designer:
        context = chromium.new_context()
        page = _locked_page(context, designer)
        _assert_locked(page)
        assert session.params.stride_m == 0.1 and session.version == 0

        page.get_by_label("Token").fill("wrong-token")
        page.get_by_role("button", name="Unlock the designer").click()
        page.get_by_text(re.compile("Not unlocked: wrong token")).wait_for()
        _assert_locked(page)
        assert context.cookies() == []

        page.get_by_label("Token").fill(TOKEN)
        page.get_by_role("button", name="Unlock the designer").click()
        page.get_by_text(STRIDE, exact=True).wait_for()
        thumb = slider_thumb(page, STRIDE)
        thumb.focus()
        thumb.press("ArrowRight")  # 0.5 cm a step
        wait_until(lambda: session.params.stride_m == pytest.approx(0.105), what="stride 10.5 cm")

        # The browser holds a session id, not the token, where page scripts cannot read it.
        (cookie,) = context.cookies()
        assert cookie["name"] == f"{COOKIE_PREFIX}{designer.server.get_port()}"
        assert cookie["httpOnly"] and cookie["sameSite"] == "Strict"
        assert TOKEN not in cookie["value"] and TOKEN not in page.url
        assert page.evaluate("document.cookie") == ""
        assert TOKEN not in page.evaluate("JSON.stringify({...localStorage, ...sessionStorage})")

        # Another tab of this browser, and a reload, need no token; another browser does.
        second = context.new_page()
        second.set_default_timeout(PAGE_TIMEOUT_MS)
        second.goto(_url(designer))
        second.get_by_text(STRIDE, exact=True).wait_for()
        assert second.get_by_label("Token").count() == 0
        page.reload()
        page.get_by_text(STRIDE, exact=True).wait_for()
        other = chromium.new_context()
        _assert_locked(_locked_page(other, designer))
        assert session.params.stride_m == pytest.approx(0.105)
        other.close()
        context.close()


@pytest.mark.browser
def test_stop_works_for_a_locked_browser(chromium):
    session = Session()
    with remote_designer(session, token=TOKEN, playing=False) as designer:
        session.update(source="test", period_s=2.0)
        session.upload(None)  # the sim plays until stopped
        wait_until(lambda: session.servo.status().stream.frames_sent > 0, what="streaming")
        context = chromium.new_context()
        page = _locked_page(context, designer)
        page.get_by_role("button", name="STOP servos").click()
        page.get_by_text("Stopped: the servo stream has ended.").wait_for()
        assert session.servo.status().stream.state is StreamState.STOPPED
        assert session.params.period_s == 2.0  # the stop changed nothing else
        context.close()


def test_a_program_without_the_token_is_refused_and_with_it_may_connect():
    session = Session()
    with remote_designer(session, token=TOKEN) as designer:
        ws = _url(designer).replace("http", "ws")
        for headers in ({}, {"Authorization": "Bearer wrong"}, {"Cookie": f"{COOKIE_PREFIX}1=x"}):
            attempt = try_to_set(ws, STRIDE, 6.0, origin=_url(designer), headers=headers)
            assert attempt.status == 401 and attempt.messages == [], headers
            assert "token" in attempt.refusal
        assert session.params.stride_m == 0.1
        attempt = try_to_set(ws, STRIDE, 6.0, headers={"Authorization": f"Bearer {TOKEN}"})
        assert attempt.status is None and attempt.sent_update
        wait_until(lambda: session.params.stride_m == pytest.approx(0.06), what="stride 6 cm")


def test_a_session_cookie_unlocks_only_its_own_designer_and_only_once_issued():
    session = Session()
    with remote_designer(session, token=TOKEN) as designer:
        base = _url(designer)
        locked = httpx.get(base)
        assert "Unlock the designer" in locked.text
        assert locked.headers["cache-control"] == "no-store"
        assert httpx.get(f"{base}/trotter/unlock").status_code == 401
        refused = httpx.get(f"{base}/trotter/unlock", headers={"Authorization": "Bearer nope"})
        assert refused.status_code == 401 and "set-cookie" not in refused.headers
        granted = httpx.get(f"{base}/trotter/unlock", headers={"Authorization": f"Bearer {TOKEN}"})
        assert granted.status_code == 204
        cookie = granted.headers["set-cookie"].split(";")[0]
        name, value = cookie.split("=", 1)
        assert TOKEN not in value
        unlocked = httpx.get(base, headers={"Cookie": cookie})
        assert "Unlock the designer" not in unlocked.text and "<html" in unlocked.text.lower()
        forged = f"{name}={value[:-2]}xx"
        assert "Unlock the designer" in httpx.get(base, headers={"Cookie": forged}).text
        # From another site, even the right token is refused.
        foreign = {"Authorization": f"Bearer {TOKEN}", "Origin": "http://evil.example"}
        assert httpx.get(f"{base}/trotter/unlock", headers=foreign).status_code == 403


def test_the_stop_route_needs_its_header_so_a_link_cannot_fire_it():
    session = Session()
    with remote_designer(session, token=TOKEN) as designer:
        session.upload(None)
        wait_until(lambda: session.servo.status().stream.frames_sent > 0, what="streaming")
        assert httpx.get(f"{_url(designer)}/trotter/stop").status_code == 400
        assert session.servo.status().stream.state is StreamState.STREAMING
        foreign = {"X-Trotter-Stop": "1", "Origin": "http://evil.example"}
        reply = httpx.get(f"{_url(designer)}/trotter/stop", headers=foreign)
        assert reply.status_code == 200  # open to everyone, like the API's stop
        assert session.servo.status().stream.state is StreamState.STOPPED


def test_loopback_designer_has_no_prompt():
    session = Session()
    with running_designer(session, realtime=False) as designer:
        assert designer.settings.token is None
        page = httpx.get(_url(designer))
        assert page.status_code == 200 and "Unlock the designer" not in page.text
        attempt = try_to_set(_url(designer).replace("http", "ws"), STRIDE, 6.0)
        assert attempt.status is None and attempt.sent_update
        wait_until(lambda: session.params.stride_m == pytest.approx(0.06), what="stride 6 cm")


def test_a_designer_started_off_loopback_without_settings_still_has_a_token():
    from app.ui.designer import Designer
    from tests.support.browser_helpers import free_port

    designer = Designer(Session(), host="0.0.0.0", port=free_port(), realtime=False)
    try:
        assert designer.settings.token
        assert "Unlock the designer" in httpx.get(_url(designer)).text
    finally:
        designer.stop()
