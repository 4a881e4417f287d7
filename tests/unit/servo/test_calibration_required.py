"""Every field of every joint of a servo map is required: a map that leaves one out is refused
naming the joint and the field, by the file loader, ``trotter upload``, the REST API and the
designer, and nothing reaches a servo. (A missing field used to be filled in with the 270° PWM
defaults, so an LX-16A knee was sent 2190 µs instead of 1777.)"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.model.robot import DEFAULT_ROBOT_DIR
from app.runtime.session import Session
from app.servo.calibration import (
    JOINT_FIELDS,
    LX16A_SERVO_MAP_FILE,
    SERVO_MAP_FILE,
    CalibrationError,
    load_servo_map,
    robot_servo_map,
    servo_map_from_dict,
)
from tests.support.browser_helpers import running_designer
from tests.support.servo_emulator import PtyEmulator

REPO = Path(__file__).resolve().parents[3]


def _without(name: str, joint: str, *fields: str) -> dict:
    """The shipped map ``name`` with ``fields`` of ``joint`` removed."""
    document = json.loads((DEFAULT_ROBOT_DIR / name).read_text())
    for field in fields:
        del document["joints"][joint][field]
    return document


def _write(path: Path, document: dict) -> Path:
    path.write_text(json.dumps(document, indent=2))
    return path


def test_every_joint_field_is_one_of_the_six():
    assert JOINT_FIELDS == ("channel", "direction", "neutral_us", "us_per_rad", "min_us", "max_us")


@pytest.mark.parametrize("field", JOINT_FIELDS)
def test_the_loader_refuses_a_missing_field_naming_joint_and_field(tmp_path, field):
    path = _write(tmp_path / SERVO_MAP_FILE, _without(SERVO_MAP_FILE, "RF_knee", field))
    with pytest.raises(CalibrationError) as info:
        load_servo_map(path)
    message = str(info.value)
    assert f"joint RF_knee: {field} is missing" in message, message
    assert "\n" not in message and message.startswith(str(path))


def test_an_lx16a_map_missing_two_knee_fields_gets_no_pwm_defaults(tmp_path):
    document = _without(LX16A_SERVO_MAP_FILE, "LF_knee", "neutral_us", "us_per_rad")
    with pytest.raises(CalibrationError, match="joint LF_knee: neutral_us, us_per_rad are missing"):
        servo_map_from_dict(document, "lx16a map")
    folder = tmp_path / "robot"
    folder.mkdir()
    _write(folder / LX16A_SERVO_MAP_FILE, document)
    with pytest.raises(CalibrationError, match="LF_knee: neutral_us, us_per_rad"):
        robot_servo_map(folder, "lx16a")


def _upload(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "app", "upload", "--no-realtime", "--cycles", "1", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    ("backend", "name", "joint", "fields"),
    [
        ("ssc32", SERVO_MAP_FILE, "RF_knee", ("us_per_rad",)),
        ("lx16a", LX16A_SERVO_MAP_FILE, "LF_knee", ("neutral_us", "us_per_rad")),
    ],
)
def test_upload_refuses_the_map_in_one_line_and_sends_nothing(
    tmp_path, backend, name, joint, fields
):
    calibration = _write(tmp_path / name, _without(name, joint, *fields))
    with PtyEmulator(backend, range(1, 13) if backend == "lx16a" else range(12)) as emulator:
        done = _upload(
            "--backend", backend, "--port", emulator.path, "--calibration", str(calibration)
        )
        time.sleep(0.2)
        assert emulator.bytes_received == 0
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert f"joint {joint}: {', '.join(fields)}" in lines[0] and "missing" in lines[0]
    assert "Traceback" not in done.stderr and "sent" not in done.stdout


@pytest.mark.parametrize("field", JOINT_FIELDS)
def test_put_calibration_refuses_a_missing_field_and_keeps_the_file(
    client: TestClient, session: Session, field
):
    saved = session.servo.robot_dir / SERVO_MAP_FILE
    before = saved.read_bytes()
    in_use = session.servo.servo_map
    document = client.get("/api/calibration").json()
    del document["joints"]["RF_knee"][field]
    reply = client.put("/api/calibration", json=document)
    assert reply.status_code == 422, reply.text
    (error,) = reply.json()["errors"]  # exactly one problem, located at the joint's field
    assert error["loc"] == ["body", "joints", "RF_knee", field]
    assert error["type"] == "missing" and error["msg"] == "Field required"
    assert saved.read_bytes() == before
    assert session.servo.servo_map is in_use


def _break_lx16a_map(session: Session) -> None:
    _write(
        session.servo.robot_dir / LX16A_SERVO_MAP_FILE,
        _without(LX16A_SERVO_MAP_FILE, "LF_knee", "neutral_us", "us_per_rad"),
    )


def test_connect_refuses_a_robot_map_missing_fields_keeps_the_link_and_sends_nothing(
    client: TestClient, session: Session
):
    _break_lx16a_map(session)
    frames_before = session.servo.sim_pose().frames
    with PtyEmulator("lx16a", range(1, 13)) as emulator:
        reply = client.post(
            "/api/servo-link/connect", json={"backend": "lx16a", "port": emulator.path}
        )
        assert reply.status_code == 409, reply.text
        detail = reply.json()["detail"]
        assert "joint LF_knee: neutral_us, us_per_rad are missing" in detail
        assert "\n" not in detail and "still connected to virtual" in detail
        status = client.get("/api/servo-link").json()
        assert status["connected"] and status["backend"] == "sim"
        assert "LF_knee" in status["last_error"]
        assert client.post("/api/servo-link/upload", json={"cycles": 1}).status_code == 200
        session.servo.wait(10)
        time.sleep(0.2)
        assert emulator.bytes_received == 0
    assert session.servo.sim_pose().frames > frames_before  # the kept sim link still works
    assert client.get("/api/servo-link").json()["last_error"] is None  # the upload succeeded


def test_the_designer_refuses_the_map_naming_joint_and_field_and_sends_nothing(tmp_path):
    from tests.support.api_helpers import session_in

    session = session_in(tmp_path / "robot")
    _break_lx16a_map(session)
    with PtyEmulator("lx16a", range(1, 13)) as emulator, running_designer(session) as designer:
        panel = designer.servo_link_panel
        panel.robot.backend.value = "lx16a"
        panel.robot.port.value = emulator.path
        assert panel.connect() is False
        for shown in (panel.robot.notice.content, panel.calibration.message.content):
            assert "joint LF_knee: neutral_us, us_per_rad are missing" in shown, shown
        assert session.servo.connection().kind == "sim" and session.servo.connected
        # The sim keeps its complete map: the knee's neutral is still the shipped one.
        assert np.isclose(session.servo.servo_map.joints["LF_knee"].neutral_us, 1500.0)
        time.sleep(0.2)
        assert emulator.bytes_received == 0
