"""The MuJoCo model matches the URDF it is built from: FK, joint axes, masses, limits, servos."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from app.model.kinematics import forward_kinematics
from app.model.robot import LEGS, default_robot, load_urdf
from app.physics import build_model, mjcf_from_robot


@pytest.fixture(scope="module")
def robot():
    return default_robot()


@pytest.fixture(scope="module")
def quadruped(robot):
    return build_model(robot)


@pytest.fixture(scope="module")
def urdf(robot):
    return load_urdf(robot.urdf_path)


def _random_poses(robot, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.joint_lower_rad, robot.joint_upper_rad, size=(count, 4, 3))


def _mujoco_at(quadruped, angles: np.ndarray) -> mujoco.MjData:
    data = mujoco.MjData(quadruped.model)
    data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)  # base at the world origin, level
    data.qpos[quadruped.joint_qpos_index] = angles.reshape(12)
    mujoco.mj_kinematics(quadruped.model, data)
    return data


def test_compiler_uses_radians():
    xml = mjcf_from_robot(default_robot())
    assert 'angle="radian"' in xml


def test_joint_ranges_are_the_urdf_limits_in_radians(robot, quadruped):
    for k, name in enumerate(robot.joint_names):
        i, j = divmod(k, 3)
        joint = quadruped.model.joint(name)
        assert joint.limited[0] == 1
        np.testing.assert_allclose(
            joint.range, [robot.joint_lower_rad[i, j], robot.joint_upper_rad[i, j]], atol=1e-12
        )


def test_feet_and_joint_axes_match_yourdfpy_at_random_poses(robot, quadruped, urdf):
    model = quadruped.model
    for angles in _random_poses(robot, 25, seed=6):
        data = _mujoco_at(quadruped, angles)
        urdf.update_cfg(dict(zip(robot.joint_names, angles.reshape(12), strict=True)))
        for i, leg in enumerate(LEGS):
            expected = urdf.get_transform(frame_to=f"{leg}_foot", frame_from=urdf.base_link)
            foot = data.xpos[quadruped.foot_bodies[i]]
            np.testing.assert_allclose(foot, expected[:3, 3], atol=1e-9)
        for name in robot.joint_names:
            joint = urdf.joint_map[name]
            child = urdf.get_transform(frame_to=joint.child, frame_from=urdf.base_link)
            axis_world = child[:3, :3] @ np.asarray(joint.axis, dtype=float)
            joint_id = model.joint(name).id
            np.testing.assert_allclose(data.xaxis[joint_id], axis_world, atol=1e-9)
            np.testing.assert_allclose(data.xanchor[joint_id], child[:3, 3], atol=1e-9)


def test_feet_match_the_papers_forward_kinematics(robot, quadruped):
    for angles in _random_poses(robot, 25, seed=7):
        data = _mujoco_at(quadruped, angles)
        expected = forward_kinematics(angles, robot)
        np.testing.assert_allclose(data.xpos[quadruped.foot_bodies], expected, atol=1e-9)


def test_masses_and_inertias_come_from_the_urdf(quadruped, urdf):
    model = quadruped.model
    urdf_total = sum(link.inertial.mass for link in urdf.robot.links if link.inertial)
    assert model.body_mass.sum() == pytest.approx(urdf_total, abs=1e-12)
    base = urdf.link_map[urdf.base_link].inertial
    body = model.body(urdf.base_link)
    assert body.mass[0] == pytest.approx(base.mass)
    np.testing.assert_allclose(body.ipos, base.origin[:3, 3], atol=1e-12)
    np.testing.assert_allclose(np.sort(body.inertia), np.sort(np.diag(base.inertia)), atol=1e-12)


def test_servo_actuators_follow_the_servo_spec(robot, quadruped):
    model, servo = quadruped.model, robot.servo
    assert model.nu == 12
    kp = servo.stall_torque_nm / np.radians(servo.full_torque_error_deg)
    back_emf = servo.stall_torque_nm / (np.pi / 3 / servo.seconds_per_60deg)
    for name in robot.joint_names:
        actuator, joint = model.actuator(name), model.joint(name)
        assert actuator.gainprm[0] == pytest.approx(kp)
        assert actuator.biasprm[1] == pytest.approx(-kp)
        assert actuator.biasprm[2] == 0.0  # the back-EMF damping is the joint's, outside the clip
        np.testing.assert_allclose(
            actuator.forcerange, [-servo.stall_torque_nm, servo.stall_torque_nm]
        )
        assert model.dof_damping[joint.dofadr[0]] == pytest.approx(back_emf)
        assert model.dof_armature[joint.dofadr[0]] == pytest.approx(servo.armature_kg_m2)


def test_only_ground_contacts_exist(quadruped):
    model = quadruped.model
    robot_geoms = [g for g in range(model.ngeom) if g != quadruped.ground_geom]
    for a in robot_geoms:
        for b in robot_geoms:
            collides = (model.geom_contype[a] & model.geom_conaffinity[b]) or (
                model.geom_contype[b] & model.geom_conaffinity[a]
            )
            assert not collides
        ground = quadruped.ground_geom
        assert (model.geom_contype[ground] & model.geom_conaffinity[a]) or (
            model.geom_contype[a] & model.geom_conaffinity[ground]
        )


def test_foot_spheres_touch_down_at_the_foot_frame(robot, quadruped):
    data = _mujoco_at(quadruped, np.zeros((4, 3)))  # legs hanging straight down
    lowest = data.geom_xpos[quadruped.foot_geoms, 2] - quadruped.foot_radius_m
    np.testing.assert_allclose(lowest, data.xpos[quadruped.foot_bodies, 2], atol=1e-12)
