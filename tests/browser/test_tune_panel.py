"""The designer's Tune panel in real headless Chromium: a tiny real tuning (two trials, one world
of one cycle, one worker, swing height and duty free, a slow turn and sideways drift as targets)
set up and started in the page, after a refusal of knee choices that leave out the gait's; its
progress shown there, then Apply: the gait sliders move to the tuned values and the physics
check runs the tuned gait with the simulated robot shown."""

from __future__ import annotations

import math

import pytest

from app.runtime.session import Session
from tests.browser.test_servo_link_notice import text_input
from tests.support.browser_helpers import (
    open_designer,
    open_tab,
    running_designer,
    slider_value,
    wait_until,
)

pytestmark = pytest.mark.browser

TUNING_TIMEOUT_S = 600.0  # two trials of one world, one cycle each, on a slow machine
NOT_FREE = (
    "Free: Period",
    "Free: Body height",
    "Free: Sway",
    "Free: Knees",
    "Free: Speed gain",
)


def _type(page, label: str, value: str) -> None:
    box = text_input(page, label)
    box.fill(value)
    box.press("Enter")


def _chart_points(page, handle) -> int:
    """How many x values the page's uPlot chart of ``handle`` holds."""
    return page.evaluate(
        "uuid => window.__viserTestpoints?.uplots?.[uuid]?.chart.data[0].length ?? -1",
        handle._impl.uuid,
    )


def test_start_a_tiny_tuning_follow_it_and_apply_it_in_the_page(chromium):
    session = Session()
    with running_designer(session, playing=False) as designer:
        panel = designer.tune
        c = panel.controls
        page = open_designer(chromium, designer, height=900)
        open_tab(page, "Physics and tuning")
        page.get_by_text("Tune", exact=True).click()
        page.get_by_text("Worlds and seed", exact=True).click()

        # Knee choices without the gait's own (as built): refused in one line, nothing started.
        page.get_by_text("Try knees: as built", exact=True).click()
        wait_until(lambda: not c.choices["knee_sign"]["as_built"].value, what="as built unticked")
        page.get_by_role("button", name="Start tuning").click()
        page.get_by_text(
            "Knees: the current gait's choice (as built) is not ticked", exact=False
        ).wait_for()
        assert session.loaded_tuning is None or session.tuning.current is None

        _type(page, "Target yaw rate (°/s)", "2")
        _type(page, "Target lateral speed (cm/s)", "0.5")
        _type(page, "Budget: trials (0: no limit)", "2")
        _type(page, "Workers (parallel evaluations)", "1")
        _type(page, "Perturbed worlds per trial", "1")
        _type(page, "Cycles per world (gait cycles)", "1")
        for label in NOT_FREE:
            page.get_by_text(label, exact=True).click()
        wait_until(
            lambda: (
                (c.trials.value, c.workers.value, c.worlds.value, c.cycles.value) == (2, 1, 1, 1)
            ),
            what="the budget on the server",
        )
        wait_until(
            lambda: [f for f, box in c.free.items() if box.value] == ["swing_height_m", "duty"],
            what="swing height and duty free",
        )
        assert not page.get_by_text("Period bounds (s)").is_visible()  # hidden with its box
        assert not page.get_by_text("Try knees: flipped", exact=True).is_visible()
        wait_until(
            lambda: (c.target_yaw_rate.value, c.target_lateral_speed.value) == (2.0, 0.5),
            what="the turning and sideways targets on the server",
        )

        page.get_by_role("button", name="Start tuning").click()
        # Progress while it runs: trials done against the budget, the bar moving.
        page.get_by_text("of 2 done", exact=False).first.wait_for()
        page.get_by_text("Done: the budget of 2 trials is used.").wait_for(
            timeout=TUNING_TIMEOUT_S * 1000
        )
        run = session.tuning.current
        assert run is not None and not run.running
        assert run.spec.target_yaw_rate_rad_s == pytest.approx(math.radians(2.0))
        assert run.spec.target_lateral_speed_mps == pytest.approx(0.005)
        assert "knee_sign" not in [p.name for p in run.spec.free]
        status = run.status()
        assert status.finished == 2 and status.error is None
        text = page.inner_text("body")
        assert "2 of 2 done" in text
        assert f"Best score so far: {status.best.score:.3g}" in text
        bar = page.get_by_role("button", name="Stop tuning").locator(
            "xpath=following::*[@role='progressbar'][1]"
        )
        assert bar.get_attribute("aria-valuenow") == "100"
        wait_until(lambda: _chart_points(page, c.history) >= 1, what="the history chart's points")
        complete = [r for r in run.history() if r.state == "complete"]
        assert _chart_points(page, c.history) == len(complete)

        best = run.best()
        assert best is not None and best.params is not None
        tuned = best.params
        # The sliders can only move if the best is not the start (3 cm, 50 %).
        assert (tuned.swing_height_m, tuned.duty) != (0.03, 0.5)
        open_tab(page, "Design")
        assert slider_value(page, "Swing height (cm)") == pytest.approx(3.0)

        open_tab(page, "Physics and tuning")
        page.get_by_role("button", name="Apply the best gait").click()
        wait_until(lambda: session.params == tuned, what="the tuned gait in the session")
        page.get_by_text(f"Applied trial {best.number}").wait_for()
        open_tab(page, "Design")
        wait_until(
            lambda: (
                slider_value(page, "Swing height (cm)")
                == pytest.approx(100 * tuned.swing_height_m, abs=1e-4)
            ),
            what="the swing height slider at the tuned value",
        )
        assert slider_value(page, "Duty (% support)") == pytest.approx(100 * tuned.duty, abs=1e-4)
        # The physics check runs the tuned gait, with the simulated robot shown.
        physics = designer.physics
        wait_until(
            lambda: physics.result is not None and physics.result.is_for(session.plan),
            what="the physics check of the tuned gait",
        )
        wait_until(
            lambda: physics.ghost is not None and physics.ghost.frame.visible,
            what="the simulated robot shown",
        )
        assert physics.controls.show_robot.value
        page.close()
