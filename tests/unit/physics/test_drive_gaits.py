"""The physics check on turning, sideways, backward and other gaits: the measured yaw rate and
lateral speed against the command, and the straight trot's metrics as they were."""

from __future__ import annotations

import numpy as np
import pytest

from app.physics.metrics import body_travel_m, roll_pitch_yaw
from app.physics.run import simulate
from app.physics.settings import SimulationSettings
from app.planning.gait import GaitParams, plan

SETTINGS = SimulationSettings(cycles=4)


def run(**command):
    return simulate(plan(GaitParams(**command)), SETTINGS).metrics


@pytest.fixture(scope="module")
def straight():
    """The paper's straight trot: the same-run baseline of the turning figures."""
    return simulate(plan(GaitParams()), SETTINGS)


@pytest.mark.parametrize(
    "command",
    [
        {"yaw_rate_rad_s": 0.5, "stride_m": 0.0},  # the trot turning on the spot
        {"yaw_rate_rad_s": 0.5, "stride_m": 0.06, "period_s": 0.6},  # a brisk trot round an arc
        {"yaw_rate_rad_s": -0.5, "stride_m": 0.06, "period_s": 0.6},
    ],
)
def test_the_trot_turns_at_the_commanded_yaw_rate_within_20_percent(command, straight):
    m = run(**command)
    assert not m.fell
    assert m.planned_yaw_rate_rad_s == command["yaw_rate_rad_s"]
    assert m.yaw_rate_rad_s == pytest.approx(m.yaw_change_rad / m.duration_s)
    assert abs(m.yaw_rate_rad_s / m.planned_yaw_rate_rad_s - 1.0) < 0.2
    # The straight trot of the same run hardly turns.
    assert abs(straight.metrics.yaw_rate_rad_s) < 0.2 * abs(m.yaw_rate_rad_s)


def test_sideways_walks_sideways():
    m = run(stride_m=0.0, lateral_stride_m=0.05)
    assert not m.fell
    assert m.planned_lateral_speed_mps == pytest.approx(0.05)
    assert m.lateral_speed_mps > 0.35 * m.planned_lateral_speed_mps
    assert abs(m.mean_forward_speed_mps) < 0.3 * m.lateral_speed_mps
    # Drift is measured from the planned path: what is left after the planned travel.
    assert m.lateral_drift_m == pytest.approx(
        (m.lateral_speed_mps - m.planned_lateral_speed_mps) * m.duration_s
    )
    left = run(stride_m=0.0, lateral_stride_m=-0.05)
    assert left.lateral_speed_mps < 0.35 * left.planned_lateral_speed_mps


def test_backward_walks_backward(straight):
    m = run(stride_m=-0.1)
    assert not m.fell
    assert m.mean_forward_speed_mps < 0.5 * m.planned_speed_mps  # both negative
    assert m.speed_ratio is not None and m.speed_ratio > 0.5


@pytest.mark.parametrize(
    "command",
    [
        {"gait": "walk", "period_s": 2.0},
        {"gait": "walk", "period_s": 2.0, "yaw_rate_rad_s": 0.15},
        {"gait": "pace"},
        {"gait": "bound"},
    ],
)
def test_other_gaits_run_and_report_the_command(command):
    m = run(**command)
    assert m.planned_yaw_rate_rad_s == command.get("yaw_rate_rad_s", 0.0)
    assert m.planned_lateral_speed_mps == 0.0
    assert np.isfinite([m.yaw_rate_rad_s, m.lateral_speed_mps, m.mean_forward_speed_mps]).all()
    if command["gait"] == "walk":  # the crawl on three feet stays up and walks forward
        assert not m.fell
        assert m.mean_forward_speed_mps > 0.5 * m.planned_speed_mps


def test_the_straight_trot_keeps_its_world_frame_metrics(straight):
    m, record = straight.metrics, straight.record
    x, y = record.body_pos_m[:, 0], record.body_pos_m[:, 1]
    yaw = np.unwrap(roll_pitch_yaw(record.body_quat_wxyz)[:, 2])
    assert m.lateral_drift_m == float(y[-1] - y[0])
    assert m.distance_m == float(x[-1] - x[0])
    assert m.yaw_change_rad == float(yaw[-1] - yaw[0])
    assert m.planned_yaw_rate_rad_s == 0.0 and m.planned_lateral_speed_mps == 0.0
    assert m.lateral_speed_mps == pytest.approx(m.lateral_drift_m / m.duration_s)
    assert straight.to_dict()["metrics"]["yaw_rate_rad_s"] == m.yaw_rate_rad_s


def test_travel_on_a_turn_is_measured_in_the_body_heading():
    """A body going round a circle of radius 0.3 m, facing along it, travels forward only."""
    t = np.linspace(0.0, 4.0, 4001)
    yaw = 0.5 * t
    radius = 0.3
    pos = np.stack((radius * np.sin(yaw), radius * (1 - np.cos(yaw)), np.full_like(t, 0.14)), -1)
    travel = body_travel_m(t, pos, yaw, turning=True)
    assert travel[-1, 0] == pytest.approx(radius * yaw[-1], rel=1e-6)
    assert abs(travel[-1, 1]) < 1e-6
    # Crabbing sideways round the same circle reads as lateral travel.
    crab = body_travel_m(t, pos, yaw - np.pi / 2, turning=True)
    assert crab[-1, 1] == pytest.approx(radius * yaw[-1], rel=1e-6)
    # Without a turn the world axes are the body's.
    np.testing.assert_array_equal(body_travel_m(t, pos, yaw, turning=False), pos[:, :2])
