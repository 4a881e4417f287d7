"""The designer's velocity command sliders and gait dropdown, on a real viser server."""

from __future__ import annotations

import math

import numpy as np
import pytest
import viser.transforms as tf

from app.planning.gait_library import GAITS
from app.runtime.session import Session
from app.ui.controls import GAIT_FIELDS
from tests.support.browser_helpers import running_designer, wait_until


def test_command_sliders_have_friendly_units_in_their_labels():
    labels = {spec.field: spec.label for spec in GAIT_FIELDS}
    assert labels["lateral_stride_m"] == "Lateral stride (cm)"
    assert labels["yaw_rate_rad_s"] == "Yaw rate (°/s)"
    yaw = next(spec for spec in GAIT_FIELDS if spec.field == "yaw_rate_rad_s")
    assert yaw.to_display(0.5) == pytest.approx(math.degrees(0.5))
    assert yaw.to_si(30.0) == pytest.approx(math.radians(30.0))


def test_the_controls_follow_the_session_and_the_dropdown_changes_the_gait():
    session = Session()
    with running_designer(session) as designer:
        session.update(yaw_rate_rad_s=0.5, lateral_stride_m=0.02, gait="pace")
        wait_until(lambda: designer.gait.gait.value == "pace", what="dropdown shows pace")
        assert designer.gait.sliders["yaw_rate_rad_s"].value == pytest.approx(28.647890)
        assert designer.gait.sliders["lateral_stride_m"].value == pytest.approx(2.0)
        # Choosing the walk in the dropdown brings its offsets and its default duty.
        designer.gait.gait.value = "walk"
        wait_until(lambda: session.params.gait == "walk", what="session walks")
        assert session.params.phase_offsets == GAITS["walk"].phase_offsets
        assert session.params.duty == GAITS["walk"].default_duty
        wait_until(lambda: designer.gait.sliders["duty"].value == pytest.approx(80.0))


def test_the_designer_turns_the_drawn_body_with_the_plan():
    session = Session()
    with running_designer(session) as designer:
        designer.set_playing(False)
        session.update(stride_m=0.0, yaw_rate_rad_s=0.5)  # turning on the spot
        wait_until(lambda: designer._shown_params.yaw_rate_rad_s == 0.5, what="turning plan shown")
        designer.playback.time.value = 0.8
        wait_until(lambda: designer._t_s % 1.0 == pytest.approx(0.8), what="scrubbed")

        def drawn_yaw() -> float:
            return float(tf.SO3(np.asarray(designer.scene.base.wxyz)).as_rpy_radians().yaw)

        wait_until(
            lambda: drawn_yaw() == pytest.approx(0.5 * designer._t_s, abs=1e-9),
            what="the body turned by the plan's heading",
        )
        assert drawn_yaw() > 0.35
        assert np.linalg.norm(designer.scene.base.position[:2]) < 1e-9  # on the spot


def test_the_drive_panel_says_when_the_command_is_clipped():
    session = Session()
    with running_designer(session) as designer:
        panel = designer.drive
        panel.controls.sliders["forward"].value = 30.0  # 30 cm/s: more than the legs can walk
        assert session.drive.status().command.forward_mps == pytest.approx(0.3)
        panel.start()
        wait_until(lambda: session.drive.status().clipped is not None, what="clipped")
        wait_until(
            lambda: panel.controls.notice.content.startswith("**Clipped:**"), what="the notice"
        )
        assert session.drive.status().clipped in panel.controls.notice.content
        assert session.drive.status().commanded.forward_mps < 0.3
        panel.stop()
        wait_until(lambda: not session.drive.active, timeout_s=20, what="stopped")
        assert session.drive.status().command.forward_mps == 0.0
