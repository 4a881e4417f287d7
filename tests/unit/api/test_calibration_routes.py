"""GET and PUT /api/calibration: the whole servo map validated, saved atomically, or refused
with the saved file and the map in use left as they were."""

from __future__ import annotations

import copy
import json

import pytest
from fastapi.testclient import TestClient

from app.runtime.session import Session
from app.servo.calibration import SERVO_MAP_FILE, load_servo_map

PWM_JOINT = {"direction": 1, "neutral_us": 1500.0, "us_per_rad": 424.4, "min_us": 500.0,
             "max_us": 2500.0}  # fmt: skip


def saved_path(session: Session):
    return session.servo.robot_dir / SERVO_MAP_FILE


def test_get_is_the_map_in_use(client: TestClient, session: Session):
    document = client.get("/api/calibration").json()
    assert document == session.servo.servo_map.model_dump(mode="json")
    assert list(document["joints"]) == session.robot.joint_names


def test_put_applies_and_saves_the_map(client: TestClient, session: Session):
    document = client.get("/api/calibration").json()
    document["joints"]["LF_knee"].update(neutral_us=1520.0, direction=-1)
    document["joints"]["RF_hip"]["channel"], document["joints"]["LH_knee"]["channel"] = 11, 3
    reply = client.put("/api/calibration", json=document)
    assert reply.status_code == 200, reply.text
    assert reply.json() == document
    knee = session.servo.servo_map.joints["LF_knee"]
    assert knee.neutral_us == 1520.0 and knee.direction == -1
    in_use = session.servo.servo_map
    assert load_servo_map(saved_path(session)) == in_use
    assert client.get("/api/calibration").json() == document
    # The virtual controller reads pulses through the new map: the swapped channels land right.
    assert client.post("/api/servo-link/upload", json={"cycles": 1}).status_code == 200
    session.servo.wait(5)
    pose = session.servo.sim_pose()
    expected = session.plan.joint_angles_rad[-1]
    assert abs(pose.target_angles_rad[1, 0] - expected[1, 0]) < 3e-3  # RF_hip on channel 11
    assert abs(pose.target_angles_rad[0, 2] - expected[0, 2]) < 3e-3  # LF_knee reversed


def _edit(document: dict, path: tuple, value) -> dict:
    edited = copy.deepcopy(document)
    target = edited
    for key in path[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return edited


BAD_EDITS = [
    (("joints", "LF_hip"), KeyError, "missing joint LF_hip"),
    (("joints", "LF_tail"), {**PWM_JOINT, "channel": 20}, "unknown joint LF_tail"),
    (("joints", "RF_knee", "channel"), 0, "already used"),
    (("joints", "RF_knee", "channel"), 254, "less than or equal to 253"),
    (("joints", "RH_hip", "min_us"), 2600.0, "must be below max_us"),
    (("joints", "RH_hip", "neutral_us"), 2550.0, "neutral_us"),
    (("joints", "LH_shoulder", "direction"), 0, "direction"),
    (("joints", "LH_shoulder", "us_per_rad"), -5.0, "greater than 0"),
    (("joints", "LH_shoulder", "us_per_rad"), "fast", "valid number"),
    (("joints", "LH_shoulder", "trim"), 3, "trim"),
    (("robot",), "big_dog", "the robot is 'little_quadruped'"),
    (("robot",), KeyError, "robot"),
    (("joints",), [], "valid dictionary"),
]


@pytest.mark.parametrize(("path", "value", "message"), BAD_EDITS)
def test_a_bad_map_gets_422_and_changes_nothing(client, session, path, value, message):
    saved = saved_path(session).read_bytes()
    in_use = session.servo.servo_map
    document = _edit(client.get("/api/calibration").json(), path, value)
    reply = client.put("/api/calibration", json=document)
    assert reply.status_code == 422, reply.text
    errors = reply.json()["errors"]
    assert errors[0]["loc"][0] == "body"
    text = json.dumps(errors)
    assert message in text, text
    assert any(path[0] in e["loc"] for e in errors)  # located at the field, under the body
    assert saved_path(session).read_bytes() == saved
    assert session.servo.servo_map is in_use


@pytest.mark.parametrize(
    "content",
    [b"", b"{", b"null", b'"map"', b"[]", json.dumps({"a" * 10_000: 1}).encode()],
)
def test_garbage_bodies_leave_the_file_intact(client, session, content):
    saved = saved_path(session).read_bytes()
    reply = client.put(
        "/api/calibration", content=content, headers={"content-type": "application/json"}
    )
    assert reply.status_code == 422
    assert saved_path(session).read_bytes() == saved


def test_put_while_streaming_is_409_and_changes_nothing(client, session):
    saved = saved_path(session).read_bytes()
    document = client.get("/api/calibration").json()
    document["joints"]["LF_hip"]["neutral_us"] = 1510.0
    assert client.post("/api/servo-link/upload", json={"cycles": None}).status_code == 200
    reply = client.put("/api/calibration", json=document)
    assert reply.status_code == 409 and "stop first" in reply.json()["detail"]
    assert saved_path(session).read_bytes() == saved
    assert session.servo.servo_map.joints["LF_hip"].neutral_us == 1500.0
    client.post("/api/servo-link/stop")
    assert client.put("/api/calibration", json=document).status_code == 200


def test_a_map_that_cannot_be_saved_is_not_applied(client, session):
    in_use = session.servo.servo_map
    path = saved_path(session)
    path.unlink()
    path.mkdir()  # the rename onto it fails, even for root
    document = client.get("/api/calibration").json()
    document["joints"]["LF_hip"]["neutral_us"] = 1510.0
    reply = client.put("/api/calibration", json=document)
    assert reply.status_code == 503 and "cannot save" in reply.json()["detail"]
    assert session.servo.servo_map is in_use
    assert path.is_dir() and not list(path.iterdir())
