"""The /drive page: its gait list is the drivable gaits, and with a token it asks for it and
then drives (real headless Chromium)."""

from __future__ import annotations

import re

import pytest

from app.api import ApiSettings, create_app
from app.api.app import STATIC_DIR
from app.api.server import ApiServer
from app.runtime.session import Session
from app.ui.panels.drive import DRIVE_GAITS, drive_page_urls
from tests.support.browser_helpers import free_port, wait_until


def test_the_page_offers_the_gaits_the_drive_takes():
    page = (STATIC_DIR / "drive.html").read_text(encoding="utf-8")
    assert tuple(re.findall(r'<option value="(\w+)">', page)) == DRIVE_GAITS
    assert "pronk" not in DRIVE_GAITS and DRIVE_GAITS[0] == "trot"


def test_the_panel_links_the_apis_drive_page():
    assert drive_page_urls(ApiSettings(port=8123)) == ["http://127.0.0.1:8123/drive"]
    wildcard = drive_page_urls(ApiSettings(host="0.0.0.0", port=8000))
    assert wildcard[0] == "http://127.0.0.1:8000/drive" and len(wildcard) == 2
    assert drive_page_urls(ApiSettings(host="::1", port=8000)) == ["http://[::1]:8000/drive"]


@pytest.mark.browser
def test_with_a_token_the_page_asks_for_it_then_drives(chromium):
    session = Session()
    settings = ApiSettings(token="s3cret-token", port=free_port())
    api = ApiServer(create_app(session, settings), "127.0.0.1", settings.port)
    api.start()
    page = chromium.new_page()
    try:
        page.goto(f"{api.url}/drive")
        page.get_by_label("Token").fill("wrong")
        page.get_by_role("button", name="Use the token").click()
        page.get_by_text("Not connected: is the token right?").wait_for()
        page.get_by_role("button", name="Start", exact=True).click()
        assert not session.drive.active  # nothing without the token
        page.get_by_label("Token").fill("s3cret-token")
        page.get_by_role("button", name="Use the token").click()
        page.get_by_text("Connected", exact=True).wait_for()
        assert page.evaluate("location.search") == ""  # never in the page's address
        page.get_by_role("button", name="Start", exact=True).click()
        wait_until(lambda: session.drive.active, what="started with the token")
        page.get_by_role("button", name="STOP").click()
        wait_until(lambda: not session.drive.active, what="stopped")
    finally:
        page.close()
        session.stop()
        api.stop()
