"""The designer's tabs in real headless Chromium: four tabs in order, each folder in its own
tab, and the STOP servos button and the gait's feasibility status apart from them, in view, on
top and working whichever tab is open and however far it is scrolled."""

from __future__ import annotations

import re

import pytest

from app.runtime.session import Session
from app.servo.streamer import StreamState
from app.ui.tabs import TAB_LABELS
from tests.support.browser_helpers import (
    TAB_FOLDERS,
    folder_title,
    open_designer,
    open_page,
    open_tab,
    running_designer,
    wait_until,
)

pytestmark = pytest.mark.browser


def _top(locator) -> float:
    box = locator.bounding_box()
    assert box is not None, locator
    return box["y"]


def _in_view_on_top(page, button) -> None:
    """``button`` lies inside the window, and the button at its centre is itself (nothing
    covers it)."""
    box = button.bounding_box()
    assert box is not None, button
    size = page.viewport_size
    assert box["x"] >= 0 and box["x"] + box["width"] <= size["width"], box
    assert box["y"] >= 0 and box["y"] + box["height"] <= size["height"], box
    centre = [box["x"] + box["width"] / 2, box["y"] + box["height"] / 2]
    hit = page.evaluate(
        "([x, y]) => document.elementFromPoint(x, y)?.closest('button')?.innerText", centre
    )
    assert hit is not None and hit.strip() == button.inner_text().strip(), hit


def _selected(page) -> str | None:
    """The open tab's label."""
    return page.locator('[role="tab"][aria-selected="true"]').get_attribute("title")


def test_four_tabs_each_with_its_folders_under_stop_and_the_status(chromium):
    session = Session()
    with running_designer(session, playing=False) as designer:
        page = open_designer(chromium, designer, height=900)
        tabs = page.get_by_role("tab")
        wait_until(lambda: tabs.count() == len(TAB_LABELS), what="the four tabs")
        assert [text.strip() for text in tabs.all_inner_texts()] == list(TAB_LABELS)
        assert tuple(TAB_FOLDERS) == TAB_LABELS
        assert _selected(page) == "Design"

        session.update(source="test", stride_m=0.3)  # the warning must show on every tab
        assert not session.plan.feasible
        stop = page.get_by_role("button", name="STOP servos")
        relax = page.get_by_text("Relax servos on stop")
        status = page.locator("strong").filter(has_text=re.compile(r"^INFEASIBLE: \d+ problem"))
        for label in TAB_LABELS:
            open_tab(page, label)
            titles = [folder_title(page, title) for title in TAB_FOLDERS[label]]
            for title in titles:
                title.wait_for()
            tops = [_top(title) for title in titles]
            assert tops == sorted(tops), f"{label}: folders out of order"
            others = [t for other in TAB_LABELS if other != label for t in TAB_FOLDERS[other]]
            for title in others:
                shown = folder_title(page, title).filter(visible=True)
                assert shown.count() == 0, f"{title} shown on {label}"
            assert stop.is_visible() and relax.is_visible(), label
            status.wait_for()
            assert _top(stop) < _top(relax) < _top(status), label
            _in_view_on_top(page, stop)
            # Scrolled to its end (the Tune folder opened: the longest tab), STOP stays put.
            if label == "Physics and tuning":
                page.get_by_text("Tune", exact=True).click()
                end = page.get_by_role("button", name="Apply the best gait")
            else:
                end = folder_title(page, TAB_FOLDERS[label][-1])
            before = stop.bounding_box()
            end.scroll_into_view_if_needed()
            assert stop.bounding_box() == before, label
            _in_view_on_top(page, stop)
        tab_panel = page.get_by_role("tab", name="Design", exact=True).locator(
            "xpath=ancestor::*[.//*[normalize-space(text())='Gait']][1]"
        )
        assert tab_panel.get_by_role("button", name="STOP servos").count() == 0
        page.close()


def test_stop_on_a_tab_other_than_the_servo_link_stops_the_stream(chromium):
    session = Session()
    with running_designer(session, playing=False) as designer:
        page = open_designer(chromium, designer)
        open_tab(page, "Drive")
        session.update(source="test", period_s=2.0)
        session.upload(None)  # the sim plays until stopped
        wait_until(lambda: session.servo.status().stream.frames_sent >= 3, what="streaming")
        assert session.servo.status().stream.state is StreamState.STREAMING
        page.get_by_role("button", name="STOP servos").click()
        wait_until(
            lambda: session.servo.status().stream.state is StreamState.STOPPED, what="stopped"
        )
        stopped = session.servo.status().stream
        interval = session.plan.keyframe_interval_s
        assert stopped.stop_latency_s is not None and stopped.stop_latency_s <= interval + 0.05
        assert session.params.period_s == 2.0  # the stop changed nothing else
        assert _selected(page) == "Drive"  # the stop left the tab open
        page.close()


def test_on_a_phone_s_width_stop_comes_first_in_the_bottom_sheet(chromium):
    """viser's narrow layout is a bottom sheet: the control panel (STOP, the status) first,
    the tabs' panel a section under it that a tap opens."""
    with running_designer(Session(), playing=False) as designer:
        page = open_page(chromium, designer, width=400, height=800)
        stop = page.get_by_role("button", name="STOP servos")
        stop.wait_for()
        _in_view_on_top(page, stop)
        section = page.get_by_text(re.compile(r"^Design · Robot and servos"))
        assert _top(stop) < _top(section)
        section.click()
        folder_title(page, "Gait").wait_for()
        page.close()
