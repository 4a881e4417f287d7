"""The paper's kinematics: FK against yourdfpy and against equations (1)-(4) written out, IK against
equations (5)-(7), round trips on both knee branches, statuses, finiteness and array shapes."""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yourdfpy
from hypothesis import given, settings
from hypothesis import strategies as st

from app.model.kinematics import IKStatus, forward_kinematics, inverse_kinematics, knee_signs
from app.model.robot import DEFAULT_ROBOT_DIR, JOINTS, LEGS, Robot, default_robot, load_robot

URDF_NAME = "little_quadruped.urdf"
RF = LEGS.index("RF")


@pytest.fixture(scope="module")
def robot() -> Robot:
    return default_robot()


def random_angles(rng, n: int, low=-np.pi, high=np.pi) -> np.ndarray:
    return rng.uniform(low, high, size=(n, 4, 3))


def in_limit_angles(rng, robot: Robot, n: int, knee_sign: int = 1, margin=0.05) -> np.ndarray:
    """Angles inside the joint limits on one knee branch, away from the straight knee, with the
    foot below the hip roll axis (R > 0), where the IK's solution is the unique one."""
    lower = robot.joint_lower_rad + margin
    upper = robot.joint_upper_rad - margin
    if knee_sign > 0:
        lower[:, 2] = margin
    else:
        upper[:, 2] = -margin
    q = rng.uniform(lower, upper, size=(4 * n, 4, 3))
    reach = robot.l1_m + robot.l2_m * np.cos(q[..., 1]) + robot.l3_m * np.cos(q[..., 1] + q[..., 2])
    keep = np.all(reach > 0.01, axis=-1)
    return q[keep][:n]


def robot_with_links(tmp_path: Path, l2_m: float, l3_m: float) -> Robot:
    """The default robot with thigh and shank lengths changed in a copy of its URDF."""
    folder = tmp_path / "robot"
    folder.mkdir()
    shutil.copy(DEFAULT_ROBOT_DIR / "robot.json", folder / "robot.json")
    tree = ET.parse(DEFAULT_ROBOT_DIR / URDF_NAME)
    for joint in tree.getroot().iter("joint"):
        name = joint.get("name")
        if name.endswith("_knee"):
            joint.find("origin").set("xyz", f"0 0 {-l2_m}")
        elif name.endswith("_foot_joint"):
            joint.find("origin").set("xyz", f"0 0 {-l3_m}")
    tree.write(folder / URDF_NAME)
    return load_robot(folder)


# --- forward kinematics -----------------------------------------------------------------------


def test_fk_equals_yourdfpy_fk_of_the_urdf_for_all_legs(robot):
    urdf = yourdfpy.URDF.load(str(robot.urdf_path), load_meshes=False, build_scene_graph=True)
    rng = np.random.default_rng(2011)
    # Full turns, not just the limits: FK is geometry, and yourdfpy does not clip.
    angles = random_angles(rng, 2000)
    analytic = forward_kinematics(angles, robot)
    reference = np.empty_like(analytic)
    for k, q in enumerate(angles):
        urdf.update_cfg(dict(zip(robot.joint_names, q.reshape(12), strict=True)))
        for i, leg in enumerate(LEGS):
            T = urdf.get_transform(frame_to=f"{leg}_foot", frame_from="base_link")
            reference[k, i] = T[:3, 3]
    np.testing.assert_allclose(analytic, reference, rtol=0, atol=1e-9)
    # The test samples the whole workspace, not one corner of it.
    assert np.ptp(reference, axis=0).min() > 0.1


def _paper_fk(q: np.ndarray, robot: Robot) -> np.ndarray:
    """Equations (1)-(4), term by term as printed, for angles (..., 4, 3)."""
    b, w, h = robot.b_m, robot.w_m, robot.h_m
    L1, L2, L3 = robot.l1_m, robot.l2_m, robot.l3_m
    out = np.empty(q.shape)
    for i, leg in enumerate(LEGS):
        s1, s2, s3 = (np.sin(q[..., i, j]) for j in range(3))
        c1, c2, c3 = (np.cos(q[..., i, j]) for j in range(3))
        px = L2 * s2 + L3 * (c2 * s3 + s2 * c3)
        lateral = L1 * s1 + L2 * s1 * c2 + L3 * (s1 * c2 * c3 - s1 * s2 * s3)
        pz = -L1 * c1 - L2 * c1 * c2 + L3 * (c1 * s2 * s3 - c1 * c2 * c3) - h
        if leg == "RF":  # (1)
            out[..., i, :] = np.stack([b + px, -w - lateral, pz], axis=-1)
        elif leg == "RH":  # (2)
            out[..., i, :] = np.stack([-b + px, -w - lateral, pz], axis=-1)
        elif leg == "LH":  # (3)
            out[..., i, :] = np.stack([-b + px, w + lateral, pz], axis=-1)
        else:  # (4) LF
            out[..., i, :] = np.stack([b + px, w + lateral, pz], axis=-1)
    return out


