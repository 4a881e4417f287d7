"""The trot planner: the paper's experiment, the composite-cycloid swing of equation (8), the
no-slip support, diagonal pairs in unison, the keyframe timing, the feasibility report, and
hypothesis properties over the full parameter ranges."""

from __future__ import annotations

import itertools
import json
import re
import typing

import annotated_types
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from app.model.kinematics import IKStatus, forward_kinematics, inverse_kinematics
from app.model.robot import JOINTS, LEGS, default_robot
from app.planning.gait import (
    DIAGONAL_PAIRS,
    GaitParams,
    ProblemKind,
    _distinct_decimals,
    foot_and_body_world,
    plan,
    support_gaps,
    swing_position,
    swing_velocity,
)

PAPER = GaitParams(stride_m=0.1, period_s=1.0, duty=0.5)  # section 5: a = 0.1 m, T = 1 s
LEG = {name: i for i, name in enumerate(LEGS)}


@pytest.fixture(scope="module")
def robot():
    return default_robot()


@pytest.fixture(scope="module")
def fine(robot):
    """The paper's experiment sampled at 2000 keyframes (0.5 ms apart)."""
    return plan(PAPER.model_copy(update={"keyframes": 2000}), robot)


def contact_runs(contact: np.ndarray) -> list[np.ndarray]:
    """Frame indices of each unbroken run of True."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], contact.astype(int), [0]])))
    return [np.arange(start, end) for start, end in zip(edges[::2], edges[1::2], strict=True)]


def transitions(contact: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interior frames of lift-off (first swing frame) and touch-down (first support frame)."""
    change = np.diff(contact.astype(int))
    return np.flatnonzero(change == -1) + 1, np.flatnonzero(change == 1) + 1


# --- the paper's experiment -------------------------------------------------------------------


def test_papers_experiment_gives_a_body_speed_of_0_1_m_per_s(robot):
    result = plan(PAPER, robot)
    assert result.body_speed_mps == pytest.approx(0.1, abs=1e-15)
    assert PAPER.body_speed_mps == pytest.approx(0.1, abs=1e-15)
    # Measured from where the body is.
    body, t = result.body_world_m, result.times_s
    np.testing.assert_allclose(np.diff(body[:, 0]) / np.diff(t), 0.1, rtol=1e-12)
    assert (body[-1, 0] - body[0, 0]) / (t[-1] - t[0]) == pytest.approx(0.1, rel=1e-12)
    np.testing.assert_array_equal(body[:, 1], 0.0)
    np.testing.assert_array_equal(body[:, 2], PAPER.body_height_m)  # constant height
    assert result.feasible, result.problems[:3]
    assert "feasible" in result.summary() and "INFEASIBLE" not in result.summary()


def test_over_one_cycle_body_and_every_foot_advance_one_stride(robot):
    body, feet, _ = foot_and_body_world(PAPER, robot, np.array([0.0, PAPER.period_s]))
    assert body[1, 0] - body[0, 0] == pytest.approx(PAPER.stride_m, abs=1e-15)
    np.testing.assert_allclose(
        feet[1] - feet[0], np.tile([PAPER.stride_m, 0, 0], (4, 1)), atol=1e-15
    )


@pytest.mark.parametrize(
    "period_s, keyframes", [(1.0, 20), (1.0, 2000), (0.8, 7), (3.0, 2), (20, 100)]
)
def test_keyframe_interval_is_period_over_keyframes(robot, period_s, keyframes):
    params = GaitParams(period_s=period_s, keyframes=keyframes)
    result = plan(params, robot)
    interval = period_s / keyframes
    assert result.keyframe_interval_s == pytest.approx(interval, rel=1e-15)
    assert result.frames == keyframes
    assert result.times_s[0] == 0.0
    np.testing.assert_allclose(np.diff(result.times_s), interval, rtol=1e-9)
    assert result.times_s[-1] == pytest.approx(period_s - interval, rel=1e-12)


# --- swing: equation (8) ------------------------------------------------------------------------


def _paper_swing(t, t0, a, h):
    """Equation (8) as printed: X on [0, t0], Z on the rising half [0, t0/2]."""
    x = a * (t / t0 - np.sin(2 * np.pi * t / t0) / (2 * np.pi))
    z = 2 * h * (t / t0 - np.sin(4 * np.pi * t / t0) / (4 * np.pi))
    return x, z


