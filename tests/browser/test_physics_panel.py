"""End to end: the designer's physics check panel driven in real headless Chromium."""

from __future__ import annotations

import numpy as np
import pytest

from app.runtime.session import Session
from app.ui.panels.physics import STALE_TEXT
from tests.support.browser_helpers import (
    open_designer,
    open_tab,
    running_designer,
    slider_thumb,
    wait_until,
)

pytestmark = pytest.mark.browser

CYCLES_LABEL = "Cycles to run (gait cycles)"


def test_physics_check_runs_shows_metrics_plays_the_robot_and_goes_stale(chromium):
    session = Session()
    with running_designer(session, playing=False) as designer:
        panel = designer.physics
        page = open_designer(chromium, designer)
        open_tab(page, "Physics and tuning")

        # Two cycles, set in the page: 4 by default, one cycle per arrow key.
        thumb = slider_thumb(page, CYCLES_LABEL)
        thumb.focus()
        thumb.press("ArrowLeft")
        thumb.press("ArrowLeft")
        wait_until(lambda: panel.controls.cycles.value == 2, what="2 cycles on the server")

        page.get_by_role("button", name="Run physics check").click()
        wait_until(lambda: panel.result is not None, what="the physics result")
        result = panel.result
        assert result.settings.cycles == 2 and result.is_for(session.plan)
        m = result.metrics
        speed = f"{100 * m.mean_forward_speed_mps:.1f} ({100 * m.speed_ratio:.0f} % of plan)"
        page.get_by_text(speed).wait_for()
        text = page.inner_text("body")
        height = f"{1e3 * m.start_body_height_m:.0f} / {1e3 * m.min_body_height_m:.0f}"
        for expected in (  # table cells come out tab-separated: metric, simulated, planned
            f"Mean forward speed (cm/s)\t{speed}\t10.0",
            f"Body height start / min (mm)\t{height}\t140",
            f"Peak joint torque (% of stall)\t{100 * m.torque_ratio:.0f}\t≤ 100",
            "Verdict: stayed up" if not m.fell else "Verdict: FELL",
            "Done: 2 cycles",
        ):
            assert expected in text, expected
        assert STALE_TEXT not in text

        # The simulated robot: built and shown on the first tick of the box, then it walks
        # with the playback.
        designer.set_playing(True)
        page.get_by_text("Show the simulated robot").click()
        wait_until(
            lambda: panel.ghost is not None and panel.ghost.frame.visible,
            what="the simulated robot shown",
        )
        frame = panel.ghost.frame
        first = np.array(frame.position)
        wait_until(
            lambda: not np.allclose(first, np.array(frame.position)),
            what="the simulated robot to move between ticks",
        )
        assert abs(first[1] - (-0.25)) < 0.05  # beside the kinematic robot
        designer.set_playing(False)  # what follows needs no motion, and goes faster without

        # A gait change in the page: the result is marked stale there.
        open_tab(page, "Design")
        stride = slider_thumb(page, "Stride (cm)")
        stride.focus()
        stride.press("ArrowRight")
        wait_until(lambda: panel.stale, what="stale on the server")
        open_tab(page, "Physics and tuning")
        page.get_by_text(STALE_TEXT).wait_for()
        page.close()
