"""The metric definitions on hand-made motions (no simulation)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.physics.metrics import (
    RunRecord,
    compute_metrics,
    contact_point_travel,
    contact_runs,
    quat_multiply,
    roll_pitch_yaw,
    yaw_quaternion,
)
from app.physics.settings import SimulationSettings


def _rotation_about_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def test_contact_runs_find_each_unbroken_contact():
    contact = np.array([[1, 0, 0, 1], [1, 0, 1, 1], [0, 0, 1, 1], [1, 1, 0, 1]], dtype=bool)
    assert contact_runs(contact) == [(0, 0, 2), (3, 0, 4), (2, 1, 3), (0, 3, 4), (1, 3, 4)]


def test_a_rolling_sphere_does_not_slip_and_a_sliding_one_does():
    radius = 0.01
    samples = 11
    angles = np.linspace(0.0, 0.5, samples)
    rotations = np.stack([_rotation_about_y(a) for a in angles])[:, None].repeat(4, axis=1)
    rolling = np.zeros((samples, 4, 3))
    rolling[..., 0] = (radius * angles)[:, None]  # rolls along +x about +y
    rolling[..., 2] = radius
    contact = np.ones((samples, 4), dtype=bool)
    travel = contact_point_travel(rolling, rotations, np.full(4, radius), contact)
    assert np.abs(travel.sum(axis=0)).max() < 1e-4 * radius * 50  # third order in the step

    still = np.repeat(np.eye(3)[None, None], samples, axis=0).repeat(4, axis=1)
    sliding = rolling.copy()
    sliding[..., 0] = np.linspace(0.0, 0.02, samples)[:, None]
    travel = contact_point_travel(sliding, still, np.full(4, radius), contact)
    np.testing.assert_allclose(travel.sum(axis=0)[:, 0], 0.02)

    contact[5:, 2] = False  # leg 2 lifts off: no slip counted once it is in the air
    travel = contact_point_travel(sliding, still, np.full(4, radius), contact)
    assert travel.sum(axis=0)[2, 0] == pytest.approx(0.02 * 4 / 10)


def test_roll_pitch_yaw_of_known_rotations():
    def about(axis: int, angle: float) -> np.ndarray:
        q = np.zeros(4)
        q[0] = math.cos(angle / 2)
        q[1 + axis] = math.sin(angle / 2)
        return q

    np.testing.assert_allclose(roll_pitch_yaw(about(0, 0.3)), [0.3, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(roll_pitch_yaw(about(1, -0.2)), [0.0, -0.2, 0.0], atol=1e-12)
    np.testing.assert_allclose(roll_pitch_yaw(about(2, 1.0)), [0.0, 0.0, 1.0], atol=1e-12)
    # Yaw first, then pitch, then roll (Z-Y-X): the body's attitude is independent of heading.
    q = quat_multiply(yaw_quaternion(0.7), quat_multiply(about(1, 0.1), about(0, 0.2)))
    np.testing.assert_allclose(roll_pitch_yaw(q), [0.2, 0.1, 0.7], atol=1e-12)


def _about(axis: int, angle_rad: np.ndarray) -> np.ndarray:
    """(S, 4) wxyz quaternions turning ``angle_rad`` about body axis 0 (x, roll) or 1 (y, pitch)."""
    q = np.zeros((np.size(angle_rad), 4))
    q[:, 0] = np.cos(np.asarray(angle_rad) / 2)
    q[:, 1 + axis] = np.sin(np.asarray(angle_rad) / 2)
    return q


def _standing_record(
    quat_wxyz: np.ndarray,
    body_contact: np.ndarray | None = None,
    leg_contact: np.ndarray | None = None,
    height_m: np.ndarray | float = 0.14,
) -> RunRecord:
    """A body held at its planned height (or ``height_m``), all four feet down and no other
    geom touching (or the body or a leg where given), whose attitude is ``quat_wxyz`` (S, 4)
    sampled every 5 ms."""
    samples = quat_wxyz.shape[0]
    body = np.zeros((samples, 3))
    body[:, 2] = height_m
    none = np.zeros(samples, dtype=bool)
    feet = np.zeros((samples, 4, 3))
    feet[..., 0] = [0.085, 0.085, -0.085, -0.085]
    feet[..., 1] = [0.07, -0.07, -0.07, 0.07]
    return RunRecord(
        times_s=np.arange(samples) * 0.005,
        body_pos_m=body,
        body_quat_wxyz=quat_wxyz,
        joint_angles_rad=np.zeros((samples, 4, 3)),
        commanded_rad=np.zeros((samples, 4, 3)),
        joint_torque_nm=np.full((samples, 4, 3), 0.1),
        drive_torque_nm=np.full((samples, 4, 3), 0.1),
        feet_m=feet,
        foot_centres_m=feet + np.array([0.0, 0.0, 0.009]),
        foot_rotations=np.broadcast_to(np.eye(3), (samples, 4, 3, 3)).copy(),
        foot_radius_m=np.full(4, 0.009),
        foot_contact=np.ones((samples, 4), dtype=bool),
        planned_support=np.ones((samples, 4), dtype=bool),
        body_contact=none if body_contact is None else body_contact,
        leg_contact=none if leg_contact is None else leg_contact,
    )


def _verdict(record: RunRecord):
    return compute_metrics(
        record,
        planned_speed_mps=0.0,
        planned_body_height_m=0.14,
        period_s=0.1,
        cycles=1,
        stall_torque_nm=2.108,
        fall_tilt_rad=SimulationSettings().fall_tilt_rad,  # the default: 45°
    )


TILT_RAMP_DEG = 0.25 + 0.5 * np.arange(121)  # 0.5° a sample: 44.75° at sample 89, 45.25° at 90


@pytest.mark.parametrize(("axis", "name"), [(0, "roll"), (1, "pitch")])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_body_tilted_beyond_45_degrees_fell_even_standing_high(axis, name, sign):
    """Only the tilt says so: the body stays at its full height, no body geom touches."""
    for tilt_deg in (50.0, 45.5):
        metrics = _verdict(_standing_record(_about(axis, np.radians(np.full(40, sign * tilt_deg)))))
        assert metrics.fell, (name, tilt_deg)
        assert metrics.fall_reason == f"{name} beyond 45°" and metrics.fell_at_s == 0.0
        assert metrics.min_body_height_m == pytest.approx(0.14)
    metrics = _verdict(_standing_record(_about(axis, np.radians(sign * TILT_RAMP_DEG))))
    assert metrics.fell and metrics.fall_reason == f"{name} beyond 45°"
    assert metrics.fell_at_s == pytest.approx(90 * 0.005)  # the first sample past 45°
    tilt_max = metrics.roll_max_rad if axis == 0 else metrics.pitch_max_rad
    assert np.degrees(tilt_max) == pytest.approx(60.25)


@pytest.mark.parametrize("axis", [0, 1])
def test_a_body_tilted_40_degrees_did_not_fall(axis):
    for tilt_deg in (40.0, -40.0, 44.9):
        metrics = _verdict(_standing_record(_about(axis, np.radians(np.full(40, tilt_deg)))))
        assert not metrics.fell, tilt_deg
        assert metrics.fell_at_s is None and metrics.fall_reason is None


def test_the_tilt_limit_is_the_settings_one_and_a_touching_body_falls_at_any_tilt():
    record = _standing_record(_about(0, np.radians(np.full(40, 40.0))))
    stricter = compute_metrics(
        record,
        planned_speed_mps=0.0,
        planned_body_height_m=0.14,
        period_s=0.1,
        cycles=1,
        stall_torque_nm=2.108,
        fall_tilt_rad=np.radians(30.0),
    )
    assert stricter.fell and stricter.fall_reason == "roll beyond 30°"
    touching = np.zeros(40, dtype=bool)
    touching[25:] = True
    level = _verdict(_standing_record(_about(0, np.zeros(40)), body_contact=touching))
    assert level.fell and level.fall_reason == "the body touched the ground"
    assert level.fell_at_s == pytest.approx(25 * 0.005)
