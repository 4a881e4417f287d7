"""Body sway (app/planning/sway.py, app/model/mass.py): the centre of mass from the URDF's link
masses (checked against MuJoCo's), the CoM (or the cart-table ZMP) on the support line at every
two-leg instant, a continuous body path and velocity, sway 0 bit for bit the paper, and
feasibility that follows the swayed body."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from app.model.kinematics import inverse_kinematics
from app.model.mass import robot_mass_model
from app.model.robot import LEGS, default_robot, load_robot, load_urdf
from app.physics import build_model
from app.planning.body_path import rotate
from app.planning.gait import GaitParams, ProblemKind, plan, pose_at
from app.planning.sway import (
    CYCLE_SAMPLES,
    GRAVITY_MPS2,
    SupportSchedule,
    smootherstep,
    support_lines,
)
from tests.support.urdf_factory import SYNTHETIC_ROBOTS, write_robot
from tests.unit.planning.test_gait_general import sensible_gait

LINE_TOLERANCE_M = 1e-3  # the bound: the CoM within 1 mm of the support line

GAITS = {
    "paper": {},
    "swing 10 mm": {"swing_height_m": 0.01},
    "duty 0.6 (four-foot overlap)": {"duty": 0.6},
    "short and quick": {"stride_m": 0.05, "period_s": 0.6, "keyframes": 24},
    "knees forward": {"knee_sign": (-1, -1, -1, -1)},
    "high body": {"body_height_m": 0.16},
}
# The sway works in the body's own frame, so it holds on a turn and walking sideways too.
MOVES = {
    **GAITS,
    "turning left": {"yaw_rate_rad_s": 0.3},
    "crabbing left": {"lateral_stride_m": 0.03},
    "backward": {"stride_m": -0.08},
}


@pytest.fixture(scope="module")
def robot():
    return default_robot()


@pytest.fixture(scope="module")
def mass(robot):
    return robot_mass_model(robot)


def dense_pose(params: GaitParams, robot, cycles: float = 2.0, samples: int = 4000):
    times = np.linspace(0.0, cycles * params.period_s, samples + 1)
    return times, pose_at(params, robot, times)


def world_com(pose, mass) -> np.ndarray:
    """(F, 3) the whole robot's CoM in the world: the body frame turned by the heading."""
    com = mass.com_body_m(pose.joint_angles_rad)
    com[:, :2] = rotate(com[:, :2], pose.body_yaw_rad)
    return pose.body_world_m + com


def distance_to_support_line(points_xy, pose) -> np.ndarray:
    """|perpendicular distance| of points (F, 2) to the line through the two stance feet, at the
    two-leg instants of ``pose`` (the others are left out)."""
    two = pose.contact.sum(axis=1) == 2
    feet = pose.feet_world_m[two]
    legs = np.argsort(~pose.contact[two], axis=1, kind="stable")[:, :2]
    rows = np.arange(feet.shape[0])[:, None]
    a, b = feet[rows, legs][:, 0, :2], feet[rows, legs][:, 1, :2]
    direction = b - a
    rel = points_xy[two] - a
    cross = direction[:, 0] * rel[:, 1] - direction[:, 1] * rel[:, 0]
    return np.abs(cross) / np.linalg.norm(direction, axis=1)


# --- the mass model -----------------------------------------------------------------------------


def test_the_mass_model_holds_every_urdf_mass(robot, mass):
    urdf = load_urdf(robot.urdf_path)
    total = sum(link.inertial.mass for link in urdf.robot.links if link.inertial is not None)
    assert mass.total_mass_kg == pytest.approx(total)
    assert mass.total_mass_kg == pytest.approx(1.36)  # the URDF's comment: body + 4 legs
    np.testing.assert_allclose(mass.segment_mass_kg.sum(axis=1), 0.18)  # 75 + 80 + 20 + 5 g


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_the_com_matches_mujocos_for_any_leg_pose(robot, mass, seed):
    """MuJoCo builds its own tree from the URDF: its subtree CoM is an independent check."""
    rng = np.random.default_rng(seed)
    angles = rng.uniform(robot.joint_lower_rad, robot.joint_upper_rad, size=(4, 3))
    quadruped = build_model(robot)
    data = mujoco.MjData(quadruped.model)
    data.qpos[3] = 1.0
    data.qpos[quadruped.joint_qpos_index] = angles.reshape(12)
    mujoco.mj_kinematics(quadruped.model, data)
    mujoco.mj_comPos(quadruped.model, data)
    np.testing.assert_allclose(mass.com_body_m(angles), data.subtree_com[1], atol=1e-12)


