"""The browser tests' housekeeping, in real headless Chromium: what a test opens through the
``chromium`` fixture is closed when it ends, the check run after every test sees a page left
open in the shared browser, and its renderer process, and the designer's 3D view is drawn only
for a test that looks at it."""

from __future__ import annotations

import pytest

from tests.support import view_3d
from tests.support.browser_helpers import running_designer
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


# WebGL draw calls of a page, counted from before its scripts run.
COUNT_DRAWS = """(() => {
  window.__draws = 0;
  for (const proto of [WebGLRenderingContext.prototype, WebGL2RenderingContext.prototype]) {
    for (const name of ["drawArrays", "drawElements", "drawArraysInstanced",
                        "drawElementsInstanced", "drawRangeElements"]) {
      const draw = proto[name];
      if (!draw) continue;
      proto[name] = function (...args) { window.__draws++; return draw.apply(this, args); };
    }
  }
})();"""


def test_the_3d_view_is_drawn_only_for_a_test_that_looks_at_it(shared_chromium):
    """Two pages on one designer, then playing: the fixture's draws its first frame and then
    none (its 3D view moved out of view), the one of a test marked ``view_3d`` draws on; and
    the check that the view is out of view fails on the latter, as it would once a viser
    upgrade moved the canvas out of the style's reach."""
    moving, drawing = ClosingBrowser(shared_chromium), ClosingBrowser(shared_chromium, True)

    def draws(page) -> int:
        return page.evaluate("() => window.__draws")

    try:
        with running_designer(playing=False) as designer:
            pages = []
            for browser in (moving, drawing):
                context = browser.new_context(viewport={"width": 900, "height": 640})
                context.add_init_script(COUNT_DRAWS)
                pages.append(context.new_page())
                pages[-1].goto(designer.url)  # the two load side by side
            for page in pages:
                page.get_by_text("Stride (cm)", exact=True).wait_for()
            away, drawn = pages
            assert view_3d.moves_away(away) and not view_3d.moves_away(drawn)
            view_3d.assert_out_of_view(away)
            away_before, drawn_before = draws(away), draws(drawn)
            designer.set_playing(True)
            # A frame of this scene is well over a hundred draw calls.
            wait_until(lambda: draws(drawn) > drawn_before + 300, what="the drawn page to draw")
            designer.set_playing(False)
            assert draws(away) == away_before
            with pytest.raises(AssertionError, match="no longer moves viser's canvas wrapper"):
                view_3d.assert_out_of_view(drawn)
    finally:
        moving.close()
        drawing.close()
