"""The online planner: the offline plan's geometry under a constant command, stand -> walk ->
stand, clipping, gait changes at the stand, and continuity under random command changes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from app.model.robot import default_robot
from app.planning.drive_planner import (
    DriveCommand,
    DriveFrame,
    DriveLimits,
    DriveRefusedError,
    OnlinePlanner,
)
from app.planning.gait import GaitParams, plan

ROBOT = default_robot()
PARAMS = GaitParams()  # the paper's: T = 1 s, 20 keyframes, β = 0.5


def run(planner: OnlinePlanner, command: DriveCommand, frames: int) -> list[DriveFrame]:
    return [planner.step(command) for _ in range(frames)]


def under_anchors(frame: DriveFrame) -> np.ndarray:
    """Each foot's horizontal distance from its stance anchor, in the body frame (m)."""
    return np.linalg.norm(frame.feet_body_m[:, :2] - ROBOT.stance_anchor_m[:, :2], axis=1)


@pytest.mark.parametrize(
    "command",
    [
        DriveCommand(forward_mps=0.1),
        DriveCommand(forward_mps=-0.06),
        DriveCommand(forward_mps=0.05, lateral_mps=0.03, yaw_rate_rad_s=0.4),
        DriveCommand(lateral_mps=-0.04),
        DriveCommand(yaw_rate_rad_s=-0.5, gait="pace"),
    ],
    ids=["paper", "backward", "arc", "sideways", "turn-pace"],
)
def test_a_constant_command_walks_the_offline_plan(command):
    """After the ramp and one step of every leg, every keyframe is plan()'s of that command."""
    planner = OnlinePlanner(ROBOT, PARAMS, gait=command.gait)
    frames = run(planner, command, 80)  # ramp under 0.3 s, then > 2 cycles
    reference = plan(
        PARAMS.updated(
            gait=command.gait,
            stride_m=command.forward_mps,
            lateral_stride_m=command.lateral_mps,
            yaw_rate_rad_s=command.yaw_rate_rad_s,
        ),
        ROBOT,
    )
    assert reference.feasible
    for frame in frames[-40:]:
        k = frame.phase_index % PARAMS.keyframes
        assert frame.clipped is None and not frame.standing
        assert frame.commanded == command
        np.testing.assert_allclose(frame.feet_body_m, reference.feet_body_m[k], atol=1e-9)
        np.testing.assert_allclose(frame.joint_angles_rad, reference.joint_angles_rad[k], atol=1e-9)
        assert (frame.contact == reference.contact[k]).all()
    # The body followed the commanded twist: the heading grew by the yaw rate each interval.
    step = frames[-1].body_pose.yaw_rad - frames[-2].body_pose.yaw_rad
    assert step == pytest.approx(command.yaw_rate_rad_s * PARAMS.keyframe_interval_s, abs=1e-12)


def test_it_starts_standing_walks_and_stops_to_a_stand_with_four_feet_down():
    planner = OnlinePlanner(ROBOT, PARAMS)
    standing = run(planner, DriveCommand(), 3)
    assert all(f.standing and f.contact.all() for f in standing)
    assert max(under_anchors(f).max() for f in standing) < 1e-12
    assert np.all(standing[0].feet_world_m[:, 2] == 0.0)

    walking = run(planner, DriveCommand(forward_mps=0.1), 40)
    assert not walking[0].standing
    assert walking[0].commanded.forward_mps == pytest.approx(0.5 * PARAMS.keyframe_interval_s)
    # 0.025, 0.05, 0.075 m/s, then 0.1 m/s for 37 keyframes of 50 ms.
    assert walking[-1].body_pose.x_m == pytest.approx(0.05 * (0.15 + 0.1 * 37))

    stopping = run(planner, DriveCommand(), 60)
    first_stand = next(i for i, f in enumerate(stopping) if f.standing)
    # The ramp down (0.1 m/s at 0.5 m/s² is 4 keyframes), then one step of every leg at most.
    assert first_stand <= 4 + PARAMS.keyframes + 1
    for frame in stopping[first_stand:]:
        assert frame.standing and frame.contact.all()
        assert np.all(frame.feet_world_m[:, 2] == 0.0)
        assert under_anchors(frame).max() <= DriveLimits().stand_tolerance_m
    parked = stopping[first_stand].body_pose
    assert stopping[-1].body_pose == parked  # it stays put


