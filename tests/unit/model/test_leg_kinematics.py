"""The general leg: FK of synthetic robots in the styles real URDFs use against yourdfpy's FK,
IK round trips (hypothesis), the foot above the hip roll axis, statuses, and the general form
against the paper's fast path on the paper's robot."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from app.model.kinematics import (
    IKStatus,
    forward_kinematics,
    inverse_kinematics,
    leg_chain_points,
    leg_plane_height_m,
)
from app.model.knee_branch import stance_angles
from app.model.robot import (
    JOINT_NAMES,
    LEGS,
    Robot,
    default_robot,
    load_robot,
    load_urdf,
)
from tests.support.urdf_factory import (
    SYNTHETIC_ROBOTS,
    QuadrupedSpec,
    knee_bend_rad,
    spec_named,
    write_robot,
    yourdfpy_feet,
)

NAMES = sorted(SYNTHETIC_ROBOTS)


@pytest.fixture(scope="module")
def robots(tmp_path_factory) -> dict[str, Robot]:
    folder = tmp_path_factory.mktemp("robots")
    return {
        name: load_robot(write_robot(folder / name, spec))
        for name, spec in SYNTHETIC_ROBOTS.items()
    }


@pytest.fixture(scope="module")
def urdfs(robots):
    return {name: load_urdf(robot.urdf_path) for name, robot in robots.items()}


def _in_limits(rng, robot: Robot, n: int) -> np.ndarray:
    return rng.uniform(robot.joint_lower_rad, robot.joint_upper_rad, size=(n, 4, 3))


def _unique_solutions(q: np.ndarray, robot: Robot, margin: float = 0.05) -> np.ndarray:
    """(n,) poses the IK must give back: every foot below its roll axis, every knee bent on the
    robot's default branch away from straight and fully folded."""
    bend = knee_bend_rad(q, robot) * robot.knee_branch
    below = leg_plane_height_m(q, robot) < -0.005
    return np.all(below & (bend > margin) & (bend < np.pi - margin), axis=-1)


# --- the synthetic robots -------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_synthetic_robots_load_as_general_legs(robots, name):
    robot = robots[name]
    assert robot.paper is None
    spec = SYNTHETIC_ROBOTS[name]
    if spec.style == "ours":
        assert robot.joint_map == {n: n for n in JOINT_NAMES}
    else:
        assert set(robot.urdf_joint_names).isdisjoint(JOINT_NAMES)
    assert robot.axis_error_rad < 1e-9
    with pytest.raises(AttributeError, match="paper's layout"):
        _ = robot.l1_m


@pytest.mark.parametrize("name", NAMES)
def test_fk_equals_yourdfpy_fk_at_random_poses(robots, urdfs, name):
    robot = robots[name]
    rng = np.random.default_rng(2011)
    # Full turns, not just the limits: FK is geometry, and yourdfpy does not clip.
    angles = rng.uniform(-np.pi, np.pi, size=(300, 4, 3))
    reference = yourdfpy_feet(urdfs[name], robot, angles)
    np.testing.assert_allclose(forward_kinematics(angles, robot), reference, rtol=0, atol=1e-9)
    assert np.ptp(reference, axis=0).min() > 0.05  # the whole workspace, not one corner


