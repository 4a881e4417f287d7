"""The Robot and Calibration panels' logic, driven through their handles without a browser."""

from __future__ import annotations

import pytest

from app.api.deps import ApiSettings, remote_hardware_refusal
from app.runtime.session import Session
from app.servo.streamer import StreamState
from tests.support.browser_helpers import running_designer, wait_until


def test_remote_hardware_needs_the_flag():
    remote = ApiSettings(host="0.0.0.0")
    assert remote_hardware_refusal(remote, "sim") is None
    message = remote_hardware_refusal(remote, "ssc32")
    assert message and "--allow-remote-hardware" in message
    assert (
        remote_hardware_refusal(ApiSettings(host="0.0.0.0", allow_remote_hardware=True), "ssc32")
        is None
    )
    assert remote_hardware_refusal(ApiSettings(host="127.0.0.1"), "maestro") is None


def test_panel_refuses_remote_hardware_and_keeps_the_sim_link():
    session = Session()
    with running_designer(session) as designer:
        designer.settings.host = "0.0.0.0"
        panel = designer.servo_link_panel
        panel.robot.backend.value = "ssc32"
        panel.robot.port.value = "/dev/ttyUSB0"
        assert panel.connect() is False
        assert "--allow-remote-hardware" in panel.robot.notice.content
        assert session.servo.connection().kind == "sim" and session.servo.connected


def test_panel_upload_refuses_an_infeasible_gait_without_sending():
    session = Session()
    with running_designer(session) as designer:
        panel = designer.servo_link_panel
        session.update(swing_height_m=0.08)
        assert panel.upload() is False
        assert "refused" in panel.robot.notice.content and "frame" in panel.robot.notice.content
        assert session.servo.sim_pose().frames == 0


def test_panel_upload_and_stop():
    session = Session()
    with running_designer(session) as designer:
        panel = designer.servo_link_panel
        panel.robot.cycles.value = 2
        assert panel.upload() is True
        wait_until(lambda: session.servo.status().stream.frames_sent > 2, 10, "streaming")
        panel.stop()
        wait_until(lambda: session.servo.status().stream.state == StreamState.STOPPED, 5)


def test_calibration_nudge_moves_the_servo_and_save_writes_the_map(tmp_path):
    session = Session()
    with running_designer(session) as designer:
        calibration = designer.servo_link_panel.calibration
        calibration.joint.value = "RF_knee"
        frames = session.servo.sim_pose().frames
        calibration.neutral.value = 1520
        assert session.servo.servo_map.joints["RF_knee"].neutral_us == 1520
        wait_until(lambda: session.servo.sim_pose().frames > frames, 5, "the nudge pose")
        calibration.direction.value = "-1"
        assert session.servo.servo_map.joints["RF_knee"].direction == -1
        calibration.joint.value = "LF_hip"
        assert calibration.neutral.value == 1500  # shows the picked joint, changes nothing
        assert session.servo.servo_map.joints["LF_hip"].neutral_us == 1500
        target = tmp_path / "servo_map.json"
        session.servo.save_servo_map(target)
        assert '"RF_knee"' in target.read_text()


@pytest.mark.parametrize("cycles", [0, 5000])
def test_panel_refuses_cycles_out_of_range(cycles):
    with running_designer() as designer:
        panel = designer.servo_link_panel
        panel.robot.cycles._impl.value = cycles  # what a crafted client could send
        assert panel.upload() is False
        assert "cycles must be" in panel.robot.notice.content


def test_panel_refuses_keyframes_faster_than_any_servo():
    session = Session()
    with running_designer(session) as designer:
        session.update(stride_m=0.0, swing_height_m=0.0, period_s=0.2, keyframes=100)
        assert session.plan.feasible and session.plan.keyframe_interval_s < 0.005
        assert designer.servo_link_panel.upload() is False
        assert "minimum" in designer.servo_link_panel.robot.notice.content
        assert session.servo.sim_pose().frames == 0