def test_swing_is_equation_8_and_the_falling_half_mirrors_the_rising_half():
    a, h, t0 = 0.1, 0.03, 0.5
    s = np.linspace(0.0, 1.0, 10001)
    x, z = swing_position(s, a, h).T
    paper_x, paper_z = _paper_swing(s * t0, t0, a, h)
    np.testing.assert_allclose(x, paper_x, atol=1e-15)
    rising = s <= 0.5
    np.testing.assert_allclose(z[rising], paper_z[rising], atol=1e-15)
    # Mirror: Z(t0 - t) = Z(t); and X is point-symmetric about the middle of the swing.
    np.testing.assert_allclose(z, z[::-1], atol=1e-15)
    np.testing.assert_allclose(x + x[::-1], a, atol=1e-15)
    assert x[0] == 0 and x[-1] == pytest.approx(a, abs=1e-15)
    assert z[0] == 0 and abs(z[-1]) < 1e-15
    assert np.all(z >= -1e-17) and np.all(np.diff(x) >= 0)


@pytest.mark.parametrize("height_m", [0.0, 0.01, 0.03, 0.12])
def test_swing_reaches_exactly_the_swing_height_at_half_the_swing_time(height_m):
    z_mid = swing_position(0.5, 0.1, height_m)[1]
    assert z_mid == pytest.approx(height_m, rel=1e-14, abs=1e-18)
    s = np.linspace(0, 1, 100001)
    z = swing_position(s, 0.1, height_m)[:, 1]
    assert z.max() <= height_m * (1 + 1e-14)
    if height_m:
        assert s[np.argmax(z)] == pytest.approx(0.5, abs=1e-5)


def test_planned_swing_peaks_at_the_swing_height_mid_swing(robot):
    params = PAPER.model_copy(update={"keyframes": 20, "swing_height_m": 0.04})
    result = plan(params, robot)
    height = params.swing_height_m
    z = result.feet_world_m[..., 2]
    assert z.max() == pytest.approx(height, abs=1e-12)
    # LF (phase 0) swings over [βT, T]; its mid-swing is the keyframe at t = 0.75 s.
    mid = int(np.argmin(np.abs(result.times_s - 0.75)))
    assert z[mid, LEG["LF"]] == pytest.approx(height, abs=1e-12)
    assert z[mid, LEG["RH"]] == pytest.approx(height, abs=1e-12)


@pytest.mark.parametrize("a, h, t0", [(0.1, 0.03, 0.5), (0.25, 0.1, 0.2), (0.0, 0.05, 1.0)])
def test_swing_velocity_is_the_derivative_and_zero_at_lift_off_and_touch_down(a, h, t0):
    for s in (0.0, 1.0):
        np.testing.assert_allclose(swing_velocity(s, a, h, t0), [0.0, 0.0], atol=1e-15)
    # It is the time derivative of swing_position (central differences, away from the ends).
    ds = 1e-6
    s = np.linspace(0.01, 0.99, 999)
    numeric = (swing_position(s + ds, a, h) - swing_position(s - ds, a, h)) / (2 * ds * t0)
    np.testing.assert_allclose(swing_velocity(s, a, h, t0), numeric, rtol=1e-6, atol=1e-9)
    # Acceleration (derivative of the velocity) is zero at both ends too.
    peak = 2 * np.pi * max(a, 4 * h) / t0**2  # the largest |X''| or |Z''| of the swing
    for s0, step in ((0.0, ds), (1.0, -ds)):
        accel = (swing_velocity(s0 + step, a, h, t0) - swing_velocity(s0, a, h, t0)) / (step * t0)
        assert np.all(np.abs(accel) < 1e-4 * peak), accel


