"""Driving in real headless Chromium: keys on the API's /drive page move the robot the
designer draws, Space stops it; the designer's Drive panel starts, steers and stops it."""

from __future__ import annotations

import math

import numpy as np
import pytest
import viser.transforms as tf

from app.api import ApiSettings, create_app
from app.api.server import ApiServer
from app.runtime.session import Session
from tests.support.browser_helpers import (
    folder_title,
    free_port,
    open_designer,
    open_tab,
    running_designer,
    slider_thumb,
    slider_value,
    wait_until,
)

pytestmark = pytest.mark.browser


@pytest.fixture
def served():
    session = Session()
    api_port = free_port()
    settings = ApiSettings(port=api_port)
    # Paused: the drive draws the driven robot whether or not the preview plays.
    with running_designer(session, settings=settings, playing=False) as designer:
        api = ApiServer(create_app(session, settings), "127.0.0.1", api_port)
        api.start()
        try:
            yield session, designer, api
        finally:
            session.stop()
            api.stop()


def _drawn_body(designer) -> tuple[float, float, float]:
    """The designer's drawn body: x, y (m) and heading (rad)."""
    x, y, _ = np.asarray(designer.scene.base.position, dtype=float)
    yaw = tf.SO3(np.asarray(designer.scene.base.wxyz, dtype=float)).as_rpy_radians().yaw
    return float(x), float(y), float(yaw)


def test_keys_on_the_drive_page_move_the_robot_in_the_designer(chromium, served):
    session, designer, api = served
    page = chromium.new_page(viewport={"width": 400, "height": 800})  # a phone's width
    try:
        page.goto(f"{api.url}/drive")
        page.get_by_text("Connected", exact=True).wait_for()
        page.get_by_role("button", name="Start", exact=True).click()
        wait_until(lambda: session.drive.active, what="the drive started")
        wait_until(lambda: designer.drive.showing_drive, what="the designer shows the drive")

        page.keyboard.down("KeyW")  # held: the page keeps sending
        wait_until(lambda: _drawn_body(designer)[0] > 0.03, what="walked 3 cm")
        assert session.drive.status().command.forward_mps == pytest.approx(0.08)
        # Still walking after several dead-man periods (0.5 s, 4 cm at 8 cm/s): the held key
        # keeps it alive.
        x_before = _drawn_body(designer)[0]
        wait_until(lambda: _drawn_body(designer)[0] > x_before + 0.08, what="8 cm more")
        status = session.drive.status()
        assert not status.deadman_tripped and status.commanded.forward_mps > 0.05
        _, y, yaw = _drawn_body(designer)
        assert abs(y) < 0.01 and abs(yaw) < math.radians(2)  # straight ahead
        assert page.locator("#forward-out").inner_text() == "8.0"
        page.keyboard.up("KeyW")
        wait_until(lambda: session.drive.status().command.forward_mps == 0.0, what="key let go")
        wait_until(lambda: session.drive.status().standing, what="back to a stand")

        page.keyboard.down("KeyQ")  # turn left on the spot
        wait_until(lambda: _drawn_body(designer)[2] > math.radians(10), what="turned 10°")
        page.keyboard.up("KeyQ")
        page.keyboard.down("KeyD")  # and step right
        wait_until(lambda: session.drive.status().commanded.lateral_mps < -0.01, what="right")
        page.keyboard.press("Space")  # stops, though D is still held
        wait_until(lambda: not session.drive.active, what="stopped")
        page.keyboard.up("KeyD")
        stopped = _drawn_body(designer)
        assert session.drive.status().command.lateral_mps == 0.0
        wait_until(lambda: page.locator("#s-active").inner_text() == "stopped", what="page says")
        page.wait_for_timeout(600)
        assert _drawn_body(designer) == pytest.approx(stopped, abs=1e-9)  # it stays put
        assert not session.drive.active
    finally:
        page.close()


def test_the_drive_panel_starts_steers_and_stops(chromium, served):
    session, designer, _api = served
    page = open_designer(chromium, designer)
    try:
        open_tab(page, "Drive")
        folder_title(page, "Drive").click()  # the folder opens
        page.get_by_role("button", name="Start driving").click()
        wait_until(lambda: session.drive.active, what="the drive started")
        thumb = slider_thumb(page, "Forward (cm/s)")
        thumb.focus()
        for _ in range(40):  # 0.5 cm/s a step, until the page shows 6 cm/s
            if slider_value(page, "Forward (cm/s)") >= 6.0:
                break
            # To the focused thumb: the locator's press would first wait for the thumb to
            # hold still over two frames, which the walking robot's software-drawn frames
            # stretch to seconds.
            page.keyboard.press("ArrowRight")
        assert slider_value(page, "Forward (cm/s)") == pytest.approx(6.0)
        wait_until(
            lambda: session.drive.status().command.forward_mps == pytest.approx(0.06),
            what="6 cm/s",
        )
        # The designer keeps its own command alive while its tab is open: it walks on for
        # several dead-man periods (0.5 s, 3 cm at 6 cm/s).
        x_set = _drawn_body(designer)[0]
        wait_until(lambda: _drawn_body(designer)[0] > x_set + 0.08, what="8 cm more")
        assert not session.drive.status().deadman_tripped
        page.get_by_role("button", name="⟲ turn left").click()
        wait_until(lambda: session.drive.status().command.yaw_rate_rad_s > 0.1, what="turning")
        page.get_by_role("button", name="Stop driving").click()
        wait_until(lambda: not session.drive.active, what="stopped")
        assert session.drive.status().standing
        assert designer.drive.controls.sliders["forward"].value == 0.0
        page.get_by_role("button", name="Back to the gait preview").click()
        wait_until(lambda: not designer.drive.showing_drive, what="the preview again")
    finally:
        page.close()