@pytest.mark.parametrize("name", NAMES)
def test_chain_points_end_at_the_foot_and_start_at_the_hip(robots, urdfs, name):
    robot = robots[name]
    angles = _in_limits(np.random.default_rng(4), robot, 200)
    chain = leg_chain_points(angles, robot)
    assert chain.shape == (200, 4, 4, 3)
    np.testing.assert_allclose(chain[..., 3, :], forward_kinematics(angles, robot), atol=1e-12)
    np.testing.assert_allclose(chain[..., 0, :], np.broadcast_to(robot.legs.hip_m, (200, 4, 3)))
    # The knee point is the knee joint's origin, as yourdfpy places it.
    urdf = urdfs[name]
    for q, points in zip(angles[:5], chain[:5], strict=True):
        urdf.update_cfg(dict(zip(robot.urdf_joint_names, q.reshape(12).tolist(), strict=True)))
        for i in range(4):
            knee = urdf.joint_map[robot.urdf_joint_names[3 * i + 2]]
            frame = robot.root_in_body @ urdf.get_transform(
                frame_to=knee.parent, frame_from=urdf.base_link
            )
            expected = (frame @ np.asarray(knee.origin))[:3, 3]
            np.testing.assert_allclose(points[i, 2], expected, atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_ik_inverts_fk(robots, name):
    robot = robots[name]
    q = _in_limits(np.random.default_rng(31), robot, 40000)
    q = q[_unique_solutions(q, robot)]
    assert len(q) > 500
    result = inverse_kinematics(forward_kinematics(q, robot), robot)
    assert result.ok.all()
    np.testing.assert_allclose(result.angles_rad, q, rtol=0, atol=1e-8)


@pytest.mark.parametrize("name", NAMES)
def test_ik_inverts_fk_on_the_mirrored_knee_branch(robots, name):
    # The knee limits of these robots allow one branch only: the mirrored one is solved all the
    # same, and reported beyond the knee's limit.
    robot = robots[name]
    mirrored = dataclasses.replace(robot, knee_branch=-robot.knee_branch)
    q = np.random.default_rng(32).uniform(-np.pi, np.pi, size=(40000, 4, 3))
    q[..., 0] = np.random.default_rng(33).uniform(
        robot.joint_lower_rad[:, 0], robot.joint_upper_rad[:, 0], size=(40000, 4)
    )
    q = q[_unique_solutions(q, mirrored)]
    assert len(q) > 100
    result = inverse_kinematics(forward_kinematics(q, robot), robot, knee_sign=-1)
    turns = (result.angles_rad - q) / (2 * np.pi)
    np.testing.assert_allclose(turns, np.round(turns), rtol=0, atol=1e-9)
    knee_outside = result.beyond_limit[..., 2]
    assert knee_outside.mean() > 0.5
    assert np.all(result.status[knee_outside] == IKStatus.JOINT_LIMIT)


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    name=st.sampled_from(NAMES),
    unit=st.lists(st.floats(0.0, 1.0), min_size=12, max_size=12),
)
def test_property_ik_of_fk_gives_the_pose_back(robots, name, unit):
    robot = robots[name]
    span = robot.joint_upper_rad - robot.joint_lower_rad
    q = (robot.joint_lower_rad + np.array(unit).reshape(4, 3) * span)[None]
    assume(_unique_solutions(q, robot)[0])
    result = inverse_kinematics(forward_kinematics(q, robot), robot)
    assert result.ok.all()
    np.testing.assert_allclose(result.angles_rad, q, rtol=0, atol=1e-8)


