"""End to end: the designer served by viser, driven in real headless Chromium via Playwright."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from app.session import Session
from tests.browser_helpers import (
    canvas_is_rendered,
    open_designer,
    running_designer,
    slider_thumb,
    slider_value,
    wait_until,
)

pytestmark = pytest.mark.browser

LABELS = (
    "Stride (cm)",
    "Swing height (cm)",
    "Period (s)",
    "Duty (% support)",
    "Body height (cm)",
    "Keyframes per cycle",
    "Playback speed (×)",
    "Time in cycle (s)",
    "Treadmill (keep the body centred)",
)
SCREENSHOT = Path(__file__).resolve().parents[1] / "static" / "designer.png"


def test_controls_are_present(chromium):
    with running_designer() as designer:
        page = open_designer(chromium, designer)
        page.get_by_text("Joint angles over one cycle (°)").wait_for()
        text = page.inner_text("body")
        for label in (*LABELS, "Pause", "Reset to the paper's experiment", "Body speed:"):
            assert label in text, label
        assert page.locator('[role="slider"]').count() >= 8
        page.close()


def test_stride_change_in_page_replans_on_server(chromium):
    session = Session()
    with running_designer(session) as designer:
        page = open_designer(chromium, designer)
        before = session.plan
        thumb = slider_thumb(page, "Stride (cm)")
        thumb.focus()
        for _ in range(4):  # 0.5 cm a step
            thumb.press("ArrowRight")
        wait_until(lambda: abs(session.params.stride_m - 0.12) < 1e-9, what="stride 12 cm")
        after = session.plan
        assert after is not before
        assert after.params.stride_m == pytest.approx(0.12)
        assert after.body_speed_mps == pytest.approx(0.12)
        assert (after.feet_body_m != before.feet_body_m).any()
        assert slider_value(page, "Stride (cm)") == pytest.approx(12.0)
        page.get_by_text("12.0 cm/s").wait_for()
        page.close()


def test_tabs_share_state(chromium):
    session = Session()
    with running_designer(session) as designer:
        first = open_designer(chromium, designer)
        second = open_designer(chromium, designer)
        thumb = slider_thumb(first, "Keyframes per cycle")
        thumb.focus()
        thumb.press("ArrowRight")
        wait_until(lambda: session.params.keyframes == 21, what="keyframes 21")
        wait_until(lambda: slider_value(second, "Keyframes per cycle") == 21, what="second tab")
        session.update(source="api", period_s=1.5)  # a change from outside the UI
        wait_until(lambda: slider_value(first, "Period (s)") == 1.5, what="period in tab 1")
        later = open_designer(chromium, designer)
        assert slider_value(later, "Keyframes per cycle") == 21
        assert slider_value(later, "Period (s)") == 1.5
        for page in (first, second, later):
            page.close()


def test_infeasible_setting_is_named_and_last_feasible_keeps_playing(chromium):
    session = Session()
    with running_designer(session) as designer:
        page = open_designer(chromium, designer)
        feasible = session.active_plan
        thumb = slider_thumb(page, "Swing height (cm)")
        thumb.focus()
        thumb.press("End")  # 8 cm: beyond the knee and shoulder limits
        wait_until(lambda: not session.plan.feasible, what="an infeasible plan")
        assert session.active_plan is feasible
        page.get_by_text("INFEASIBLE").wait_for()
        first = session.plan.problems[0]
        page.get_by_text(first.message).wait_for()
        assert first.leg in first.message and "frame" in first.message
        assert any(handle.visible for handle in designer.scene.problem_legs)
        page.get_by_role("button", name="Reset to the paper's experiment").click()
        wait_until(lambda: session.plan.feasible, what="reset")
        page.get_by_text("Feasible", exact=True).wait_for()
        page.close()


def test_screenshot_shows_a_rendered_robot(chromium, tmp_path):
    with running_designer() as designer:
        page = open_designer(chromium, designer, width=1280, height=800)
        canvas = page.locator("canvas").first
        canvas.wait_for()
        page.wait_for_timeout(3000)  # meshes load and the robot walks a little
        # viser's "Software WebGL rendering detected" notice is about this headless browser.
        notice = page.get_by_text("Software WebGL rendering detected")
        if notice.count():
            page.locator(".mantine-Notification-closeButton").first.click()
            notice.wait_for(state="hidden")
        shot = page.screenshot(path=str(tmp_path / "designer.png"))
        rendered, detail = canvas_is_rendered(canvas.screenshot())
        assert rendered, f"the 3D canvas looks blank: {detail}"
        if os.environ.get("TROTTER_UPDATE_SCREENSHOT"):
            SCREENSHOT.write_bytes(shot)
        page.close()


def test_blank_canvas_detector_rejects_a_blank_image(tmp_path):
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.new("RGB", (400, 300), (255, 255, 255)).save(buffer, format="PNG")
    assert not canvas_is_rendered(buffer.getvalue())[0]