def test_planned_swing_feet_leave_and_land_at_zero_ground_velocity_and_acceleration(fine, robot):
    dt = fine.keyframe_interval_s
    feet, contact = fine.feet_world_m, fine.contact
    peak_speed = 2 * PAPER.stride_m / PAPER.swing_time_s  # X'(t0/2)
    # Largest |X''| and |Z''| of the swing; a profile with a jerk-free start has ~0 at the ends.
    t0 = PAPER.swing_time_s
    peak_accel = (
        np.array([2 * np.pi * PAPER.stride_m, 1.0, 8 * np.pi * PAPER.swing_height_m]) / t0**2
    )
    checked = 0
    for i in range(4):
        lift, land = transitions(contact[:, i])
        for k in np.concatenate([lift, land]):
            velocity = (feet[k + 1, i] - feet[k - 1, i]) / (2 * dt)
            accel = (feet[k + 1, i] - 2 * feet[k, i] + feet[k - 1, i]) / dt**2
            assert np.all(np.abs(velocity) < 1e-5 * peak_speed), (LEGS[i], k, velocity)
            assert np.all(np.abs(accel) < 1e-2 * peak_accel), (LEGS[i], k, accel)
            checked += 1
    # LF and RH land at frame 0 and RF and LH lift off there; the other four are inside.
    assert checked == 4
    # Mid-swing the feet do move, at the analytic speed: the check above is not vacuous.
    lift, land = transitions(contact[:, LEG["LF"]])
    mid = (lift[0] + fine.frames) // 2
    velocity = (feet[mid + 1, 0] - feet[mid - 1, 0]) / (2 * dt)
    s = (fine.times_s[mid] / PAPER.period_s - PAPER.duty) / (1 - PAPER.duty)
    expected = swing_velocity(s, PAPER.stride_m, PAPER.swing_height_m, PAPER.swing_time_s)
    np.testing.assert_allclose(velocity[[0, 2]], expected, rtol=1e-5, atol=1e-9)
    assert velocity[0] == pytest.approx(peak_speed, rel=1e-4)


def test_every_foot_lifts_and_lands_smoothly_across_the_cycle_boundary(robot):
    # Two cycles straight from the planner's world motion, so no transition sits on an edge.
    dt = 1e-4
    t = np.arange(0, 2 * PAPER.period_s, dt)
    _, feet, contact = foot_and_body_world(PAPER, robot, t)
    for i in range(4):
        lift, land = transitions(contact[:, i])
        assert len(lift) >= 1 and len(land) >= 1
        for k in np.concatenate([lift, land]):
            velocity = (feet[k + 1, i] - feet[k - 1, i]) / (2 * dt)
            assert np.all(np.abs(velocity) < 1e-6), (LEGS[i], k, velocity)


# --- support ------------------------------------------------------------------------------------


def test_support_feet_do_not_slip_in_the_world(fine, robot):
    v = PAPER.body_speed_mps
    dt = fine.keyframe_interval_s
    for i in range(4):
        runs = contact_runs(fine.contact[:, i])
        assert runs
        for run in runs:
            world = fine.feet_world_m[run, i]
            np.testing.assert_allclose(world, np.broadcast_to(world[0], world.shape), atol=1e-12)
            np.testing.assert_array_equal(world[:, 2], 0.0)
            # In the body frame the support foot sweeps back at the body speed.
            body = fine.feet_body_m[run, i]
            np.testing.assert_allclose(np.diff(body[:, 0]) / dt, -v, rtol=1e-6)
            np.testing.assert_allclose(body[:, 2], -PAPER.body_height_m, atol=1e-15)
    # Swing feet are off the ground between lift-off and touch-down.
    swing = ~fine.contact
    lifted = fine.feet_world_m[..., 2][swing]
    assert np.all(lifted >= 0) and np.mean(lifted > 0) > 0.99


def test_feet_body_is_feet_world_minus_body(fine):
    np.testing.assert_allclose(
        fine.feet_body_m, fine.feet_world_m - fine.body_world_m[:, None, :], atol=1e-15
    )


def test_touch_down_lands_one_stride_ahead_of_lift_off(robot):
    t = np.arange(0, 2 * PAPER.period_s, 1e-3)
    _, feet, contact = foot_and_body_world(PAPER, robot, t)
    for i in range(4):
        runs = contact_runs(contact[:, i])
        for before, after in itertools.pairwise(runs):
            step = feet[after[0], i] - feet[before[-1], i]
            np.testing.assert_allclose(step, [PAPER.stride_m, 0, 0], atol=1e-12)


# --- trot: diagonal pairs -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "changes",
    [{}, {"keyframes": 2000}, {"duty": 0.7, "stride_m": 0.06}, {"keyframes": 13, "period_s": 0.7}],
)
def test_diagonal_legs_move_in_unison(robot, changes):
    result = plan(PAPER.model_copy(update=changes), robot)
    hip = robot.hip_positions_m
    for first, second in DIAGONAL_PAIRS:
        i, j = LEG[first], LEG[second]
        np.testing.assert_array_equal(result.contact[:, i], result.contact[:, j])
        np.testing.assert_allclose(
            result.feet_body_m[:, i] - hip[i], result.feet_body_m[:, j] - hip[j], atol=1e-12
        )
        np.testing.assert_allclose(
            result.joint_angles_rad[:, i], result.joint_angles_rad[:, j], atol=1e-9
        )
    # The two pairs are half a cycle apart: the swing of one is the support of the other.
    shift = result.frames // 2
    if result.frames % 2 == 0:
        np.testing.assert_array_equal(
            result.contact[:, LEG["LF"]], np.roll(result.contact[:, LEG["RF"]], shift)
        )