def test_fk_is_the_papers_equations_1_to_4(robot):
    angles = random_angles(np.random.default_rng(1), 5000)
    np.testing.assert_allclose(
        forward_kinematics(angles, robot), _paper_fk(angles, robot), rtol=0, atol=1e-12
    )


def test_fk_at_zero_hangs_every_leg_straight_down(robot):
    feet = forward_kinematics(np.zeros((4, 3)), robot)
    expected = robot.hip_positions_m - [0, 0, robot.l1_m + robot.l2_m + robot.l3_m]
    np.testing.assert_allclose(feet, expected, atol=1e-15)


def test_fk_angle_signs_follow_the_conventions(robot):
    zero = forward_kinematics(np.zeros((4, 3)), robot)
    side = np.sign(robot.hip_positions_m[:, 1])
    for j, joint in enumerate(JOINTS):
        q = np.zeros((4, 3))
        q[:, j] = 0.3
        moved = forward_kinematics(q, robot) - zero
        if joint == "hip":  # positive roll: abduction, the foot moves outward on both sides
            assert np.all(side * moved[:, 1] > 0.01)
        else:  # positive pitch: the foot moves forward
            assert np.all(moved[:, 0] > 0.01)


# --- inverse kinematics: agreement and round trips ---------------------------------------------


@pytest.mark.parametrize("knee_sign", [1, -1])
def test_ik_inverts_fk_on_both_knee_branches(robot, knee_sign):
    angles = in_limit_angles(np.random.default_rng(7 + knee_sign), robot, 20000, knee_sign)
    assert len(angles) > 5000
    feet = forward_kinematics(angles, robot)
    result = inverse_kinematics(feet, robot, knee_sign)
    assert result.ok.all()
    assert np.all(result.status == IKStatus.OK)
    assert not result.beyond_limit.any()
    np.testing.assert_allclose(result.angles_rad, angles, rtol=0, atol=1e-8)
    np.testing.assert_allclose(forward_kinematics(result.angles_rad, robot), feet, atol=1e-12)
    assert np.all(knee_sign * result.angles_rad[..., 2] > 0)


def test_each_leg_takes_its_own_knee_branch(robot):
    rng = np.random.default_rng(3)
    plus = in_limit_angles(rng, robot, 1000, 1)
    minus = in_limit_angles(rng, robot, 1000, -1)
    n = min(len(plus), len(minus))
    signs = np.array([1, -1, 1, -1])
    angles = np.where(signs[:, None] > 0, plus[:n], minus[:n])
    result = inverse_kinematics(forward_kinematics(angles, robot), robot, signs)
    assert result.ok.all()
    np.testing.assert_allclose(result.angles_rad, angles, atol=1e-8)


@pytest.mark.parametrize("bad", [0, 2, -0.5, (1, 1, 0, 1)])
def test_knee_sign_must_be_plus_or_minus_one(robot, bad):
    with pytest.raises(ValueError, match="knee_sign"):
        knee_signs(bad)
    with pytest.raises(ValueError, match="knee_sign"):
        inverse_kinematics(robot.hip_positions_m - [0, 0, 0.1], robot, bad)


def _paper_ik_rf(p: np.ndarray, robot: Robot) -> np.ndarray:
    """Equations (5)-(7) for the RF leg exactly as printed, with the paper's D, E and K."""
    b, w, h = robot.b_m, robot.w_m, robot.h_m
    L1, L2, L3 = robot.l1_m, robot.l2_m, robot.l3_m
    px, py, pz = p[..., 0], p[..., 1], p[..., 2]
    theta1 = np.arctan((w + py) / (pz + h))  # (5)
    s1, c1 = np.sin(theta1), np.cos(theta1)
    D = -s1 * py - c1 * pz - w * s1 - h * c1 - L1
    E = px - b
    theta3 = np.arccos((D**2 + E**2 - L2**2 - L3**2) / (2 * L2 * L3))  # (7)
    K = L2 + L3 * np.cos(theta3)
    root = np.sqrt(D**2 + E**2 - K**2)
    theta2 = np.arctan((E - D * root / K) / (D + E * root / K))  # (6)
    return np.stack([theta1, theta2, theta3], axis=-1)