def test_a_command_beyond_reach_is_clipped_to_the_largest_feasible_fraction():
    planner = OnlinePlanner(ROBOT, PARAMS)
    frames = run(planner, DriveCommand(forward_mps=0.5), 60)
    last = frames[-1]
    assert last.clipped is not None and "clipped to" in last.clipped
    assert "frame" in last.clipped and ("joint" in last.clipped or "leg" in last.clipped)
    walked = last.commanded.forward_mps
    assert 0.1 < walked < 0.5
    assert plan(PARAMS.updated(stride_m=walked), ROBOT).feasible
    assert not plan(PARAMS.updated(stride_m=walked * 1.02), ROBOT).feasible


def test_a_gait_change_waits_for_the_stand_and_then_walks_the_new_gait():
    params = PARAMS.updated(period_s=2.0)  # the walk needs about 2 s with these servos
    planner = OnlinePlanner(ROBOT, params)
    run(planner, DriveCommand(forward_mps=0.05), 60)
    frames = run(planner, DriveCommand(forward_mps=0.05, gait="walk"), 200)
    switch = next(i for i, f in enumerate(frames) if f.gait == "walk")
    assert switch > 0
    assert all(f.pending_gait == "walk" for f in frames[: switch - 1])
    stand = frames[switch - 1]
    assert stand.standing and stand.contact.all() and stand.gait == "trot"
    walk = frames[switch:]
    assert all(f.gait == "walk" for f in walk)
    assert all(f.contact.sum() >= 3 for f in walk)  # the crawl keeps three feet down
    assert walk[-1].commanded.forward_mps == pytest.approx(0.05)


def test_a_gait_that_cannot_walk_with_these_settings_is_refused_and_the_old_one_walks_on():
    # T = 0.6 s: the walk's swing (20 % of it) needs the knees faster than the servo.
    planner = OnlinePlanner(ROBOT, PARAMS.updated(period_s=0.6))
    frames = run(planner, DriveCommand(forward_mps=0.05, gait="walk"), 30)
    assert all(f.gait == "trot" for f in frames)
    assert "walk gait cannot walk" in frames[-1].clipped
    assert "joint" in frames[-1].clipped
    assert frames[-1].commanded.forward_mps == pytest.approx(0.05)


def test_an_accept_check_clips_and_names_the_joint():
    """The session's calibration check: a keyframe it refuses is never produced."""
    limit = 1.25  # rad of shoulder travel: the trot in place needs 1.09, at 0.1 m/s 1.29

    def accept(angles: np.ndarray):
        shoulders = np.abs(angles[..., 1])
        if shoulders.max() > limit:
            leg = int(np.unravel_index(np.argmax(shoulders), shoulders.shape)[-1])
            return f"{('LF', 'RF', 'RH', 'LH')[leg]}_shoulder", "beyond the calibrated range"
        return None

    planner = OnlinePlanner(ROBOT, PARAMS, accept=accept)
    frames = run(planner, DriveCommand(forward_mps=0.1), 60)
    assert max(np.abs(f.joint_angles_rad[:, 1]).max() for f in frames) <= limit
    assert "_shoulder" in frames[-1].clipped and "calibrated" in frames[-1].clipped
    assert 0.03 < frames[-1].commanded.forward_mps < 0.1

    with pytest.raises(DriveRefusedError) as refused:
        OnlinePlanner(ROBOT, PARAMS, accept=lambda angles: ("RH_knee", "never"))
    assert refused.value.joint == "RH_knee" and "RH_knee" in str(refused.value)