def test_at_duty_one_half_exactly_one_pair_stands_at_every_keyframe(fine):
    lf, rf = fine.contact[:, LEG["LF"]], fine.contact[:, LEG["RF"]]
    assert np.all(lf != rf)


# --- the feasibility report ---------------------------------------------------------------------


def _kinds(result) -> set[str]:
    return {p.kind for p in result.problems}


def _joint_index(problem) -> int:
    """Where a problem's joint (a full name: ``LF_knee``) sits in its leg's (hip, shoulder,
    knee); the name must belong to the problem's leg."""
    leg, _, joint = problem.joint.partition("_")
    assert leg == problem.leg, problem
    return JOINTS.index(joint)


def test_a_problem_names_its_joint_in_full_and_its_leg_apart(robot):
    """One name for a joint everywhere: the URDF's (``RF_shoulder``), the leg in ``leg``."""
    params = GaitParams(
        stride_m=0.15, swing_height_m=0.06, period_s=2.0, duty=0.75, body_height_m=0.15,
        keyframes=10, knee_sign=(1, -1, 1, 1),
    )  # fmt: skip
    result = plan(params, robot)
    assert [p.to_dict() for p in result.problems] == [
        {
            "frame": 4,
            "leg": "RF",
            "joint": "RF_shoulder",
            "kind": "joint_limit",
            "message": "frame 4 (t=0.800 s), leg RF, joint RF_shoulder: angle 1.615 rad > "
            "1.571 rad limit",
        }
    ]
    assert result.problems[0].joint in robot.joint_names
    assert f"{result.problems[0].joint}_rad" in result.csv_columns()


def test_an_unreachable_body_height_reports_every_leg_out_of_reach(robot):
    result = plan(GaitParams(body_height_m=0.3), robot)
    assert not result.feasible and _kinds(result) == {"out_of_reach"}
    located = {(p.frame, p.leg) for p in result.problems}
    assert located == {(k, leg) for k in range(result.frames) for leg in LEGS}
    for p in result.problems:
        assert p.joint is None
        assert f"frame {p.frame} " in p.message and f"leg {p.leg}" in p.message
    assert "INFEASIBLE" in result.summary()


def test_a_too_long_stride_is_out_of_reach_mid_swing(robot):
    result = plan(GaitParams(stride_m=0.4, period_s=3.0), robot)
    assert not result.feasible and "out_of_reach" in _kinds(result)
    for p in result.problems:
        if p.kind == "out_of_reach":
            assert not result.contact[p.frame, LEG[p.leg]]  # it is the swing that overreaches


def test_a_low_body_reports_the_joint_beyond_its_limit(robot):
    result = plan(GaitParams(body_height_m=0.05), robot)
    limited = [p for p in result.problems if p.kind == "joint_limit"]
    assert limited and not result.feasible
    ik = inverse_kinematics(result.feet_body_m, robot)
    for p in limited:
        i, j = LEG[p.leg], _joint_index(p)
        assert ik.status[p.frame, i] == IKStatus.JOINT_LIMIT
        assert ik.beyond_limit[p.frame, i, j]
        angle = result.joint_angles_rad[p.frame, i, j]
        assert not robot.joint_lower_rad[i, j] <= angle <= robot.joint_upper_rad[i, j]
        assert f"joint {p.joint}" in p.message and f"frame {p.frame} " in p.message
    assert {p.joint for p in limited} >= {"LF_knee", "RF_knee"}  # the knee folds past 135°


def test_a_short_period_reports_joint_speed_above_the_servo_limit(robot):
    result = plan(GaitParams(period_s=0.2), robot)
    fast = [p for p in result.problems if p.kind == "joint_speed"]
    assert fast and _kinds(result) == {"joint_speed"}
    top = robot.max_joint_speed_rad_s
    angles, dt = result.joint_angles_rad, result.keyframe_interval_s
    for p in fast:
        i, j = LEG[p.leg], _joint_index(p)
        step = abs(angles[(p.frame + 1) % result.frames, i, j] - angles[p.frame, i, j])
        assert step / dt > top
        assert "rad/s" in p.message and f"joint {p.joint}" in p.message
    # The slow paper gait stays under the limit everywhere.
    assert plan(PAPER, robot).peak_joint_speed_rad_s <= top


