"""The Servo link panel in real headless Chromium: upload to the sim controller, then press Stop."""

from __future__ import annotations

import pytest

from app.runtime.session import Session
from app.servo.streamer import StreamState
from tests.support.browser_helpers import open_designer, open_tab, running_designer, wait_until

pytestmark = pytest.mark.browser


def test_upload_to_sim_then_stop_from_the_page(chromium):
    session = Session()
    with running_designer(session, playing=False) as designer:
        page = open_designer(chromium, designer)
        open_tab(page, "Robot and servos")
        designer.servo_link_panel.robot.cycles.value = 200  # long enough to be stopped mid-stream
        page.get_by_role("button", name="Upload & play").click()
        wait_until(lambda: session.servo.status().stream.frames_sent >= 3, what="frames streaming")
        stream = session.servo.status().stream
        assert stream.state == StreamState.STREAMING
        assert stream.frames_total == 200 * session.params.keyframes
        page.get_by_role("button", name="STOP servos").click()
        wait_until(
            lambda: session.servo.status().stream.state == StreamState.STOPPED, what="stopped"
        )
        stopped = session.servo.status().stream
        assert stopped.frames_sent < stopped.frames_total
        interval = session.plan.keyframe_interval_s
        assert stopped.stop_latency_s is not None and stopped.stop_latency_s <= interval + 0.05
        pose = session.servo.sim_pose()
        assert pose.frames == stopped.frames_sent  # the virtual controller decoded every frame
        page.get_by_text("Stream: stopped").wait_for()
        page.close()
