"""The physics check on robots with their own joint names, axes and base frames: the MuJoCo model
drives the mapped URDF joints, its feet are Trotter's FK, and a short run follows the plan."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from app.model.kinematics import forward_kinematics
from app.model.robot import Robot, load_robot
from app.physics import SimulationSettings, build_model, commanded_angles, simulate
from app.planning.gait import plan
from tests.support.urdf_factory import SYNTHETIC_ROBOTS, write_robot
from tests.unit.planning.test_gait_general import sensible_gait

NAMES = sorted(SYNTHETIC_ROBOTS)


@pytest.fixture(scope="module")
def robots(tmp_path_factory) -> dict[str, Robot]:
    folder = tmp_path_factory.mktemp("robots")
    return {
        name: load_robot(write_robot(folder / name, spec))
        for name, spec in SYNTHETIC_ROBOTS.items()
    }


@pytest.mark.parametrize("name", NAMES)
def test_the_actuators_drive_the_mapped_urdf_joints(robots, name):
    robot = robots[name]
    model = build_model(robot).model
    assert model.nu == 12
    for ours, theirs in robot.joint_map.items():
        actuator = model.actuator(ours)
        assert model.joint(actuator.trnid[0]).name == theirs


@pytest.mark.parametrize("name", NAMES)
def test_mujoco_feet_are_trotters_fk_in_the_body_frame(robots, name):
    robot = robots[name]
    quadruped = build_model(robot)
    model = quadruped.model
    data = mujoco.MjData(model)
    rng = np.random.default_rng(9)
    for angles in rng.uniform(robot.joint_lower_rad, robot.joint_upper_rad, size=(20, 4, 3)):
        mujoco.mj_resetData(model, data)
        data.qpos[quadruped.joint_qpos_index] = angles.reshape(12)
        # The body frame at the world origin, level and facing +x.
        if quadruped.root_in_body is not None:
            data.qpos[:3] = quadruped.root_in_body[:3, 3]
        data.qpos[3:7] = quadruped.root_quat_wxyz()
        mujoco.mj_kinematics(model, data)
        position, orientation = quadruped.body_pose(data.qpos)
        np.testing.assert_allclose(position, 0.0, atol=1e-12)
        np.testing.assert_allclose(np.abs(orientation[0]), 1.0, atol=1e-12)
        feet = data.site_xpos[quadruped.foot_sites]
        np.testing.assert_allclose(feet, forward_kinematics(angles, robot), atol=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_a_short_run_follows_the_plan(robots, name):
    robot = robots[name]
    gait = plan(sensible_gait(robot), robot)
    assert gait.feasible
    settings = SimulationSettings(cycles=1, settle_s=0.2)
    result = simulate(gait, settings)
    record = result.record
    assert np.isfinite(record.body_pos_m).all()
    assert np.isfinite(record.joint_angles_rad).all()
    # Sample k (k >= 1) holds the command set at the servo update before it.
    k = np.arange(1, record.times_s.size)
    per_update = settings.samples_per_update
    update_times = ((k - 1) // per_update) * per_update * settings.sample_interval_s
    expected = commanded_angles(gait, update_times, settings.interpolation)
    np.testing.assert_allclose(record.commanded_rad[1:], expected, atol=1e-12)
    np.testing.assert_allclose(record.commanded_rad[0], gait.joint_angles_rad[0], atol=1e-12)
    # The servos follow: every joint within a few degrees of its command on average.
    error = np.abs(record.joint_angles_rad - record.commanded_rad)
    assert error.mean() < np.radians(5.0)
    # The body starts level where the plan puts it: at the origin, its feet on the ground.
    np.testing.assert_allclose(record.body_pos_m[0, :2], 0.0, atol=1e-9)
    assert abs(result.metrics.start_body_height_m - gait.params.body_height_m) < 0.03