@given(st.floats(0.1, 100.0), st.floats(1e-6, 1.0))
def test_a_speed_problem_never_reads_as_needing_the_speed_the_servo_has(top, excess):
    """A speed just over the limit used to read "needs 7.48 rad/s ... tops out at 7.48 rad/s"."""
    need, limit = _distinct_decimals(top * (1 + excess), top)
    assert float(need) > float(limit)
    assert len(limit.split(".")[1]) >= 2


@pytest.mark.parametrize("duty", [0.3, 0.4, 0.45])
def test_duty_below_one_half_reports_no_support(robot, duty):
    result = plan(GaitParams(duty=duty, keyframes=40), robot)
    assert _kinds(result) == {"no_support"}
    airborne = set(np.flatnonzero(~result.contact.any(axis=1)).tolist())
    reported = {p.frame for p in result.problems}
    assert airborne and airborne <= reported
    # A keyframe exactly at a gap's start may still flag the leg that is just lifting off.
    starts = [start * result.params.period_s for start, _ in support_gaps(result.params)]
    for k in reported - airborne:
        assert np.min(np.abs(result.times_s[k] - np.array(starts))) < 1e-9
    for p in result.problems:
        assert p.leg is None and p.joint is None and "no foot on the ground" in p.message


def test_a_support_gap_between_keyframes_is_still_reported(robot):
    result = plan(GaitParams(duty=0.49, keyframes=20), robot)
    assert result.contact.any(axis=1).all()  # no keyframe falls inside the 10 ms gaps
    assert _kinds(result) == {"no_support"} and not result.feasible


def test_support_gaps_of_the_trot():
    assert support_gaps(GaitParams(duty=0.5)) == []
    assert support_gaps(GaitParams(duty=0.8)) == []
    gaps = support_gaps(GaitParams(duty=0.4))
    np.testing.assert_allclose(gaps, [(0.4, 0.5), (0.9, 1.0)], atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(
    duty=st.floats(0.01, 0.99),
    phases=st.tuples(*[st.floats(0.0, 0.999)] * 4),
)
def test_property_support_gaps_match_the_contact_pattern(duty, phases):
    params = GaitParams(duty=duty, phase_offsets=phases)
    gaps = support_gaps(params)
    u = np.linspace(0, 1, 4001)[:-1]
    on_ground = (np.mod(u[:, None] + np.array(phases), 1.0) < duty).any(axis=1)
    in_gap = np.zeros_like(u, dtype=bool)
    for start, end in gaps:
        assert 0 <= start < end <= 1
        in_gap |= (u >= start) & (u < end)
    # Away from the gap edges, a gap is exactly a time when no foot is on the ground.
    edges = np.array([e for gap in gaps for e in gap] + [(-p) % 1 for p in phases])
    edges = np.concatenate([edges, (edges + duty) % 1, [0.0, 1.0]])
    clear = np.min(np.abs(u[:, None] - edges[None]), axis=1) > 1e-6
    np.testing.assert_array_equal(in_gap[clear], ~on_ground[clear])


# --- parameter validation -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "bad",
    [
        {"period_s": -1.0},
        {"period_s": 0.0},
        {"duty": 0.0},
        {"duty": 1.0},
        {"duty": 1.5},
        {"keyframes": 1},
        {"stride_m": -0.6},
        {"stride_m": float("nan")},
        {"body_height_m": float("inf")},
        {"swing_height_m": -0.01},
        {"phase_offsets": (0.0, 0.5, 1.0, 0.5)},
        {"phase_offsets": (0.0, 0.5, float("nan"), 0.5)},
        {"knee_sign": (1, 0, 1, 1)},
        {"unknown": 1},
    ],
)
def test_bad_parameters_are_refused(bad):
    with pytest.raises(ValidationError):
        GaitParams(**bad)


def test_params_are_frozen():
    with pytest.raises(ValidationError):
        PAPER.stride_m = 0.2  # type: ignore[misc]


# --- properties over the full parameter ranges --------------------------------------------------


