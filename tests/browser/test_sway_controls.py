"""The designer's balance controls in real headless Chromium: the Sway (%) slider and the Knees
dropdown re-plan on the server, the body leaves the paper's straight line, and Reset brings the
paper's body back."""

from __future__ import annotations

import numpy as np
import pytest

from app.runtime.session import Session
from tests.support.browser_helpers import (
    open_designer,
    running_designer,
    slider_thumb,
    slider_value,
    wait_until,
)

pytestmark = pytest.mark.browser


def test_sway_slider_and_knees_dropdown_replan_and_reset_returns_the_paper(chromium):
    session = Session()
    with running_designer(session, playing=False) as designer:
        page = open_designer(chromium, designer)
        assert slider_value(page, "Sway (%)") == 0.0
        thumb = slider_thumb(page, "Sway (%)")
        thumb.focus()
        thumb.press("End")
        wait_until(lambda: session.params.sway == 1.0, what="sway 100 %")
        assert session.plan.feasible
        assert np.abs(session.plan.body_world_m[:, 1]).max() > 0.01  # it sways sideways
        for _ in range(4):  # 1 % a step
            thumb.press("ArrowLeft")
        wait_until(lambda: session.params.sway == pytest.approx(0.96), what="sway 96 %")

        page.get_by_label("Knees").first.click()
        page.get_by_role("option", name="All flipped (paper: forward)", exact=True).click()
        wait_until(lambda: session.params.knee_sign == (-1, -1, -1, -1), what="knees forward")
        assert (session.plan.joint_angles_rad[..., 2] <= 0).all()  # every knee bends forward

        session.update(source="api", knee_sign=(1, 1, -1, 1))  # a per-leg mix from outside
        knees = page.get_by_label("Knees").first
        wait_until(lambda: knees.input_value() == "Flipped: RH", what="the mix named in the page")
        assert designer.gait.knees.value == "Flipped: RH"

        page.get_by_role("button", name="Reset to the paper's experiment").click()
        wait_until(lambda: session.params.sway == 0.0, what="reset")
        assert session.params.knee_sign == (1, 1, 1, 1)
        assert (session.plan.body_world_m[:, 1] == 0.0).all()
        wait_until(lambda: slider_value(page, "Sway (%)") == 0.0, what="slider back at 0")
        wait_until(lambda: knees.input_value() == "As built (paper: back)", what="knees reset")
        page.close()