def test_ik_matches_the_papers_equations_5_to_7_for_rf(robot):
    rng = np.random.default_rng(5)
    angles = in_limit_angles(rng, robot, 20000, 1)
    # The paper's tan⁻¹ gives the right angle only for |θ1|, |θ2| < π/2 (and θ3 > 0, K ≠ 0).
    K = robot.l2_m + robot.l3_m * np.cos(angles[:, RF, 2])
    valid = (np.abs(angles[:, RF, 1]) < np.pi / 2 - 0.05) & (np.abs(K) > 1e-3)
    angles = angles[valid]
    assert len(angles) > 5000
    feet = forward_kinematics(angles, robot)
    ours = inverse_kinematics(feet, robot).angles_rad[:, RF]
    paper = _paper_ik_rf(feet[:, RF], robot)
    np.testing.assert_allclose(ours, paper, rtol=0, atol=1e-8)
    np.testing.assert_allclose(paper, angles[:, RF], rtol=0, atol=1e-8)


# --- inverse kinematics: statuses -------------------------------------------------------------


def _shoulders(robot: Robot) -> np.ndarray:
    return robot.hip_positions_m - [0, 0, robot.l1_m]


def test_a_target_beyond_the_leg_length_is_out_of_reach(robot):
    reach = robot.l2_m + robot.l3_m
    directions = np.array([[0.3, 0.1, -1.0], [-0.5, -0.2, -1.0], [0.0, 0.0, -1.0], [1, 0.3, -0.4]])
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    # No point further than L1 + L2 + L3 from the hip is reachable, whatever the direction.
    for excess in (1e-6, 0.01, 0.5, 1e3):
        feet = robot.hip_positions_m + directions * (robot.l1_m + reach + excess)
        result = inverse_kinematics(feet, robot)
        assert np.all(result.status == IKStatus.OUT_OF_REACH)
        assert not result.ok.any()
        assert np.isfinite(result.angles_rad).all()
    # Just inside the reach it is fine again (straight knee points along the direction).
    q = np.zeros((4, 3))
    q[:, 0] = 0.2
    q[:, 1] = 0.4
    q[:, 2] = 1e-4
    inside = inverse_kinematics(forward_kinematics(q, robot), robot)
    assert inside.ok.all()


def test_an_unreachable_target_gets_the_leg_pointed_at_it(robot):
    hip = robot.hip_positions_m
    direction = np.array([0.4, 0.0, -1.0]) / np.linalg.norm([0.4, 0.0, -1.0])
    feet = hip - [0, 0, robot.l1_m] + direction * 0.5
    result = inverse_kinematics(feet, robot)
    assert np.all(result.status == IKStatus.OUT_OF_REACH)
    np.testing.assert_allclose(result.angles_rad[:, 2], 0.0, atol=1e-12)  # knee stretched
    reached = forward_kinematics(result.angles_rad, robot)
    leg = reached - (hip - [0, 0, robot.l1_m])
    unit = leg / np.linalg.norm(leg, axis=-1, keepdims=True)
    np.testing.assert_allclose(unit, np.tile(direction, (4, 1)), atol=1e-12)


def test_a_target_inside_the_inner_limit_is_reported(tmp_path):
    robot = robot_with_links(tmp_path, 0.075, 0.05)
    inner = robot.l2_m - robot.l3_m
    shoulders = _shoulders(robot)
    # Straight below the shoulder, closer than L2 - L3.
    for distance in (0.0, 0.25 * inner, inner - 1e-6):
        feet = shoulders - [0, 0, distance]
        result = inverse_kinematics(feet, robot)
        assert np.all(result.status == IKStatus.INSIDE_INNER_LIMIT), distance
        assert not result.ok.any()
        assert np.isfinite(result.angles_rad).all()
        np.testing.assert_allclose(np.abs(result.angles_rad[:, 2]), np.pi)  # knee folded
    # Just outside the inner limit the knee is folded past its 135° limit: a joint limit instead.
    result = inverse_kinematics(shoulders - [0, 0, inner + 1e-6], robot)
    assert np.all(result.status == IKStatus.JOINT_LIMIT)
    np.testing.assert_array_equal(result.beyond_limit, np.tile([False, False, True], (4, 1)))