def _bounds(name: str) -> dict:
    """Hypothesis float/int bounds from the GaitParams field's own constraints."""
    bounds: dict = {}
    for item in GaitParams.model_fields[name].metadata:
        if isinstance(item, annotated_types.Ge):
            bounds["min_value"] = item.ge
        elif isinstance(item, annotated_types.Gt):
            bounds["min_value"], bounds["exclude_min"] = item.gt, True
        elif isinstance(item, annotated_types.Le):
            bounds["max_value"] = item.le
        elif isinstance(item, annotated_types.Lt):
            bounds["max_value"], bounds["exclude_max"] = item.lt, True
    return bounds


def _float_field(name: str):
    return st.floats(allow_nan=False, allow_infinity=False, **_bounds(name))


def _int_field(name: str):
    b = _bounds(name)
    return st.integers(b["min_value"], b["max_value"])


gait_params = st.builds(
    GaitParams,
    stride_m=_float_field("stride_m"),
    swing_height_m=_float_field("swing_height_m"),
    period_s=_float_field("period_s"),
    duty=_float_field("duty"),
    body_height_m=_float_field("body_height_m"),
    # Mostly short plans, so the run stays quick, but the whole range is drawn too.
    keyframes=st.one_of(st.integers(2, 120), _int_field("keyframes")),
    phase_offsets=st.one_of(
        st.just((0.0, 0.5, 0.0, 0.5)),
        st.tuples(*[st.floats(0.0, 1.0, exclude_max=True)] * 4),
    ),
    knee_sign=st.tuples(*[st.sampled_from([1, -1])] * 4),
)

KINDS = set(typing.get_args(ProblemKind))


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(gait_params)
def test_property_every_plan_is_finite_and_honest(params):
    robot = default_robot()
    result = plan(params, robot)
    n = params.keyframes
    arrays = {
        "times_s": (result.times_s, (n,)),
        "body_world_m": (result.body_world_m, (n, 3)),
        "feet_world_m": (result.feet_world_m, (n, 4, 3)),
        "feet_body_m": (result.feet_body_m, (n, 4, 3)),
        "joint_angles_rad": (result.joint_angles_rad, (n, 4, 3)),
        "joint_speed_rad_s": (result.joint_speed_rad_s, (n, 4, 3)),
    }
    for name, (array, shape) in arrays.items():
        assert array.shape == shape, name
        assert np.isfinite(array).all(), name
    assert result.contact.shape == (n, 4) and result.contact.dtype == bool
    assert result.feasible == (len(result.problems) == 0)

    for p in result.problems:
        assert 0 <= p.frame < n
        assert p.kind in KINDS
        assert p.leg is None or p.leg in LEGS
        assert p.joint is None or p.joint in [f"{p.leg}_{joint}" for joint in JOINTS]
        assert f"frame {p.frame} " in p.message
        if p.leg is not None:
            assert f"leg {p.leg}" in p.message
        if p.joint is not None:
            assert f"joint {p.joint}" in p.message

    # The report is exactly what an independent IK and speed check find.
    ik = inverse_kinematics(result.feet_body_m, robot, np.array(params.knee_sign))
    top = robot.max_joint_speed_rad_s
    step = np.abs(np.roll(result.joint_angles_rad, -1, axis=0) - result.joint_angles_rad)
    speed = step / params.keyframe_interval_s
    np.testing.assert_allclose(result.joint_speed_rad_s, speed, rtol=1e-12)
    expected = {
        "out_of_reach": np.broadcast_to(
            (ik.status == IKStatus.OUT_OF_REACH)[..., None], speed.shape
        ),
        "inside_inner_limit": np.broadcast_to(
            (ik.status == IKStatus.INSIDE_INNER_LIMIT)[..., None], speed.shape
        ),
        "joint_limit": ik.beyond_limit & (ik.status == IKStatus.JOINT_LIMIT)[..., None],
        "joint_speed": (speed > top) & (ik.status == IKStatus.OK)[..., None],
    }
    for kind, mask in expected.items():
        reported = np.zeros(mask.shape, dtype=int)
        for p in result.problems:
            if p.kind == kind:
                joints = [_joint_index(p)] if p.joint else [0, 1, 2]
                reported[p.frame, LEG[p.leg], joints] += 1
        np.testing.assert_array_equal(reported, mask.astype(int), err_msg=kind)
    no_support = [p for p in result.problems if p.kind == "no_support"]
    assert bool(no_support) == bool(support_gaps(params))

    if result.feasible:
        assert ik.ok.all()
        assert np.all(result.joint_speed_rad_s <= top)
        np.testing.assert_allclose(
            forward_kinematics(result.joint_angles_rad, robot), result.feet_body_m, atol=1e-9
        )
        assert result.contact.any(axis=1).all()

    # Geometry that holds for every plan.
    feet_z = result.feet_world_m[..., 2]
    assert np.all(feet_z[result.contact] == 0)
    assert np.all((feet_z >= -1e-15) & (feet_z <= params.swing_height_m * (1 + 1e-12) + 1e-15))
    np.testing.assert_allclose(result.body_world_m[:, 2], params.body_height_m)