def test_a_stand_out_of_reach_is_refused_naming_the_leg():
    with pytest.raises(DriveRefusedError) as refused:
        OnlinePlanner(ROBOT, PARAMS.updated(body_height_m=0.3))
    assert "out of reach" in str(refused.value) or "reach" in str(refused.value)


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"forward_mps": 0.6}, "forward_mps"),
        ({"lateral_mps": float("nan")}, "lateral_mps"),
        ({"yaw_rate_rad_s": -4}, "yaw_rate_rad_s"),
        ({"gait": "gallop"}, "gait"),
        ({"gait": "pronk"}, "gait"),
        ({"speed": 1}, "speed"),
    ],
)
def test_bad_commands_are_refused_naming_the_field(body, field):
    with pytest.raises(ValidationError) as refused:
        DriveCommand.model_validate(body)
    assert refused.value.errors()[0]["loc"] == (field,)


# --- random command changes ------------------------------------------------------------------

COMMANDS = st.builds(
    DriveCommand,
    forward_mps=st.floats(-0.5, 0.5),
    lateral_mps=st.floats(-0.3, 0.3),
    yaw_rate_rad_s=st.floats(-3.0, 3.0),
    gait=st.sampled_from(["trot", "pace", "bound"]),
) | st.just(DriveCommand())
# A swing re-aimed at a ramping command: its target moves by the change of velocity (at most
# 0.5 m/s² · 50 ms, and as much sideways) times the time to mid-stance (up to 0.75 s), per keyframe.
REAIM_M = 2 * 0.025 * 0.75
SCRIPTS = st.lists(st.tuples(COMMANDS, st.integers(1, 25)), min_size=1, max_size=8)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(script=SCRIPTS)
def test_random_command_changes_keep_the_feet_continuous_and_the_servos_in_speed(script):
    planner = OnlinePlanner(ROBOT, PARAMS)
    interval = PARAMS.keyframe_interval_s
    top = ROBOT.max_joint_speed_rad_s
    limits = DriveLimits().max_change(interval)
    previous = planner.step(DriveCommand())
    swing_step = 1.0 / (PARAMS.keyframes * (1.0 - PARAMS.duty))  # Δs of one keyframe
    swings: list[list[float]] = [[] for _ in range(4)]
    lift_off = previous.feet_world_m[:, :2].copy()
    for command, count in [*script, (DriveCommand(), 60)]:
        for _ in range(count):
            frame = planner.step(command)
            speed = np.abs(frame.joint_angles_rad - previous.joint_angles_rad) / interval
            assert speed.max() <= top + 1e-9
            # A foot on the ground in both keyframes did not move in the world (no slip).
            held = frame.contact & previous.contact
            assert (
                np.abs(frame.feet_world_m[held] - previous.feet_world_m[held]).max(initial=0.0)
                < 1e-12
            )
            # No foot jumps: in the air a foot moves along its cycloid, whose slope is at most 2,
            # so one interval moves it at most 2·Δs of its swing (plus what re-aiming adds).
            moved = np.linalg.norm(frame.feet_world_m[:, :2] - previous.feet_world_m[:, :2], axis=1)
            for leg in range(4):
                if not previous.contact[leg] or not frame.contact[leg]:
                    swings[leg].append(moved[leg])
                if frame.contact[leg] and swings[leg]:
                    span = np.linalg.norm(frame.feet_world_m[leg, :2] - lift_off[leg])
                    assert max(swings[leg]) <= 2.0 * swing_step * span + REAIM_M
                    swings[leg] = []
                if frame.contact[leg]:
                    lift_off[leg] = frame.feet_world_m[leg, :2]
            assert frame.contact.any()
            change = np.abs(frame.commanded.velocity - previous.commanded.velocity)
            if frame.clipped is None or "clipped to" in frame.clipped:
                assert np.all(change <= limits + 1e-12)
            previous = frame
    assert previous.standing and previous.contact.all()  # the final zero command stands