def test_the_default_robot_has_no_inner_limit_only_the_knee_limit(robot):
    assert robot.l2_m == robot.l3_m  # L2 = L3: the foot can fold right onto the shoulder axis
    result = inverse_kinematics(_shoulders(robot) - [0, 0, 1e-4], robot)
    assert np.all(result.status == IKStatus.JOINT_LIMIT)
    assert result.beyond_limit[:, 2].all() and not result.beyond_limit[:, :2].any()


BEYOND = {
    # (hip, shoulder, knee) with exactly one joint outside the default robot's limits, R > 0.
    "hip": (1.0, 0.3, 0.6),
    "hip below": (-0.9, -0.2, 0.8),
    "shoulder": (0.1, -1.7, 2.0),
    "knee": (0.1, -1.0, 2.5),
}


@pytest.mark.parametrize("case", BEYOND, ids=BEYOND.keys())
def test_beyond_limit_names_the_right_joint(robot, case):
    q = np.tile(BEYOND[case], (4, 1))
    expected_joint = JOINTS.index(case.split()[0])
    result = inverse_kinematics(forward_kinematics(q, robot), robot)
    assert np.all(result.status == IKStatus.JOINT_LIMIT)
    assert not result.ok.any()
    expected = np.zeros((4, 3), dtype=bool)
    expected[:, expected_joint] = True
    np.testing.assert_array_equal(result.beyond_limit, expected)
    np.testing.assert_allclose(result.angles_rad, q, atol=1e-9)


def test_the_mirrored_knee_beyond_its_lower_limit(robot):
    q = np.tile((0.0, 1.0, -2.5), (4, 1))
    result = inverse_kinematics(forward_kinematics(q, robot), robot, knee_sign=-1)
    assert np.all(result.status == IKStatus.JOINT_LIMIT)
    np.testing.assert_array_equal(result.beyond_limit, np.tile([False, False, True], (4, 1)))


def test_status_labels():
    assert {s.label for s in IKStatus} == {
        "ok",
        "out of reach",
        "too close to the hip (inside the inner limit)",
        "beyond a joint limit",
    }


# --- inverse kinematics: finite everywhere, ok means solved -------------------------------------


def _degenerate_targets(robot: Robot) -> dict[str, np.ndarray]:
    def hip_plus(*offset_m: float) -> np.ndarray:
        return robot.hip_positions_m + np.array(offset_m)

    return {
        "on the hip": hip_plus(0, 0, 0),
        "on the hip roll axis": hip_plus(0.05, 0, 0),
        "on the hip roll axis behind": hip_plus(-0.3, 0, 0),
        "straight above the hip": hip_plus(0, 0, 0.05),
        "above and to the left": hip_plus(0, 0.01, 0.1),
        "on the shoulder": _shoulders(robot),
        "at the body centre": np.zeros((4, 3)),
        "far away": hip_plus(1e6, -1e6, 1e6),
        "huge": np.full((4, 3), 1e300),
        "tiny offsets": hip_plus(1e-300, -1e-300, 1e-300),
    }


def test_degenerate_targets_give_finite_angles(robot, tmp_path):
    other = robot_with_links(tmp_path, 0.075, 0.05)
    for candidate in (robot, other):
        for name, feet in _degenerate_targets(candidate).items():
            for knee_sign in (1, -1):
                result = inverse_kinematics(feet, candidate, knee_sign)
                assert np.isfinite(result.angles_rad).all(), name
                assert not result.ok.any(), name


def test_non_finite_targets_are_never_ok(robot):
    hip = robot.hip_positions_m
    for bad in (np.nan, np.inf, -np.inf):
        feet = hip - [0, 0, 0.12]
        feet[:, 2] = bad
        feet[0] = hip[0] - [0, 0, 0.12]  # one sound leg alongside
        result = inverse_kinematics(feet, robot)
        assert result.ok.tolist() == [True, False, False, False], bad
        assert np.all(result.status[1:] != IKStatus.OK)
        assert np.isfinite(result.angles_rad).all(), bad