def test_the_com_is_vectorised_over_any_leading_shape(robot, mass):
    angles = np.random.default_rng(1).uniform(-0.5, 0.5, size=(3, 5, 4, 3))
    one_by_one = np.array([[mass.com_body_m(a) for a in row] for row in angles])
    np.testing.assert_allclose(mass.com_body_m(angles), one_by_one, atol=1e-15)
    assert mass.com_body_m(angles).shape == (3, 5, 3)


def test_the_legs_move_the_com(robot, mass):
    """Not just the body centre: the paper's stance, knees back, puts the CoM a centimetre back."""
    stance = plan(GaitParams(), robot).joint_angles_rad
    com = mass.com_body_m(stance)
    assert np.all(com[:, 0] < -0.008)
    forward = plan(GaitParams(knee_sign=(-1, -1, -1, -1)), robot).joint_angles_rad
    assert np.all(mass.com_body_m(forward)[:, 0] > 0.008)


# --- the support lines --------------------------------------------------------------------------


def test_a_trots_support_lines_are_its_diagonals():
    lines = support_lines(SupportSchedule(1.0, 0.5, (0.0, 0.5, 0.0, 0.5)))
    assert [(line.start, line.end, line.legs) for line in lines] == [
        (0.0, 0.5, (0, 2)),
        (0.5, 1.0, (1, 3)),
    ]
    overlap = support_lines(SupportSchedule(1.0, 0.6, (0.0, 0.5, 0.0, 0.5)))
    assert [(line.legs) for line in overlap] == [(0, 2), (1, 3)]
    assert [line.start for line in overlap] == pytest.approx([0.1, 0.6])
    assert [line.end for line in overlap] == pytest.approx([0.5, 1.0])


def test_a_support_line_across_the_end_of_the_cycle_is_one_line():
    lines = support_lines(SupportSchedule(1.0, 0.5, (0.25, 0.75, 0.25, 0.75)))
    assert [(line.start, line.end, line.legs) for line in lines] == [
        (0.25, 0.75, (1, 3)),
        (0.75, 1.25, (0, 2)),
    ]
    params = GaitParams(gait="custom", phase_offsets=(0.25, 0.75, 0.25, 0.75), sway=1.0)
    mass = robot_mass_model(default_robot())
    _, pose = dense_pose(params.model_copy(update={"sway_zmp": 0.0}), default_robot())
    assert distance_to_support_line(world_com(pose, mass)[:, :2], pose).max() < LINE_TOLERANCE_M


def test_a_walk_with_three_feet_down_has_no_support_line():
    walk = SupportSchedule(1.0, 0.8, (0.0, 0.5, 0.25, 0.75))
    assert support_lines(walk) == []
    params = GaitParams(duty=0.8, phase_offsets=walk.phase_offsets, period_s=2.0)
    np.testing.assert_array_equal(  # nothing to sway onto: the paper's body
        plan(params.model_copy(update={"sway": 1.0})).body_world_m, plan(params).body_world_m
    )


def test_smootherstep_is_flat_at_both_ends():
    u = np.array([0.0, 1e-4, 0.5, 1.0 - 1e-4, 1.0])
    w = smootherstep(u)
    assert w[0] == 0.0 and w[-1] == 1.0 and w[2] == pytest.approx(0.5)
    assert w[1] < 1e-10 and 1.0 - w[3] < 1e-10  # zero slope and curvature at the ends


# --- sway 0 is the paper ------------------------------------------------------------------------


