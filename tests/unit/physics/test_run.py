"""Running planned gaits in MuJoCo: standing, stepping in place, the paper's trot, determinism."""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import threading

import numpy as np
import pytest

from app.model.robot import default_robot
from app.physics import (
    InfeasiblePlanError,
    PhysicsProcessError,
    SimulationSettings,
    commanded_angles,
    simulate,
    start_simulation,
)
from app.planning.gait import GaitParams, plan


def _finite(value) -> bool:
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(_finite(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return True


@pytest.fixture(scope="module")
def paper_run():
    return simulate(plan(GaitParams()), SimulationSettings(cycles=3))


def test_standing_in_the_stance_pose_for_2_s_stays_upright_at_its_height():
    standing = plan(GaitParams(stride_m=0.0, swing_height_m=0.0))
    result = simulate(standing, SimulationSettings(cycles=2))  # 2 cycles of 1 s
    assert result.times_s[-1] == pytest.approx(2.0)
    heights = result.body_pos_m[:, 2]
    assert np.abs(heights - standing.params.body_height_m).max() < 0.005
    assert not result.metrics.fell
    assert result.metrics.roll_max_rad < math.radians(1.0)
    assert result.metrics.pitch_max_rad < math.radians(1.0)
    assert np.all(result.record.foot_contact)
    assert result.metrics.foot_slip_max_m < 0.001


def test_a_zero_stride_trot_stays_within_2_cm_of_where_it_started():
    # 10 mm swing: at the paper's 30 mm the body tips about each support diagonal onto the
    # lifted feet (roll ~10°) and wanders a few cm; see the test below.
    stepping = plan(GaitParams(stride_m=0.0, swing_height_m=0.01))
    result = simulate(stepping, SimulationSettings(cycles=4))
    assert not result.metrics.fell
    assert np.hypot(result.body_pos_m[:, 0], result.body_pos_m[:, 1]).max() < 0.02
    assert not np.all(result.record.foot_contact)  # it really lifts its feet


def test_a_higher_swing_rocks_the_body_more():
    def roll_max(swing_height_m: float) -> float:
        gait = plan(GaitParams(stride_m=0.0, swing_height_m=swing_height_m))
        return simulate(gait, SimulationSettings(cycles=2)).metrics.roll_max_rad

    assert roll_max(0.03) > 1.5 * roll_max(0.01)


def test_the_papers_gait_moves_forward_with_finite_metrics(paper_run):
    metrics = paper_run.metrics
    assert metrics.planned_speed_mps == pytest.approx(0.1)
    assert 0.01 < metrics.mean_forward_speed_mps < metrics.planned_speed_mps * 1.2
    assert not metrics.fell
    assert metrics.steps == 4 * 3  # one support phase per foot per cycle
    assert metrics.touchdowns >= metrics.steps
    assert 0.0 < metrics.foot_slip_mean_m <= metrics.foot_slip_max_m < 0.1
    assert 0.0 <= metrics.swing_touch_share < 1.0
    assert _finite(metrics.to_dict())
    assert metrics.peak_torque_max_nm > 0.0
    assert np.isfinite(paper_run.record.joint_torque_nm).all()


def test_two_runs_give_identical_numbers(paper_run):
    again = simulate(plan(GaitParams()), SimulationSettings(cycles=3))
    assert again.metrics == paper_run.metrics
    assert np.array_equal(again.body_pos_m, paper_run.body_pos_m)
    assert np.array_equal(again.joint_angles_rad, paper_run.joint_angles_rad)


def test_step_playback_differs_from_linear(paper_run):
    stepped = simulate(plan(GaitParams()), SimulationSettings(cycles=3, interpolation="step"))
    assert stepped.metrics != paper_run.metrics
    # A jump to each keyframe drives the servos harder than a straight-line move.
    assert stepped.metrics.saturated_share > paper_run.metrics.saturated_share


def test_the_joints_follow_the_commanded_angles(paper_run):
    error = paper_run.record.joint_angles_rad - paper_run.record.commanded_rad
    assert np.sqrt(np.mean(error**2)) < math.radians(5.0)


def test_the_record_is_in_the_gaits_world_frame(paper_run):
    assert np.allclose(paper_run.body_pos_m[0, :2], 0.0)
    assert paper_run.body_rpy_rad[0, 2] == pytest.approx(0.0, abs=1e-12)
    # Feet start near the plan's first keyframe, relative to the body.
    first = plan(GaitParams())
    feet_body = paper_run.record.feet_m[0] - paper_run.body_pos_m[0]
    assert np.abs(feet_body[:, :2] - first.feet_body_m[0, :, :2]).max() < 0.01


def test_linear_playback_passes_each_keyframe_on_time_and_moves_straight():
    gait = plan(GaitParams())
    dt = gait.keyframe_interval_s
    k = np.arange(gait.frames)
    np.testing.assert_allclose(
        commanded_angles(gait, k * dt, "linear"), gait.joint_angles_rad, atol=1e-12
    )
    halfway = commanded_angles(gait, (k + 0.5) * dt, "linear")
    following = np.roll(gait.joint_angles_rad, -1, axis=0)
    np.testing.assert_allclose(halfway, (gait.joint_angles_rad + following) / 2, atol=1e-12)
    # The next cycle starts over: keyframe N is keyframe 0.
    np.testing.assert_allclose(
        commanded_angles(gait, np.array([gait.params.period_s]), "linear")[0],
        gait.joint_angles_rad[0],
        atol=1e-12,
    )


def test_step_playback_holds_each_keyframe_until_the_next():
    gait = plan(GaitParams())
    dt = gait.keyframe_interval_s
    k = np.arange(gait.frames)
    for offset in (0.0, 0.3, 0.99):
        np.testing.assert_array_equal(
            commanded_angles(gait, (k + offset) * dt, "step"), gait.joint_angles_rad
        )


def test_a_servo_too_weak_to_stand_is_reported_as_a_fall():
    robot = default_robot()
    weak = dataclasses.replace(robot, servo=dataclasses.replace(robot.servo, stall_torque_nm=0.05))
    result = simulate(plan(GaitParams(), weak), SimulationSettings(cycles=1, settle_s=0.5))
    assert result.metrics.fell
    assert result.metrics.fall_reason == "the body touched the ground"
    assert result.metrics.saturated_share > 0.5


def test_an_infeasible_plan_is_refused():
    with pytest.raises(InfeasiblePlanError, match="infeasible gait: frame"):
        simulate(plan(GaitParams(period_s=0.3)), SimulationSettings(cycles=1))


def test_background_run_reports_progress_and_its_result():
    fractions: list[float] = []
    done = threading.Event()
    gait = plan(GaitParams())
    job = start_simulation(
        gait,
        SimulationSettings(cycles=1),
        on_progress=fractions.append,
        on_done=lambda j: done.set(),
    )
    assert done.wait(60)
    assert job.done and job.error is None and not job.cancelled
    assert job.result is not None and job.result.is_for(gait)
    assert fractions[0] == 0.0 and fractions[-1] == 1.0
    assert fractions == sorted(fractions)
    assert not job.result.is_for(plan(GaitParams(stride_m=0.05)))


def test_background_run_can_be_cancelled():
    started = threading.Event()
    job = start_simulation(
        plan(GaitParams()),
        SimulationSettings(cycles=50),
        on_progress=lambda fraction: started.set(),
    )
    assert started.wait(30)
    job.cancel()
    assert job.wait(30)
    assert job.cancelled and job.result is None and job.error is None


def test_background_run_happens_in_another_process_which_then_exits():
    job = start_simulation(plan(GaitParams()), SimulationSettings(cycles=1))
    assert job.pid is not None and job.pid != os.getpid()
    assert job.wait(60) and job.result is not None
    with pytest.raises(ProcessLookupError):
        os.kill(job.pid, 0)  # reaped: nothing is left running


def test_a_killed_physics_process_is_reported_not_hung():
    started, done = threading.Event(), threading.Event()
    job = start_simulation(
        plan(GaitParams()),
        SimulationSettings(cycles=200),
        on_progress=lambda fraction: started.set(),
        on_done=lambda j: done.set(),
    )
    assert started.wait(30)
    job.kill()
    assert done.wait(30)
    assert isinstance(job.error, PhysicsProcessError) and "exit code -9" in str(job.error)
    assert job.result is None and not job.cancelled


def test_a_job_whose_process_cannot_start_says_why():
    done = threading.Event()
    unpicklable = dataclasses.replace(plan(GaitParams()), problems=(lambda: None,))
    job = start_simulation(unpicklable, on_done=lambda j: done.set())
    assert done.wait(30) and job.wait(5)
    assert isinstance(job.error, PhysicsProcessError)
    assert "could not start the physics process" in str(job.error)


def test_background_run_hands_back_errors():
    job = start_simulation(plan(GaitParams(period_s=0.3)), SimulationSettings(cycles=1))
    assert job.wait(30)
    assert isinstance(job.error, InfeasiblePlanError)


def test_chart_series_and_pose_lookup(paper_run):
    chart = paper_run.chart_series(max_points=100)
    assert set(chart) == {"t_s", "roll_deg", "pitch_deg", "forward_speed_mps", "planned_speed_mps"}
    assert len(chart["t_s"]) <= 100 and len(chart["t_s"]) == len(chart["roll_deg"])
    position, quaternion, angles = paper_run.pose_at(1.0)
    k = round(1.0 / paper_run.settings.sample_interval_s)
    np.testing.assert_array_equal(position, paper_run.body_pos_m[k])
    assert np.linalg.norm(quaternion) == pytest.approx(1.0)
    assert angles.shape == (4, 3)
    # Over a whole cycle the averaged speed matches the distance covered in that cycle.
    speed = paper_run.forward_speed_mps
    assert speed[-1] == pytest.approx(paper_run.metrics.cycle_speeds_mps[-1], rel=1e-6)


def test_record_csv_has_a_row_per_sample(paper_run):
    lines = paper_run.to_csv().splitlines()
    assert len(lines) == paper_run.times_s.size + 1
    header = lines[0].split(",")
    assert header == paper_run.csv_columns()
    assert all(len(line.split(",")) == len(header) for line in lines[1:])


def test_the_geometric_foot_contact_matches_mujocos_contact_list():
    """simulate() reads foot contact from the sphere's height; check it against MuJoCo's list."""
    import mujoco

    from app.physics import build_model
    from app.physics.run import _initial_pose

    gait = plan(GaitParams())
    quadruped = build_model(gait.robot)
    model, data = quadruped.model, mujoco.MjData(quadruped.model)
    _initial_pose(quadruped, data, gait.joint_angles_rad[0].reshape(12))
    commands = commanded_angles(gait, np.arange(0.0, 2.0, 0.02), "step").reshape(-1, 12)
    seen_lift_off = False
    for command in commands[:, np.argsort(quadruped.actuator_index)]:
        data.ctrl[:] = command
        for _ in range(20):
            mujoco.mj_step(model, data)
            mujoco.mj_step1(model, data)
            pairs = data.contact.geom[: data.ncon]
            listed = np.isin(quadruped.foot_geoms, pairs[(pairs == quadruped.ground_geom).any(1)])
            heights = data.geom_xpos[quadruped.foot_geoms, 2] - quadruped.foot_radius_m
            np.testing.assert_array_equal(heights < 0.0, listed)
            assert data.ncon == listed.sum()  # and nothing else touches
            seen_lift_off |= not listed.all()
    assert seen_lift_off


def _unstable_run():
    """A plan and settings whose integration blows up: a stiff, undamped servo at 5 ms."""
    robot = default_robot()
    servo = dataclasses.replace(
        robot.servo, full_torque_error_deg=1e-4, armature_kg_m2=0.0, damping_nm_s_per_rad=0.0
    )
    brittle = dataclasses.replace(robot, servo=servo)
    settings = SimulationSettings(cycles=1, timestep_s=0.005, sample_interval_s=0.005)
    return plan(GaitParams(), brittle), settings


UNSTABLE_WARNING = "MuJoCo: Nan, Inf or huge value in QACC"


def test_an_unstable_integration_is_an_error_not_numbers(tmp_path, monkeypatch, caplog):
    from app.physics import PhysicsUnstableError

    # MuJoCo's own warning handler would append to MUJOCO_LOG.TXT in the working folder.
    monkeypatch.chdir(tmp_path)
    with (
        caplog.at_level(logging.WARNING, logger="app.physics.mujoco"),
        pytest.raises(PhysicsUnstableError, match="became unstable near t = "),
    ):
        simulate(*_unstable_run())
    assert list(tmp_path.iterdir()) == []
    warnings = [r for r in caplog.records if r.name == "app.physics.mujoco"]
    assert warnings and warnings[0].levelno == logging.WARNING
    assert warnings[0].getMessage().startswith(UNSTABLE_WARNING), warnings[0].getMessage()


def test_the_physics_process_hands_its_mujoco_warnings_to_the_parent_log(caplog):
    from app.physics import PhysicsUnstableError

    before = set(os.listdir())
    with caplog.at_level(logging.WARNING, logger="app.physics.mujoco"):
        job = start_simulation(*_unstable_run())
        assert job.wait(120)
    assert isinstance(job.error, PhysicsUnstableError)
    assert len(job.warnings) == 1 and job.warnings[0].startswith(UNSTABLE_WARNING)
    assert [r.getMessage() for r in caplog.records if r.name == "app.physics.mujoco"] == (
        job.warnings
    )
    assert "MUJOCO_LOG.TXT" not in set(os.listdir()) - before
