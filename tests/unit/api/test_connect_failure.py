"""A connect that fails keeps the working link (the new one is opened first, and swapped in only
once open) and records the error in ``last_error``; reopening the very device in use, which must
be closed first, says that the link is gone. Through the controller, the API and the designer."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.planning.gait import GaitParams, plan
from app.runtime.session import Session
from app.servo.backends import BackendError
from app.servo.controller import ServoController
from app.servo.streamer import StreamState
from tests.support.browser_helpers import running_designer
from tests.support.servo_emulator import PtyEmulator

FAST = GaitParams(stride_m=0.06, period_s=0.5, keyframes=10)


def test_controller_keeps_the_sim_link_and_records_the_error(tmp_path):
    controller = ServoController()
    controller.connect("sim")
    missing = str(tmp_path / "ttyUSB9")
    with pytest.raises(BackendError) as info:
        controller.connect("ssc32", missing)
    message = str(info.value)
    assert f"{missing}: cannot open" in message and "still connected to virtual" in message
    assert controller.connected and controller.connection().kind == "sim"
    assert controller.status().error == message
    controller.upload(plan(FAST), cycles=1)
    assert controller.wait(10).state is StreamState.DONE
    assert controller.sim_pose().frames == FAST.keyframes
    assert controller.status().error is None  # cleared by the upload that worked
    with pytest.raises(BackendError):
        controller.connect("maestro", missing)
    controller.connect("sim")
    assert controller.status().error is None  # and by a connect that worked
    controller.disconnect()


def test_controller_keeps_a_serial_link_when_another_port_fails(tmp_path):
    controller = ServoController()
    with PtyEmulator("ssc32", range(12)) as emulator:
        controller.connect("ssc32", emulator.path)
        with pytest.raises(BackendError, match="still connected to " + emulator.path):
            controller.connect("maestro", str(tmp_path / "nothing"))
        assert controller.connection().port == emulator.path and controller.connected
        controller.upload(plan(FAST), cycles=1)
        assert controller.wait(10).state is StreamState.DONE
        assert emulator.wait_frames(FAST.keyframes)
        controller.disconnect()


def test_reopening_the_same_device_that_fails_says_the_link_is_gone(tmp_path):
    link = tmp_path / "ttyTROTTER0"
    controller = ServoController()
    emulator = PtyEmulator("ssc32", range(12), link=link)
    controller.connect("ssc32", str(link))
    emulator.close()  # unplugged: the device name is gone too
    with pytest.raises(BackendError) as info:
        controller.connect("ssc32", str(link))
    assert "cannot open" in str(info.value)
    assert "not connected: the previous link to this device was closed first" in str(info.value)
    assert not controller.connected
    assert controller.status().error == str(info.value)
    with PtyEmulator("ssc32", range(12), link=link) as replugged:
        controller.connect("ssc32", str(link))
        assert controller.status().error is None
        controller.upload(plan(FAST), cycles=1)
        assert controller.wait(10).state is StreamState.DONE
        assert replugged.wait_frames(FAST.keyframes)
        controller.disconnect()


def test_api_502_keeps_the_sim_link_and_reports_last_error(client: TestClient, session: Session):
    before = client.get("/api/servo-link").json()
    assert before["connected"] and before["last_error"] is None
    reply = client.post(
        "/api/servo-link/connect", json={"backend": "maestro", "port": "/nonexistent"}
    )
    assert reply.status_code == 502
    detail = reply.json()["detail"]
    assert "/nonexistent: cannot open" in detail and "still connected to virtual" in detail
    status = client.get("/api/servo-link").json()
    assert status["connected"] is True and status["backend"] == "sim"
    assert status["last_error"] == detail
    frames = session.servo.sim_pose().frames
    assert client.post("/api/servo-link/upload", json={"cycles": 1}).status_code == 200
    session.servo.wait(10)
    assert session.servo.sim_pose().frames == frames + session.plan.params.keyframes
    assert client.get("/api/servo-link").json()["last_error"] is None


def test_the_designer_shows_the_failed_connect_and_keeps_the_sim(tmp_path):
    session = Session()
    with running_designer(session) as designer:
        panel = designer.servo_link_panel
        panel.robot.backend.value = "maestro"
        panel.robot.port.value = str(tmp_path / "nothing")
        assert panel.connect() is False
        assert "cannot open" in panel.robot.notice.content
        assert "still connected to virtual" in panel.robot.notice.content
        assert session.servo.connected and session.servo.connection().kind == "sim"
        panel.refresh_status()
        assert "cannot open" in panel.robot.status.content  # the status shows last_error too