@pytest.mark.parametrize("name", NAMES)
def test_random_targets_give_finite_angles_and_honest_ok(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(11)
    reach = np.abs(robot.legs.zero_pose_points_m()).max() * 1.5
    feet = rng.uniform(-reach, reach, size=(30000, 4, 3))
    for knee_sign in (1, -1):
        result = inverse_kinematics(feet, robot, knee_sign)
        assert np.isfinite(result.angles_rad).all()
        ok = result.ok
        # These robots' knees bend one way only: the mirrored branch never fits the limits.
        assert ok.any() if knee_sign == 1 else not ok.any()
        assert not ok.all()
        np.testing.assert_array_equal(ok, result.status == IKStatus.OK)
        np.testing.assert_allclose(
            forward_kinematics(result.angles_rad, robot)[ok], feet[ok], rtol=0, atol=1e-9
        )
        tolerance = 1e-9
        inside = (result.angles_rad >= robot.joint_lower_rad - tolerance) & (
            result.angles_rad <= robot.joint_upper_rad + tolerance
        )
        np.testing.assert_array_equal(result.beyond_limit, ~inside)
        assert inside.all(axis=-1)[ok].all()
        limited = result.status == IKStatus.JOINT_LIMIT
        assert result.beyond_limit.any(axis=-1)[limited].all()


def test_the_knee_branch_is_chosen_to_stand(robots):
    # ANYmal-like: the hind knees bend forward; the others all bend backward.
    np.testing.assert_array_equal(robots["anymal"].knee_branch, [1, 1, -1, -1])
    for name in ("unitree", "spot", "ours"):
        np.testing.assert_array_equal(robots[name].knee_branch, [1, 1, 1, 1])
    for robot in robots.values():
        stance = robot.stance_anchor_m.copy()
        stance[:, 2] = -robot.default_body_height_m
        assert inverse_kinematics(stance, robot).ok.all()
        assert not inverse_kinematics(stance, robot, knee_sign=-1).ok.all()


def test_knees_that_bend_only_to_negative_angles(robots):
    # Unitree-style: the URDF knee limits are all negative, and the stance uses them.
    robot = robots["unitree"]
    assert np.all(robot.joint_upper_rad[:, 2] < 0)
    stance = robot.stance_anchor_m.copy()
    stance[:, 2] = -robot.default_body_height_m
    assert np.all(inverse_kinematics(stance, robot).angles_rad[:, 2] < 0)


def test_a_base_frame_facing_another_way_gives_the_same_robot(tmp_path):
    reference = load_robot(
        write_robot(tmp_path / "x", spec_named("ours", rotated_frames_seed=None))
    )
    for forward in ("-x", "+y", "-y"):
        robot = load_robot(
            write_robot(
                tmp_path / forward, spec_named("ours", rotated_frames_seed=None, forward=forward)
            )
        )
        for field in dataclasses.fields(reference.legs):
            np.testing.assert_allclose(
                getattr(robot.legs, field.name), getattr(reference.legs, field.name), atol=1e-12
            )
        turned = {
            "-x": [[-1, 0, 0], [0, -1, 0], [0, 0, 1]],
            "+y": [[0, 1, 0], [-1, 0, 0], [0, 0, 1]],
        }
        if forward in turned:
            np.testing.assert_array_equal(robot.base_rotation, turned[forward])


# --- the foot above the hip roll axis ------------------------------------------------------------


def test_the_paper_robot_reaches_a_foot_above_its_roll_axis():
    robot = default_robot()
    # Shoulder and knee folded forward: the foot ends up above the hip roll axis, every joint
    # inside its limits. The paper's equations alone would roll the hip over (θ1 near π).
    q = np.tile([0.3, 1.45, 1.5], (4, 1))
    assert np.all(leg_plane_height_m(q, robot) > 0.02)
    feet = forward_kinematics(q, robot)
    assert np.all(feet[:, 2] > robot.hip_positions_m[:, 2])
    result = inverse_kinematics(feet, robot)
    assert result.ok.all()
    np.testing.assert_allclose(result.angles_rad, q, atol=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_a_foot_above_the_roll_axis_is_solved_or_refused_never_wrong(robots, name):
    robot = robots[name]
    q = _in_limits(np.random.default_rng(8), robot, 40000)
    bend = knee_bend_rad(q, robot) * robot.knee_branch
    above = (leg_plane_height_m(q, robot) > 0.005) & (bend > 0.05)  # (n, 4): legs are apart
    assert above.sum() > 100
    feet = forward_kinematics(q, robot)
    result = inverse_kinematics(feet, robot)
    # Every such target has a solution inside the limits (q): the IK finds one.
    assert result.ok[above].mean() > 0.99
    np.testing.assert_allclose(
        forward_kinematics(result.angles_rad, robot)[result.ok], feet[result.ok], atol=1e-9
    )
    assert np.isfinite(result.angles_rad).all()


@pytest.mark.parametrize("name", ["unitree", "anymal"])
def test_a_target_inside_the_hips_lateral_offset_is_inside_the_inner_limit(robots, name):
    robot = robots[name]
    lateral = np.abs(robot.legs.lateral_offset_m)
    assert lateral.min() > 0.01
    # On the roll axis itself, or just off it: nearer than the lateral offset allows.
    for offset in (0.0, 0.5):
        feet = robot.legs.hip_m.copy()
        feet[:, 0] += 0.02
        feet[:, 2] -= offset * lateral
        result = inverse_kinematics(feet, robot)
        assert np.all(result.status == IKStatus.INSIDE_INNER_LIMIT)
        assert np.isfinite(result.angles_rad).all()


# --- the general form against the paper's fast path ----------------------------------------------


def test_the_general_form_equals_the_papers_fast_path():
    paper = default_robot()
    general = dataclasses.replace(paper, paper=None)
    rng = np.random.default_rng(5)
    q = _in_limits(rng, paper, 50000)
    q[..., 2] = np.abs(q[..., 2])
    feet = forward_kinematics(q, paper)
    np.testing.assert_allclose(forward_kinematics(q, general), feet, rtol=0, atol=1e-15)
    np.testing.assert_allclose(leg_chain_points(q, general), leg_chain_points(q, paper), atol=1e-15)
    fast, slow = inverse_kinematics(feet, paper), inverse_kinematics(feet, general)
    both = fast.ok & slow.ok
    assert both.mean() > 0.95
    np.testing.assert_allclose(slow.angles_rad[both], fast.angles_rad[both], rtol=0, atol=1e-9)
    # Anywhere, including out of reach: the same verdicts but for round-off at the boundaries.
    anywhere = rng.uniform(-0.3, 0.3, size=(50000, 4, 3))
    fast, slow = inverse_kinematics(anywhere, paper), inverse_kinematics(anywhere, general)
    assert np.mean(fast.status == slow.status) > 0.9999


def test_general_ik_shapes_and_blocks(robots):
    robot = robots["anymal"]
    rng = np.random.default_rng(17)
    feet = rng.uniform(-0.4, 0.4, size=(70001, 4, 3))  # more targets than a block
    whole = inverse_kinematics(feet, robot)
    for k in (0, 1, 8191, 8192, 8193, 70000):
        alone = inverse_kinematics(feet[k], robot)
        np.testing.assert_array_equal(whole.angles_rad[k], alone.angles_rad)
        np.testing.assert_array_equal(whole.status[k], alone.status)
        np.testing.assert_array_equal(whole.beyond_limit[k], alone.beyond_limit)
    for leading in [(), (3, 5), (0,)]:
        result = inverse_kinematics(np.zeros((*leading, 4, 3)), robot)
        assert result.angles_rad.shape == (*leading, 4, 3)
        assert result.status.shape == (*leading, 4)


def test_non_finite_targets_are_never_ok_on_a_general_robot(robots):
    robot = robots["spot"]
    stance = robot.stance_anchor_m.copy()
    stance[:, 2] = -robot.default_body_height_m
    for bad in (np.nan, np.inf, -np.inf, 1e300):
        feet = stance.copy()
        feet[1:, 1] = bad
        result = inverse_kinematics(feet, robot)
        assert result.ok.tolist() == [True, False, False, False], bad
        assert np.isfinite(result.angles_rad).all()


def test_leg_names_follow_trotters_order(robots):
    robot = robots["unitree"]
    # FL is LF, FR is RF, RR is RH, RL is LH.
    assert [robot.joint_map[f"{leg}_hip"] for leg in LEGS] == [
        "FL_hip_joint",
        "FR_hip_joint",
        "RR_hip_joint",
        "RL_hip_joint",
    ]
    assert robot.foot_links == ("FL_foot", "FR_foot", "RR_foot", "RL_foot")
    hips = robot.legs.hip_m
    assert hips[0, 0] > 0 and hips[0, 1] > 0 and hips[2, 0] < 0 and hips[2, 1] < 0


def test_robot_folder_path_is_the_urdf(robots):
    for robot in robots.values():
        assert isinstance(robot.urdf_path, Path) and robot.urdf_path.is_file()


@pytest.mark.parametrize("name", NAMES)
def test_the_stance_anchor_is_under_the_shoulder_axis_at_the_upright_foots_y(robots, urdfs, name):
    robot, urdf = robots[name], urdfs[name]
    # These robots' legs hang upright at hip angle 0: there the foot's y never changes.
    q = np.random.default_rng(6).uniform(robot.joint_lower_rad, robot.joint_upper_rad, (50, 4, 3))
    q[..., 0] = 0.0
    feet = yourdfpy_feet(urdf, robot, q)
    np.testing.assert_allclose(feet[..., 1], np.broadcast_to(robot.stance_anchor_m[:, 1], (50, 4)))
    # x: the shoulder joint's axis, as yourdfpy places it.
    urdf.update_cfg(np.zeros(len(urdf.actuated_joint_names)))
    for i in range(4):
        shoulder = urdf.joint_map[robot.urdf_joint_names[3 * i + 1]]
        frame = robot.root_in_body @ urdf.get_transform(
            frame_to=shoulder.child, frame_from=urdf.base_link
        )
        assert frame[0, 3] == pytest.approx(robot.stance_anchor_m[i, 0], abs=1e-12)


@pytest.mark.parametrize("name", [*NAMES, "paper"])
def test_the_stance_the_knee_branch_is_chosen_for_is_the_iks(robots, name):
    # app.model.knee_branch checks the stance against the limits with the IK's angles.
    robot = default_robot() if name == "paper" else robots[name]
    stance = robot.stance_anchor_m.copy()
    stance[:, 2] = -robot.default_body_height_m
    for sign in (1, -1):
        ik = inverse_kinematics(stance, robot, knee_sign=sign)
        mine = stance_angles(robot, sign * robot.knee_branch)
        np.testing.assert_allclose(mine, ik.angles_rad, rtol=0, atol=1e-9)


# --- any robot the factory can describe ------------------------------------------------------

_offsets = st.floats(-0.03, 0.03)
_signs = st.sampled_from([1.0, -1.0])


@st.composite
def quadruped_specs(draw) -> QuadrupedSpec:
    return QuadrupedSpec(
        style=draw(st.sampled_from(["ours", "unitree", "anymal", "spot"])),
        forward=draw(st.sampled_from(["+x", "-x", "+y", "-y"])),
        hip_x_m=draw(st.floats(0.05, 0.3)),
        hip_y_m=draw(st.floats(0.02, 0.15)),
        hip_z_m=draw(_offsets),
        shoulder_out_m=draw(st.floats(0.0, 0.1)),
        shoulder_forward_m=draw(_offsets),
        shoulder_drop_m=draw(_offsets),
        thigh_m=draw(st.floats(0.05, 0.3)),
        shank_m=draw(st.floats(0.05, 0.3)),
        knee_forward_m=draw(_offsets),
        foot_out_m=draw(_offsets),
        thigh_at_zero_rad=draw(st.floats(-1.0, 1.0)),
        knee_at_zero_rad=draw(st.floats(-2.0, 2.0)),
        hip_axis=draw(st.sampled_from([None, 1.0, -1.0])),
        shoulder_axis=draw(_signs),
        knee_axis=draw(_signs),
        flip_right_axes=draw(st.booleans()),
        hind_knees_forward=draw(st.booleans()),
        rotated_frames_seed=draw(st.one_of(st.none(), st.integers(0, 2**16))),
        mount_links=draw(st.booleans()),
        toe_xyz_m=draw(st.one_of(st.none(), st.tuples(_offsets, _offsets, _offsets))),
    )


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(spec=quadruped_specs(), seed=st.integers(0, 2**16))
def test_property_any_such_robot_matches_yourdfpy_and_inverts(tmp_path_factory, spec, seed):
    robot = load_robot(write_robot(tmp_path_factory.mktemp("robot"), spec))
    urdf = load_urdf(robot.urdf_path)
    rng = np.random.default_rng(seed)
    angles = rng.uniform(-np.pi, np.pi, size=(4, 4, 3))
    np.testing.assert_allclose(
        forward_kinematics(angles, robot), yourdfpy_feet(urdf, robot, angles), atol=1e-9
    )
    q = rng.uniform(robot.joint_lower_rad, robot.joint_upper_rad, size=(400, 4, 3))
    bend = knee_bend_rad(q, robot) * robot.knee_branch
    unique = (leg_plane_height_m(q, robot) < -0.005) & (bend > 0.05) & (bend < np.pi - 0.05)
    result = inverse_kinematics(forward_kinematics(q, robot), robot)
    assert result.ok[unique].all()
    np.testing.assert_allclose(result.angles_rad[unique], q[unique], rtol=0, atol=1e-7)
