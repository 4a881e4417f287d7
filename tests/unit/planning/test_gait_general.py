"""Plans on every robot: the built-in robot's plans are bit-for-bit what the paper's equations
gave before the general leg existed, and the synthetic robots plan feasible trots whose joint
angles put the feet where the plan says."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.model.kinematics import IKStatus, forward_kinematics
from app.model.robot import (
    JOINTS,
    LEG_SIGN_X,
    LEG_SIGN_Y,
    LEGS,
    Robot,
    default_robot,
    load_robot,
    load_urdf,
)
from app.planning.default_gait import robot_default_gait
from app.planning.gait import GaitParams, plan, swing_position
from app.servo.poses import stand_pose
from tests.support.urdf_factory import SYNTHETIC_ROBOTS, write_robot, yourdfpy_feet

# --- the reference: Trotter before the general leg, the paper's equations as they were coded ----


def _reference_half_angle(y, x, norm):
    denominator = x + norm
    ratio = np.divide(y, denominator)
    angle = np.arctan(ratio, out=ratio)
    angle *= 2.0
    np.copyto(angle, np.pi, where=denominator <= 0.0)
    return angle


def _reference_ik(p: np.ndarray, robot: Robot, signs: np.ndarray):
    """Equations (5)-(7) for (n, 4, 3) targets, operation for operation as Trotter computed them
    before the general leg (hips at (±b, ±w, -h) from the paper's numbers)."""
    b, w, h = robot.paper.b_m, robot.paper.w_m, robot.paper.h_m
    l1, l2, l3 = robot.paper.l1_m, robot.paper.l2_m, robot.paper.l3_m
    hip = np.stack([LEG_SIGN_X * b, LEG_SIGN_Y * w, np.full(4, -h)], axis=-1)
    angles = np.empty(p.shape)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        lateral = p[..., 1] - hip[:, 1]
        lateral *= LEG_SIGN_Y
        down = hip[:, 2] - p[..., 2]
        forward = p[..., 0] - hip[:, 0]
        d = lateral * lateral
        d += down * down
        np.sqrt(d, out=d)
        angles[..., 0] = _reference_half_angle(lateral, down, d)
        d -= l1
        c3 = d * d
        c3 += forward * forward
        c3 -= l2 * l2 + l3 * l3
        c3 *= 1.0 / (2.0 * l2 * l3)
        status = (~(c3 <= 1.0)).view(np.int8) * np.int8(IKStatus.OUT_OF_REACH)
        status[c3 < -1.0] = IKStatus.INSIDE_INNER_LIMIT
        np.clip(c3, -1.0, 1.0, out=c3)
        s3 = c3 * c3
        np.subtract(1.0, s3, out=s3)
        np.sqrt(s3, out=s3)
        s3 *= signs
        angles[..., 2] = _reference_half_angle(s3, c3, 1.0)
        s3 *= l3
        k = c3
        k *= l3
        k += l2
        y2 = k * forward
        y2 -= s3 * d
        x2 = k * d
        x2 += s3 * forward
        norm = x2 * x2
        norm += y2 * y2
        np.sqrt(norm, out=norm)
        angles[..., 1] = _reference_half_angle(y2, x2, norm)
    angles[~np.isfinite(angles)] = 0.0
    beyond = (angles < robot.joint_lower_rad - 1e-9) | (angles > robot.joint_upper_rad + 1e-9)
    status[(status == 0) & beyond.any(axis=-1)] = IKStatus.JOINT_LIMIT
    return angles, status


def _reference_feet(params: GaitParams, robot: Robot, t: np.ndarray):
    """Body and feet in the world as before: every foot stepping about its hip (±b, ±w)."""
    a, period, beta = params.stride_m, params.period_s, params.duty
    hip_x, hip_y = LEG_SIGN_X * robot.paper.b_m, LEG_SIGN_Y * robot.paper.w_m
    phases = np.asarray(params.phase_offsets)
    body = np.zeros((t.size, 3))
    body[:, 0] = params.body_speed_mps * t
    body[:, 2] = params.body_height_m
    u = t[:, None] / period + phases
    cycle = np.floor(u)
    phase = u - cycle
    contact = phase < beta
    touchdown_x = a * (cycle - phases) + hip_x + 0.5 * a * beta
    swing = swing_position(
        np.where(contact, 0.0, (phase - beta) / (1.0 - beta)), a, params.swing_height_m
    )
    feet = np.empty((t.size, 4, 3))
    feet[..., 0] = touchdown_x + swing[..., 0]
    feet[..., 1] = hip_y
    feet[..., 2] = swing[..., 1]
    return body, feet, contact


GAITS = {
    "the paper's experiment": GaitParams(),
    "short quick steps": GaitParams(stride_m=0.06, period_s=0.6, keyframes=37),
    "long duty, low body": GaitParams(duty=0.7, body_height_m=0.12, swing_height_m=0.02),
    "mixed knees": GaitParams(knee_sign=(1, -1, 1, -1), keyframes=50),
    "out of reach": GaitParams(stride_m=0.4, keyframes=16),
}


@pytest.mark.parametrize("params", GAITS.values(), ids=GAITS.keys())
def test_the_built_in_robots_plans_are_bit_for_bit_the_papers(params):
    robot = default_robot()
    assert robot.paper is not None
    result = plan(params, robot)
    body, feet, contact = _reference_feet(params, robot, result.times_s)
    angles, status = _reference_ik(feet - body[:, None, :], robot, np.array(params.knee_sign))
    np.testing.assert_array_equal(result.body_world_m, body)
    np.testing.assert_array_equal(result.feet_world_m, feet)
    np.testing.assert_array_equal(result.contact, contact)
    np.testing.assert_array_equal(result.joint_angles_rad, angles)
    reach = {p.kind for p in result.problems} & {"out_of_reach", "joint_limit"}
    assert bool(reach) == bool(np.any(status != 0))


def test_the_built_in_robots_plan_json_keeps_the_papers_numbers():
    robot = default_robot()
    data = plan(GaitParams(), robot).to_dict()["robot"]
    paper = robot.paper
    assert (data["b_m"], data["w_m"], data["h_m"]) == (paper.b_m, paper.w_m, paper.h_m)
    assert (data["l1_m"], data["l2_m"], data["l3_m"]) == (paper.l1_m, paper.l2_m, paper.l3_m)
    assert (data["b_m"], data["w_m"], data["h_m"]) == (0.085, 0.07, 0.02)
    assert (data["l1_m"], data["l2_m"], data["l3_m"]) == (0.02, 0.075, 0.075)
    assert data["joint_map"] == {name: name for name in robot.joint_names}
    assert data["base_rotation"] == [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


# --- the synthetic robots --------------------------------------------------------------------


@pytest.fixture(scope="module")
def robots(tmp_path_factory) -> dict[str, Robot]:
    folder = tmp_path_factory.mktemp("robots")
    return {
        name: load_robot(write_robot(folder / name, spec))
        for name, spec in SYNTHETIC_ROBOTS.items()
    }


def sensible_gait(robot: Robot) -> GaitParams:
    """A trot scaled to the robot: a stride of a third of its leg, a tenth of it for the swing."""
    leg = float(np.min(robot.legs.thigh_length_m + robot.legs.shank_length_m))
    return GaitParams(
        stride_m=round(leg / 3.0, 3),
        swing_height_m=round(leg / 10.0, 3),
        body_height_m=round(robot.default_body_height_m, 3),
        duty=0.6,
    )


@pytest.mark.parametrize("name", sorted(SYNTHETIC_ROBOTS))
def test_a_sensible_trot_plans_feasibly_on_every_synthetic_robot(robots, name):
    robot = robots[name]
    params = sensible_gait(robot)
    result = plan(params, robot)
    assert result.feasible, result.problems[:3]
    # The angles put every foot where the plan wants it, in the URDF's own zero and sign.
    np.testing.assert_allclose(
        forward_kinematics(result.joint_angles_rad, robot), result.feet_body_m, atol=1e-9
    )
    assert np.all(result.joint_angles_rad >= robot.joint_lower_rad - 1e-9)
    assert np.all(result.joint_angles_rad <= robot.joint_upper_rad + 1e-9)
    # Standing feet are on the ground, under their stance anchors' y.
    stance = result.contact
    np.testing.assert_allclose(
        result.feet_body_m[..., 2][stance], -params.body_height_m, atol=1e-12
    )
    np.testing.assert_allclose(
        result.feet_body_m[..., 1], np.broadcast_to(robot.stance_anchor_m[:, 1], stance.shape)
    )
    data = json.loads(json.dumps(result.to_dict()))
    assert data["robot"]["joint_map"] == robot.joint_map
    assert data["robot"]["base_link"] == robot.base_link
    assert set(data["frames"][0]["joints_rad"]) == set(LEGS)
    assert result.to_csv().splitlines()[0].split(",")[5] == "LF_hip_rad"


@pytest.mark.parametrize("name", sorted(SYNTHETIC_ROBOTS))
def test_a_body_too_low_for_the_legs_is_reported_not_planned(robots, name):
    robot = robots[name]
    params = sensible_gait(robot).model_copy(update={"body_height_m": 0.01})
    result = plan(params, robot)
    assert not result.feasible
    kinds = {p.kind for p in result.problems}
    assert kinds & {"out_of_reach", "inside_inner_limit", "joint_limit"}, kinds


@pytest.mark.parametrize("name", sorted(SYNTHETIC_ROBOTS))
def test_the_stand_pose_of_every_synthetic_robot(robots, name):
    robot = robots[name]
    pose = stand_pose(robot)
    feet = forward_kinematics(pose, robot)
    np.testing.assert_allclose(feet[:, :2], robot.stance_anchor_m[:, :2], atol=1e-9)
    # At the body height of its default gait (app.planning.default_gait), the gait's mid-support.
    np.testing.assert_allclose(feet[:, 2], -robot_default_gait(robot).body_height_m, atol=1e-9)


def test_the_built_in_stand_pose_is_at_the_gait_default():
    robot = default_robot()
    feet = forward_kinematics(stand_pose(robot), robot)
    np.testing.assert_allclose(feet[:, 2], -GaitParams().body_height_m, atol=1e-12)
    np.testing.assert_allclose(feet[:, :2], robot.hip_positions_m[:, :2], atol=1e-12)


def _robots_and_gaits(robots: dict[str, Robot]):
    yield default_robot(), GaitParams()
    for robot in robots.values():
        yield robot, sensible_gait(robot)


def test_plan_joints_are_the_urdfs_own_positions(robots):
    """joints_rad in the plan JSON, put through the joint map into yourdfpy's update_cfg, place
    the URDF's feet exactly at the plan's feet_body_m (the built-in robot included)."""
    for robot, params in _robots_and_gaits(robots):
        data = plan(params, robot).to_dict()
        urdf = load_urdf(robot.urdf_path)
        for frame in data["frames"][::5]:
            angles = np.array([frame["joints_rad"][leg] for leg in LEGS])
            feet = yourdfpy_feet(urdf, robot, angles)[0]
            expected = np.array([frame["feet_body_m"][leg] for leg in LEGS])
            np.testing.assert_allclose(feet, expected, atol=1e-9, err_msg=robot.name)
        # The same values under the URDF's names, as update_cfg takes them.
        cfg = {
            robot.joint_map[f"{leg}_{joint}"]: value
            for leg in LEGS
            for joint, value in zip(JOINTS, data["frames"][0]["joints_rad"][leg], strict=True)
        }
        urdf.update_cfg(cfg)
        np.testing.assert_allclose(
            urdf.cfg[[urdf.actuated_joint_names.index(n) for n in cfg]], list(cfg.values())
        )