def cycloid(s: np.ndarray, a: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Equation (8) written out again for the check, not taken from app.planning.gait."""
    x = a * (s - np.sin(2 * np.pi * s) / (2 * np.pi))
    half = np.minimum(s, 1 - s)
    z = 2 * h * (half - np.sin(4 * np.pi * half) / (4 * np.pi))
    return x, z


@pytest.mark.parametrize("update", GAITS.values(), ids=GAITS.keys())
def test_sway_zero_is_the_papers_plan_bit_for_bit(robot, update):
    params = GaitParams(**update)
    a, T, beta, h = params.stride_m, params.period_s, params.duty, params.swing_height_m
    result = plan(params, robot)
    t = np.arange(params.keyframes) * (T / params.keyframes)
    body = np.zeros((t.size, 3))
    body[:, 0] = a / T * t
    body[:, 2] = params.body_height_m
    np.testing.assert_array_equal(result.body_world_m, body)  # 4.2: constant velocity and height

    offsets = np.asarray(params.phase_offsets)
    u = t[:, None] / T + offsets
    cycle, phase = np.floor(u), u - np.floor(u)
    swing_s = np.where(phase < beta, 0.0, (phase - beta) / (1 - beta))
    x, z = cycloid(swing_s, a, h)
    hip = robot.hip_positions_m
    feet = np.stack(
        [
            a * (cycle - offsets) + hip[:, 0] + a * beta / 2 + x,
            np.broadcast_to(hip[:, 1], x.shape),
            z,
        ],
        axis=-1,
    )
    np.testing.assert_allclose(result.feet_world_m, feet, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(result.feet_body_m, result.feet_world_m - body[:, None, :])
    ik = inverse_kinematics(result.feet_body_m, robot, np.asarray(params.knee_sign, float))
    np.testing.assert_array_equal(result.joint_angles_rad, ik.angles_rad)

    # sway_zmp means nothing without sway: the same arrays, bit for bit.
    other = plan(params.model_copy(update={"sway": 0.0, "sway_zmp": 0.3}), robot)
    for name in ("body_world_m", "feet_world_m", "feet_body_m", "joint_angles_rad"):
        np.testing.assert_array_equal(getattr(other, name), getattr(result, name))


def test_sway_is_off_by_default_and_on_reset():
    assert GaitParams().sway == 0.0
    assert GaitParams.model_fields["sway"].default == 0.0


@pytest.mark.parametrize("field", ["sway", "sway_zmp"])
@pytest.mark.parametrize("value", [-0.01, 1.01, math.nan, math.inf])
def test_sway_gains_outside_0_to_1_are_refused(field, value):
    with pytest.raises(ValidationError, match=field):
        GaitParams(**{field: value})


# --- sway 1 puts the CoM (or the ZMP) on the support line -----------------------------------------


@pytest.mark.parametrize("update", MOVES.values(), ids=MOVES.keys())
def test_with_sway_the_com_stays_on_the_support_line(robot, mass, update):
    params = GaitParams(sway=1.0, sway_zmp=0.0, **update)
    _, pose = dense_pose(params, robot)
    assert pose.ok.all()
    com = world_com(pose, mass)
    distance = distance_to_support_line(com[:, :2], pose)
    assert distance.size > 1000  # sampled densely, not only at keyframes
    assert distance.max() < LINE_TOLERANCE_M, distance.max()
    # ... where the paper's constant-velocity body leaves it well off the line.
    _, paper = dense_pose(params.model_copy(update={"sway": 0.0}), robot)
    paper_com = world_com(paper, mass)
    assert distance_to_support_line(paper_com[:, :2], paper).max() > 0.01


@pytest.mark.parametrize("update", GAITS.values(), ids=GAITS.keys())
def test_with_the_zmp_sway_the_cart_table_zmp_stays_on_the_support_line(robot, mass, update):
    params = GaitParams(sway=1.0, sway_zmp=1.0, **update)
    times = np.arange(4000) * (params.period_s / 4000)  # one cycle, evenly: it wraps
    pose = pose_at(params, robot, times)
    com = pose.body_world_m + mass.com_body_m(pose.joint_angles_rad)
    relative = com.copy()
    relative[:, 0] -= params.body_speed_mps * times  # periodic once B0's steady x is taken off
    dt = times[1] - times[0]
    acceleration = (np.roll(relative, -1, 0) - 2 * relative + np.roll(relative, 1, 0)) / dt**2
    zmp = com[:, :2] - com[:, 2].mean() / GRAVITY_MPS2 * acceleration[:, :2]
    assert distance_to_support_line(zmp, pose).max() < LINE_TOLERANCE_M
    # The CoM itself swings less than the static sway and so stays off the line.
    assert distance_to_support_line(com[:, :2], pose).max() > 0.002


def test_a_half_sway_is_half_the_offset(robot):
    full = plan(GaitParams(sway=1.0), robot).body_world_m
    half = plan(GaitParams(sway=0.5), robot).body_world_m
    paper = plan(GaitParams(), robot).body_world_m
    np.testing.assert_allclose(half - paper, 0.5 * (full - paper), atol=1e-15)


def test_the_sway_is_sideways_and_the_feet_stay_put(robot):
    swayed = plan(GaitParams(sway=1.0, sway_zmp=0.0), robot)
    paper = plan(GaitParams(), robot)
    np.testing.assert_array_equal(swayed.feet_world_m, paper.feet_world_m)
    np.testing.assert_array_equal(swayed.body_world_m[:, 2], paper.body_world_m[:, 2])
    offset = swayed.body_world_m - paper.body_world_m
    assert np.abs(offset[:, 1]).max() > 0.015  # the zigzag: ±2.5 cm for this robot
    # Body-frame feet are the world feet seen from the swayed body, and the IK reaches them.
    np.testing.assert_allclose(
        swayed.feet_body_m, swayed.feet_world_m - swayed.body_world_m[:, None], atol=1e-15
    )
    assert swayed.feasible


# --- a continuous body --------------------------------------------------------------------------


@pytest.mark.parametrize("zmp", [0.0, 1.0])
@pytest.mark.parametrize("update", MOVES.values(), ids=MOVES.keys())
def test_the_swayed_body_path_and_velocity_are_continuous(robot, update, zmp):
    """Halving the sample spacing halves the velocity change between samples (a continuous
    velocity, no kink) and the step (no jump), and the path wraps round the cycle."""
    params = GaitParams(sway=1.0, sway_zmp=zmp, **update)
    steps = []
    for samples in (4000, 8000):
        times, pose = dense_pose(params, robot, cycles=2.0, samples=samples)
        dt = times[1] - times[0]
        velocity = np.diff(pose.body_world_m, axis=0) / dt
        steps.append((np.abs(velocity).max(), np.abs(np.diff(velocity, axis=0)).max()))
    (speed, change), (speed_fine, change_fine) = steps
    assert speed_fine == pytest.approx(speed, rel=0.01)  # bounded velocity: no position jump
    assert speed < 0.5
    assert change_fine < 0.6 * change  # continuous velocity: its steps shrink with dt
    # The blend bounds the acceleration (the paper's gait turns the zigzag's corner at 7.6 m/s²;
    # unblended it takes 36), in proportion to a / T²; the ZMP sway, low-passed by the
    # cart-table model, needs far less.
    scale = (max(abs(params.stride_m), 0.1) / params.period_s**2) / 0.1
    assert change_fine / (times[1] - times[0]) < scale * (10.0 if zmp == 0.0 else 2.0)
    # One cycle later the body stands where the paper's does, relative to its own path.
    later = np.array([0.123, 0.123 + params.period_s])
    swayed = pose_at(params, robot, later)
    paper = pose_at(params.model_copy(update={"sway": 0.0}), robot, later)
    offset = rotate((swayed.body_world_m - paper.body_world_m)[:, :2], -paper.body_yaw_rad)
    np.testing.assert_allclose(offset[1], offset[0], atol=1e-12)


def test_preview_and_keyframes_agree(robot):
    params = GaitParams(sway=1.0, keyframes=20)
    keyframes = plan(params, robot)
    preview = pose_at(params, robot, keyframes.times_s)
    np.testing.assert_allclose(preview.body_world_m, keyframes.body_world_m, atol=1e-15)
    np.testing.assert_allclose(preview.joint_angles_rad, keyframes.joint_angles_rad, atol=1e-15)


def test_the_profile_is_solved_densely_enough_for_the_blend():
    # At least a dozen solved instants across each blend window.
    from app.planning.sway import BLEND_HALF_WINDOW

    assert 2 * BLEND_HALF_WINDOW * CYCLE_SAMPLES >= 12


# --- feasibility follows the swayed body ---------------------------------------------------------

PROBLEM_KINDS = set(ProblemKind.__args__)  # type: ignore[attr-defined]


def test_a_sway_beyond_the_hip_roll_limit_is_refused_naming_the_hip(robot):
    narrow = robot.joint_upper_rad.copy()
    lower = robot.joint_lower_rad.copy()
    narrow[:, 0], lower[:, 0] = 0.08, -0.08  # hips that roll only ±4.6°
    tight = dataclasses.replace(robot, joint_lower_rad=lower, joint_upper_rad=narrow)
    assert plan(GaitParams(), tight).feasible
    swayed = plan(GaitParams(sway=1.0, sway_zmp=0.0), tight)
    assert not swayed.feasible
    assert {p.kind for p in swayed.problems} == {"joint_limit"}
    assert {p.joint for p in swayed.problems} == {f"{leg}_hip" for leg in LEGS}
    assert all("_hip" in p.message and "frame" in p.message for p in swayed.problems)


@pytest.mark.parametrize(
    "update",
    [
        {"body_height_m": 0.3},  # out of reach
        {"period_s": 0.2},  # too fast for the servos
        {"duty": 0.4},  # no foot on the ground
    ],
)
def test_an_infeasible_gait_stays_infeasible_with_sway_and_says_why(robot, update):
    paper = plan(GaitParams(**update), robot)
    swayed = plan(GaitParams(sway=1.0, **update), robot)
    assert not paper.feasible and not swayed.feasible
    kinds = {p.kind for p in swayed.problems}
    assert kinds <= PROBLEM_KINDS
    assert kinds & {p.kind for p in paper.problems}
    assert all(p.leg in (None, *LEGS) for p in swayed.problems)


def test_the_mass_model_is_read_once_per_urdf(robot):
    assert robot_mass_model(robot) is robot_mass_model(robot)


# --- any robot the leg model reads ---------------------------------------------------------------


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("robots")
    return {
        name: load_robot(write_robot(folder / name, spec))
        for name, spec in SYNTHETIC_ROBOTS.items()
    }


@pytest.mark.parametrize("name", sorted(SYNTHETIC_ROBOTS))
def test_the_com_of_a_robot_with_its_own_names_axes_and_frames_is_mujocos(synthetic, name):
    robot = synthetic[name]
    mass = robot_mass_model(robot)
    quadruped = build_model(robot)
    model, data = quadruped.model, mujoco.MjData(quadruped.model)
    for angles in np.random.default_rng(4).uniform(
        robot.joint_lower_rad, robot.joint_upper_rad, size=(10, 4, 3)
    ):
        mujoco.mj_resetData(model, data)
        data.qpos[quadruped.joint_qpos_index] = angles.reshape(12)
        if quadruped.root_in_body is not None:  # the body frame at the origin, level, facing +x
            data.qpos[:3] = quadruped.root_in_body[:3, 3]
        data.qpos[3:7] = quadruped.root_quat_wxyz()
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        np.testing.assert_allclose(mass.com_body_m(angles), data.subtree_com[1], atol=1e-12)


@pytest.mark.parametrize("name", sorted(SYNTHETIC_ROBOTS))
def test_the_sway_keeps_any_robots_com_on_the_support_line(synthetic, name):
    robot = synthetic[name]
    params = sensible_gait(robot).model_copy(update={"sway": 1.0, "sway_zmp": 0.0})
    result = plan(params, robot)
    assert result.feasible, result.problems[:3]
    _, pose = dense_pose(params, robot, cycles=1.0, samples=2000)
    distance = distance_to_support_line(world_com(pose, robot_mass_model(robot))[:, :2], pose)
    assert distance.size > 300
    assert distance.max() < LINE_TOLERANCE_M


def test_a_swayed_plan_imports_none_of_the_heavy_libraries():
    """The masses are read with lxml, as the joints are: ``trotter plan --sway 1`` starts fast."""
    from tests.integration.test_cold_start import imported_after

    code = (
        "from app.planning.gait import GaitParams, plan\n"
        "from app.model.robot import default_robot\n"
        "result = plan(GaitParams(sway=1.0), default_robot())\n"
        "assert result.feasible and abs(result.body_world_m[:, 1]).max() > 0.01"
    )
    assert imported_after(code) == set()


def test_the_lxml_masses_are_yourdfpys(robot):
    from app.model.mass import read_link_masses

    ours = read_link_masses(robot.urdf_path)
    urdf = load_urdf(robot.urdf_path)
    theirs = {link.name: link.inertial for link in urdf.robot.links if link.inertial is not None}
    assert set(ours) == set(theirs)
    for name, inertial in theirs.items():
        assert ours[name].mass_kg == inertial.mass
        np.testing.assert_array_equal(ours[name].com_m, np.asarray(inertial.origin)[:3, 3])
