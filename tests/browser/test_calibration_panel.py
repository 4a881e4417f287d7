"""The Calibration panel in real headless Chromium, with a pty emulator as the controller:
nudging a joint's neutral pulse moves that servo live, Save writes the changed value to the map
file, and the neutral-pose and stand-pose buttons send exactly those poses."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.servo.calibration import SERVO_MAP_FILE
from app.servo.poses import stand_pose, zero_pose
from tests.support.api_helpers import session_in
from tests.support.browser_helpers import (
    STATE_TIMEOUT_S,
    open_designer,
    open_tab,
    running_designer,
    slider_thumb,
    wait_until,
)
from tests.support.servo_emulator import PtyEmulator

pytestmark = pytest.mark.browser

JOINT = "RH_shoulder"
NUDGE_STEPS = 7  # 1 µs each


def _pulses(frame, channels) -> np.ndarray:
    """A received frame's pulses in joint order."""
    return np.array([frame.pulses_us[channel] for channel in channels])


def test_nudge_save_and_the_pose_buttons(chromium, tmp_path):
    session = session_in(tmp_path / "robot")
    saved = session.servo.robot_dir / SERVO_MAP_FILE
    original = json.loads(saved.read_text())
    with (
        PtyEmulator("ssc32", range(12)) as emulator,
        running_designer(session, playing=False) as designer,
    ):
        session.servo.connect("ssc32", emulator.path)
        calibration = designer.servo_link_panel.calibration
        page = open_designer(chromium, designer)
        open_tab(page, "Robot and servos")
        page.get_by_text("Calibration", exact=True).click()
        page.get_by_label("Joint").first.click()
        page.get_by_role("option", name=JOINT, exact=True).click()
        wait_until(lambda: calibration.joint.value == JOINT, what=f"{JOINT} picked")

        # Nudge the neutral pulse in the page: the servo is sent the neutral pose each time.
        start_us = original["joints"][JOINT]["neutral_us"]
        thumb = slider_thumb(page, "Neutral pulse (µs)")
        thumb.focus()
        for _ in range(NUDGE_STEPS):
            thumb.press("ArrowRight")
        nudged_us = start_us + NUDGE_STEPS
        wait_until(
            lambda: session.servo.servo_map.joints[JOINT].neutral_us == nudged_us, what="nudged"
        )
        channel = session.servo.servo_map.joints[JOINT].channel
        assert emulator.wait_for(
            lambda emu: emu.frames and emu.frames[-1].pulses_us[channel] == nudged_us,
            STATE_TIMEOUT_S,
        ), "the nudged neutral pulse never reached the servo"
        assert json.loads(saved.read_text()) == original  # nothing saved yet

        page.get_by_role("button", name="Save calibration").click()
        page.get_by_text(f"Saved the calibration to {SERVO_MAP_FILE}").wait_for()
        expected = json.loads(json.dumps(original))
        expected["joints"][JOINT]["neutral_us"] = nudged_us
        assert json.loads(saved.read_text()) == expected  # that value changed, nothing else

        servo_map = session.servo.servo_map
        for button, pose in (
            ("Send the stand pose", stand_pose(session.robot, session.params.body_height_m)),
            ("Send the neutral pose (all joints 0 rad)", zero_pose()),
        ):
            sent = len(emulator.frames)
            page.get_by_role("button", name=button).click()
            assert emulator.wait_frames(sent + 1, STATE_TIMEOUT_S), f"{button}: nothing arrived"
            got = _pulses(emulator.frames[-1], servo_map.channels)
            want = servo_map.angles_to_pulses(pose)
            # The SSC-32 carries whole microseconds.
            assert np.all(np.abs(got - want) <= 0.5 + 1e-9), (button, got - want)
            page.get_by_text("Sent. Save when the robot looks right.").wait_for()
        assert emulator.frames[-1].pulses_us[channel] == nudged_us
        stand = _pulses(emulator.frames[-2], servo_map.channels)
        assert np.ptp(stand) > 100  # the stand pose bends the legs: not the neutral pulses
        session.servo.disconnect()
        page.close()