def test_random_targets_anywhere_give_finite_angles_and_honest_ok(robot):
    rng = np.random.default_rng(11)
    feet = rng.uniform(-0.4, 0.4, size=(50000, 4, 3))
    for knee_sign in (1, -1):
        result = inverse_kinematics(feet, robot, knee_sign)
        assert np.isfinite(result.angles_rad).all()
        ok = result.ok
        assert ok.any() and not ok.all()
        np.testing.assert_allclose(
            forward_kinematics(result.angles_rad, robot)[ok], feet[ok], rtol=0, atol=1e-9
        )
        inside = (result.angles_rad >= robot.joint_lower_rad) & (
            result.angles_rad <= robot.joint_upper_rad
        )
        assert inside.all(axis=-1)[ok].all()
        # beyond_limit is exactly the joints outside their limits.
        np.testing.assert_array_equal(result.beyond_limit, ~inside)


finite_coordinate = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(finite_coordinate, min_size=12, max_size=12),
    st.sampled_from([1, -1]),
)
def test_property_ik_is_finite_and_ok_means_exact(coordinates, knee_sign):
    robot = default_robot()
    feet = np.array(coordinates).reshape(4, 3)
    result = inverse_kinematics(feet, robot, knee_sign)
    assert np.isfinite(result.angles_rad).all()
    assert set(np.unique(result.status)) <= {int(s) for s in IKStatus}
    np.testing.assert_array_equal(result.ok, result.status == IKStatus.OK)
    ok = result.ok
    if ok.any():
        reached = forward_kinematics(result.angles_rad, robot)
        np.testing.assert_allclose(reached[ok], feet[ok], rtol=0, atol=1e-9)


# --- shapes -----------------------------------------------------------------------------------


@pytest.mark.parametrize("leading", [(), (1,), (7,), (3, 5), (2, 3, 4), (0,)])
def test_any_leading_shape(robot, leading):
    rng = np.random.default_rng(13)
    n = int(np.prod(leading, dtype=int))
    flat_angles = in_limit_angles(rng, robot, max(n, 1))[:n]
    angles = flat_angles.reshape((*leading, 4, 3))
    feet = forward_kinematics(angles, robot)
    assert feet.shape == (*leading, 4, 3)
    result = inverse_kinematics(feet, robot)
    assert result.angles_rad.shape == (*leading, 4, 3)
    assert result.beyond_limit.shape == (*leading, 4, 3)
    assert result.ok.shape == result.status.shape == (*leading, 4)
    np.testing.assert_allclose(result.angles_rad, angles, atol=1e-8)
    flat = inverse_kinematics(feet.reshape(-1, 4, 3), robot)
    np.testing.assert_array_equal(result.angles_rad.reshape(-1, 4, 3), flat.angles_rad)
    np.testing.assert_array_equal(result.status.reshape(-1, 4), flat.status)


def test_results_do_not_depend_on_how_targets_are_blocked(robot):
    # More targets than one internal block, checked against solving each row on its own.
    rng = np.random.default_rng(17)
    feet = rng.uniform(-0.3, 0.3, size=(10007, 4, 3))
    whole = inverse_kinematics(feet, robot)
    for k in (0, 1, 4095, 4096, 4097, 8191, 8192, 10006):
        alone = inverse_kinematics(feet[k], robot)
        np.testing.assert_array_equal(whole.angles_rad[k], alone.angles_rad)
        np.testing.assert_array_equal(whole.status[k], alone.status)


def test_targets_must_be_shaped_legs_by_xyz(robot):
    for shape in [(3,), (4,), (3, 4), (5, 3), (10, 4, 2)]:
        with pytest.raises(ValueError, match=r"\(\.\.\., 4, 3\)"):
            inverse_kinematics(np.zeros(shape), robot)


def test_ik_accepts_lists_and_does_not_modify_its_input(robot):
    feet = forward_kinematics(np.tile([0.1, 0.3, 0.9], (4, 1)), robot)
    before = feet.copy()
    from_list = inverse_kinematics(feet.tolist(), robot)
    from_array = inverse_kinematics(feet, robot)
    np.testing.assert_array_equal(feet, before)
    np.testing.assert_array_equal(from_list.angles_rad, from_array.angles_rad)
