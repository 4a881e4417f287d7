"""The servo settings in robot.json and the servo model they give in MuJoCo."""

from __future__ import annotations

import json
import shutil

import mujoco
import numpy as np
import pytest

from app.model.robot import DEFAULT_ROBOT_DIR, RobotModelError, default_robot, load_robot
from app.physics import build_model


def _robot_folder(tmp_path, servo: dict):
    settings = json.loads((DEFAULT_ROBOT_DIR / "robot.json").read_text())
    settings["servo"] = servo
    shutil.copy(DEFAULT_ROBOT_DIR / settings["urdf"], tmp_path / settings["urdf"])
    (tmp_path / "robot.json").write_text(json.dumps(settings))
    return tmp_path


OLD_STYLE = {"name": "old", "seconds_per_60deg": 0.12, "stall_torque_nm": 1.5}


def test_a_servo_section_without_the_new_fields_still_loads(tmp_path):
    servo = load_robot(_robot_folder(tmp_path, OLD_STYLE)).servo
    assert servo.full_torque_error_deg == 5.0
    assert servo.armature_kg_m2 == 0.0
    assert servo.source == ""
    # Back-EMF damping by default: the stall torque is used up at the top speed.
    assert servo.effective_damping_nm_s_per_rad * servo.top_speed_rad_s == pytest.approx(1.5)


def test_the_default_servo_states_its_datasheet():
    servo = default_robot().servo
    assert "datasheet" in servo.source
    assert servo.top_speed_rad_s == pytest.approx(np.pi / 3 / 0.14)
    assert servo.stall_torque_nm == pytest.approx(21.5 * 0.0980665, rel=1e-3)  # 21.5 kgf·cm


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ({"full_torque_error_deg": 0}, "servo.full_torque_error_deg must be a positive number"),
        ({"armature_kg_m2": -1e-3}, "servo.armature_kg_m2 must be a number >= 0"),
        ({"damping_nm_s_per_rad": "fast"}, "servo.damping_nm_s_per_rad must be a number >= 0"),
        ({"stall_torque_nm": True}, "servo.stall_torque_nm must be a positive number"),
        ({"seconds_per_60deg": float("nan")}, "servo.seconds_per_60deg must be a positive number"),
    ],
)
def test_bad_servo_settings_are_refused_with_the_key_named(tmp_path, extra, message):
    with pytest.raises(RobotModelError) as caught:
        load_robot(_robot_folder(tmp_path, {**OLD_STYLE, **extra}))
    assert str(caught.value).startswith(f"robot.json: {message}, not ")


def test_a_missing_required_servo_number_is_named(tmp_path):
    servo = {"name": "x", "seconds_per_60deg": 0.2}
    with pytest.raises(
        RobotModelError, match=r"servo\.stall_torque_nm must be a positive number, not None"
    ):
        load_robot(_robot_folder(tmp_path, servo))


def test_an_unloaded_servo_tops_out_at_its_datasheet_speed():
    robot = default_robot()
    quadruped = build_model(robot)
    model = quadruped.model
    model.opt.gravity[:] = 0.0  # floating in the air: only the leg's inertia loads the servo
    data = mujoco.MjData(model)
    data.qpos[2] = 1.0
    data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    knee = model.joint("LF_knee")
    data.ctrl[model.actuator("LF_knee").id] = 2.0  # a 2 rad step from 0
    speeds = []
    for _ in range(400):
        mujoco.mj_step(model, data)
        speeds.append(data.qvel[knee.dofadr[0]])
    top = robot.servo.top_speed_rad_s
    assert max(speeds) == pytest.approx(top, rel=0.02)
    assert max(speeds) <= top * 1.001
    assert data.qpos[knee.qposadr[0]] == pytest.approx(2.0, abs=np.radians(1.0))


def test_a_null_optional_servo_setting_means_its_default(tmp_path):
    servo = load_robot(_robot_folder(tmp_path, {**OLD_STYLE, "damping_nm_s_per_rad": None})).servo
    assert servo.damping_nm_s_per_rad is None
    assert servo.effective_damping_nm_s_per_rad == pytest.approx(1.5 / servo.top_speed_rad_s)
