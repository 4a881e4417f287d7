"""The browser tests' housekeeping, in real headless Chromium: what a test opens through the
``chromium`` fixture is closed when it ends, and the check run after every test sees a page
left open in the shared browser, and its renderer process."""

from __future__ import annotations

import pytest

from tests.support.browser_tracking import (
    ClosingBrowser,
    chromium_processes,
    open_contexts,
    renderers,
)
from tests.support.waiting import wait_until

pytestmark = pytest.mark.browser


def test_a_page_left_open_is_seen_with_its_renderer_and_gone_once_closed(shared_chromium):
    assert open_contexts([shared_chromium]) == []
    assert renderers() == []
    page = shared_chromium.new_page()
    try:
        page.goto("data:text/html,<title>left open</title><p>hello</p>")
        (left,) = open_contexts([shared_chromium])
        assert left.startswith("a context with 1 page(s)")
        assert renderers(), "no renderer process for an open page"
        assert "browser" in chromium_processes().values()
    finally:
        page.close()
    assert open_contexts([shared_chromium]) == []
    wait_until(lambda: not renderers(), what="the renderer to exit")


def test_the_fixture_closes_every_context_and_page_it_opened(shared_chromium):
    browser = ClosingBrowser(shared_chromium)
    context = browser.new_context()
    pages = [context.new_page(), context.new_page(), browser.new_page()]
    for page in pages:
        page.goto("data:text/html,<p>open</p>")
    assert len(open_contexts([shared_chromium])) == 2
    browser.close()
    assert open_contexts([shared_chromium]) == []
    assert all(page.is_closed() for page in pages)
    wait_until(lambda: not renderers(), what="the renderers to exit")