@settings(max_examples=40, deadline=None)
@given(gait_params, st.integers(2, 200))
def test_property_plans_serialise_to_plain_data(params, keyframes):
    params = params.model_copy(update={"keyframes": keyframes})
    result = plan(params, default_robot())
    data = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert len(data["frames"]) == params.keyframes
    assert data["feasible"] == result.feasible
    rows = result.to_csv().splitlines()
    assert len(rows) == params.keyframes + 1


# --- found untested by a mutation run -------------------------------------------------------------
# The problem finder's messages, found unchecked by a mutation run (tests/mutation): what each
# kind of problem says, which limit a joint passed, the speeds with two decimals, the support gap
# in seconds for a period other than 1 s, and a gap after the last keyframe reported at frame 0.


def _detail(message: str) -> str:
    return message.split(": ", 1)[1]


def test_an_unreachable_foot_says_so(robot):
    result = plan(GaitParams(body_height_m=0.3), robot)
    assert result.problems
    for p in result.problems:
        assert p.kind == "out_of_reach"
        assert p.message == (
            f"frame {p.frame} (t={result.times_s[p.frame]:.3f} s), leg {p.leg}: "
            "the foot target is out of reach"
        )


def test_a_joint_past_its_limit_names_the_limit_it_passed(robot):
    result = plan(GaitParams(body_height_m=0.05), robot)
    limited = [p for p in result.problems if p.kind == "joint_limit"]
    sides = set()
    for p in limited:
        assert p.joint is not None and p.leg is not None
        i, j = LEGS.index(p.leg), JOINTS.index(p.joint.split("_", 1)[1])
        angle = result.joint_angles_rad[p.frame, i, j]
        lower, upper = robot.joint_lower_rad[i, j], robot.joint_upper_rad[i, j]
        bound = f"< {lower:.3f}" if angle < lower else f"> {upper:.3f}"
        sides.add(bound[0])
        assert _detail(p.message) == f"angle {angle:.3f} rad {bound} rad limit"
    assert sides == {"<", ">"}  # both kinds of limit occur in this gait


def test_a_speed_problem_reads_with_two_decimals_where_they_differ(robot):
    result = plan(GaitParams(period_s=0.2), robot)
    fast = [p for p in result.problems if p.kind == "joint_speed"]
    assert fast
    top = f"{robot.max_joint_speed_rad_s:.2f}"
    for p in fast:
        found = re.fullmatch(
            r"needs (\d+\.\d+) rad/s to reach the next keyframe, "
            r"the servo tops out at (\d+\.\d+) rad/s",
            _detail(p.message),
        )
        assert found, p.message
        need, limit = found.groups()
        if need[: need.index(".") + 3] != top:
            assert (need[-3], limit) == (".", top), p.message


def test_a_support_gap_is_reported_in_seconds_of_the_period(robot):
    result = plan(GaitParams(duty=0.4, period_s=2.0, keyframes=40), robot)
    details = {_detail(p.message) for p in result.problems}
    assert details == {
        "no foot on the ground from t=0.800 s to 1.000 s",
        "no foot on the ground from t=1.800 s to 2.000 s",
    }
    frames = {p.frame for p in result.problems}
    assert frames == set(np.flatnonzero((result.times_s >= 0.8) & (result.times_s < 1.0))) | set(
        np.flatnonzero(result.times_s >= 1.8)
    )


def test_a_gap_after_the_last_keyframe_is_reported_at_the_first(robot):
    result = plan(GaitParams(duty=0.49, keyframes=20), robot)
    assert [(p.frame, _detail(p.message)) for p in result.problems] == [
        (0, "no foot on the ground from t=0.990 s to 1.000 s"),
        (10, "no foot on the ground from t=0.490 s to 0.500 s"),
    ]
