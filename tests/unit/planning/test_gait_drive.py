"""The planner driven by a body velocity command (arcs, sideways, backward) and the gait library:
straight ahead is bit for bit the old planner, stance feet never move in the world, swings land
where the next stance starts, the stance sweep is centred on the hip, and every library gait
plans (the walk with three feet down at every keyframe)."""

from __future__ import annotations

import csv
import io
import itertools
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from app.model.kinematics import inverse_kinematics
from app.model.robot import LEGS, Robot, default_robot
from app.planning.gait import GaitParams, foot_and_body_world, plan, pose_at, swing_position
from app.planning.gait_library import GAIT_NAMES, GAITS


@pytest.fixture(scope="module")
def robot() -> Robot:
    return default_robot()


def old_foot_and_body_world(
    params: GaitParams, robot: Robot, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The straight-trot planner as it was before the velocity command (verbatim)."""
    a, period, beta = params.stride_m, params.period_s, params.duty
    hip = robot.hip_positions_m
    phases = np.asarray(params.phase_offsets)
    body = np.zeros((t.size, 3))
    body[:, 0] = params.body_speed_mps * t
    body[:, 2] = params.body_height_m
    u = t[:, None] / period + phases
    cycle = np.floor(u)
    phase = u - cycle
    contact = phase < beta
    touchdown_x = a * (cycle - phases) + hip[:, 0] + 0.5 * a * beta
    swing_s = np.where(contact, 0.0, (phase - beta) / (1.0 - beta))
    swing = swing_position(swing_s, a, params.swing_height_m)
    feet = np.empty((t.size, 4, 3))
    feet[..., 0] = touchdown_x + swing[..., 0]
    feet[..., 1] = hip[:, 1]
    feet[..., 2] = swing[..., 1]
    return body, feet, contact


STRAIGHT_CASES = [
    {},
    {"stride_m": 0.06, "duty": 0.6, "keyframes": 37},
    {"stride_m": 0.13, "period_s": 0.7, "swing_height_m": 0.045, "body_height_m": 0.12},
    {"phase_offsets": (0.1, 0.3, 0.55, 0.9), "duty": 0.7, "keyframes": 200},
    {"stride_m": 0.0, "keyframes": 8},
]


@pytest.mark.parametrize("changes", STRAIGHT_CASES)
def test_straight_trot_is_bit_for_bit_the_old_planner(changes, robot):
    params = GaitParams(**changes)
    result = plan(params, robot)
    body, feet, contact = old_foot_and_body_world(params, robot, result.times_s)
    feet_body = feet - body[:, None, :]
    angles = inverse_kinematics(feet_body, robot, np.asarray(params.knee_sign, float)).angles_rad
    speed = np.abs(np.roll(angles, -1, axis=0) - angles) / params.keyframe_interval_s
    times = np.arange(params.keyframes) * params.keyframe_interval_s
    for name, mine, old in [
        ("times_s", result.times_s, times),
        ("body_world_m", result.body_world_m, body),
        ("feet_world_m", result.feet_world_m, feet),
        ("feet_body_m", result.feet_body_m, feet_body),
        ("contact", result.contact, contact),
        ("joint_angles_rad", result.joint_angles_rad, angles),
        ("joint_speed_rad_s", result.joint_speed_rad_s, speed),
    ]:
        assert mine.dtype == old.dtype, name
        np.testing.assert_array_equal(mine, old, err_msg=name)
    assert np.all(result.body_yaw_rad == 0.0)


def test_the_arc_tends_to_the_straight_line(robot):
    """The arc branch (any yaw rate) and the straight branch agree as the yaw rate goes to 0."""
    straight = GaitParams(stride_m=0.08, lateral_stride_m=0.03, keyframes=50)
    arc = straight.model_copy(update={"yaw_rate_rad_s": 1e-9})
    a, b = plan(straight, robot), plan(arc, robot)
    np.testing.assert_allclose(b.feet_world_m, a.feet_world_m, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.body_world_m, a.body_world_m, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.joint_angles_rad, a.joint_angles_rad, rtol=0, atol=1e-8)


# --- the body velocity command -------------------------------------------------------------------

commands = st.fixed_dictionaries(
    {
        "stride_m": st.floats(-0.15, 0.15),
        "lateral_stride_m": st.floats(-0.08, 0.08),
        "yaw_rate_rad_s": st.floats(-1.5, 1.5),
        "period_s": st.floats(0.4, 3.0),
        "duty": st.floats(0.3, 0.9),
        "gait": st.sampled_from(["trot", "walk", "pace", "bound", "pronk"]),
    }
).map(lambda c: {**c, "duty": max(c["duty"], GAITS[c["gait"]].min_duty)})


def fine_pose(params: GaitParams, robot: Robot, cycles: float = 2.5, samples: int = 3001):
    return pose_at(params, robot, np.linspace(0.0, cycles * params.period_s, samples))


def stance_runs(contact: np.ndarray) -> list[np.ndarray]:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], contact.astype(int), [0]])))
    return [np.arange(a, b) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def assert_stance_fixed(params: GaitParams, robot: Robot) -> int:
    pose = fine_pose(params, robot)
    runs = 0
    for leg in range(4):
        for run in stance_runs(pose.contact[:, leg]):
            feet = pose.feet_world_m[run, leg]
            assert np.abs(feet - feet[0]).max() <= 1e-9, (LEGS[leg], run[0])
            assert np.all(feet[:, 2] == 0.0)
            runs += 1
    return runs


@pytest.mark.parametrize(
    "command",
    [
        {"yaw_rate_rad_s": 0.5},
        {"yaw_rate_rad_s": -0.8, "stride_m": 0.05},
        {"yaw_rate_rad_s": 1.0, "stride_m": 0.0},
        {"lateral_stride_m": 0.05, "stride_m": 0.0},
        {"lateral_stride_m": -0.04, "stride_m": 0.06},
        {"lateral_stride_m": 0.03, "yaw_rate_rad_s": 0.4},
        {"stride_m": -0.1},
    ],
)
def test_stance_feet_stay_fixed_in_the_world(command, robot):
    params = GaitParams(**command)
    assert assert_stance_fixed(params, robot) >= 8


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(commands)
def test_property_stance_fixed_and_swing_lands_on_the_next_stance(command):
    robot = default_robot()
    params = GaitParams(**command)
    assert_stance_fixed(params, robot)

    # Each leg's touch-down times; just before one the swing foot is (to O(ε³)) on the point
    # the next support phase then holds.
    period, beta = params.period_s, params.duty
    offsets = np.asarray(params.phase_offsets)
    touch_down = (np.arange(1, 3)[:, None] - offsets) * period  # (2, 4)
    eps = 1e-6 * period
    for t_td in touch_down:
        before = foot_and_body_world(params, robot, t_td - eps)[1][:, None]
        after = foot_and_body_world(params, robot, t_td + eps)[1][:, None]
        for leg in range(4):
            np.testing.assert_allclose(
                before[leg, 0, leg], after[leg, 0, leg], rtol=0, atol=1e-9, err_msg=LEGS[leg]
            )
    # And lift-off leaves from where the stance was (the swing starts at rest).
    lift_off = (np.arange(1, 3)[:, None] - offsets + beta) * period
    for t_lo in lift_off:
        before = foot_and_body_world(params, robot, t_lo - eps)[1]
        after = foot_and_body_world(params, robot, t_lo + eps)[1]
        for leg in range(4):
            np.testing.assert_allclose(
                before[leg, leg], after[leg, leg], rtol=0, atol=1e-9, err_msg=LEGS[leg]
            )


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(commands)
def test_property_stance_is_centred_on_the_hip_and_periodic_in_the_body(command):
    robot = default_robot()
    params = GaitParams(**command)
    period, beta = params.period_s, params.duty
    mid = (1.0 - np.asarray(params.phase_offsets) + 0.5 * beta) * period  # (4,)
    pose = pose_at(params, robot, mid)
    for leg in range(4):
        body = pose.body_world_m[leg]
        yaw = pose.body_yaw_rad[leg]
        relative = pose.feet_world_m[leg, leg, :2] - body[:2]
        c, s = np.cos(yaw), np.sin(yaw)
        in_body = np.array([c * relative[0] + s * relative[1], -s * relative[0] + c * relative[1]])
        np.testing.assert_allclose(in_body, robot.hip_positions_m[leg, :2], atol=1e-12)
    # The feet repeat in the body frame every cycle, so keyframe N wraps to keyframe 0.
    times = np.linspace(0.0, period, 17)
    one = plan(params, robot)
    a = pose_at(params, robot, times)
    b = pose_at(params, robot, times + period)
    np.testing.assert_allclose(a.joint_angles_rad, b.joint_angles_rad, atol=1e-8)
    np.testing.assert_allclose(one.body_yaw_rad, params.yaw_rate_rad_s * one.times_s)


def test_swing_follows_the_cycloid_along_the_ground_line(robot):
    params = GaitParams(stride_m=0.08, lateral_stride_m=0.04, yaw_rate_rad_s=0.6)
    times = np.linspace(0.0, 2.0 * params.period_s, 801)
    pose = pose_at(params, robot, times)
    leg = 0  # LF: support for t < βT, swing to T, support again
    swing = np.flatnonzero(~pose.contact[:, leg])
    first = swing[: int(np.argmax(np.diff(swing) > 1)) + 1]
    start = pose.feet_world_m[first[0] - 1, leg]  # the stance point it lifts off from
    end = pose.feet_world_m[first[-1] + 1, leg]  # the stance point it lands on
    assert np.hypot(*(end - start)[:2]) > 0.05
    path = pose.feet_world_m[first, leg, :2] - start[:2]
    line = (end - start)[:2]
    # On the straight ground line between the two stance points ...
    cross = path[:, 0] * line[1] - path[:, 1] * line[0]
    assert np.abs(cross).max() < 1e-12
    # ... at equation (8)'s progress, and lifted by its vertical profile.
    s = (times[first] / params.period_s + params.phase_offsets[leg]) % 1.0
    s = (s - params.duty) / (1.0 - params.duty)
    expected = swing_position(s, 1.0, params.swing_height_m)
    np.testing.assert_allclose(path @ line / (line @ line), expected[:, 0], atol=1e-12)
    np.testing.assert_allclose(pose.feet_world_m[first, leg, 2], expected[:, 1], atol=1e-15)


@pytest.mark.parametrize(
    "command",
    [
        {"yaw_rate_rad_s": 0.5},
        {"yaw_rate_rad_s": -0.5},
        {"yaw_rate_rad_s": 1.0, "stride_m": 0.0},
        {"lateral_stride_m": 0.05, "stride_m": 0.0},
        {"lateral_stride_m": -0.05, "stride_m": 0.0},
        {"lateral_stride_m": 0.04, "yaw_rate_rad_s": 0.3, "stride_m": 0.08},
        {"stride_m": -0.1},
        {"stride_m": -0.08, "yaw_rate_rad_s": -0.4},
    ],
)
def test_sensible_commands_are_feasible(command, robot):
    result = plan(GaitParams(**command), robot)
    assert result.feasible, result.problems[:3]


def test_a_turn_turns_and_backward_walks_backward(robot):
    turn = plan(GaitParams(yaw_rate_rad_s=0.5, keyframes=40), robot)
    heading = turn.body_yaw_rad
    assert heading[-1] == pytest.approx(0.5 * 39 / 40)
    # The body moves along its heading: velocity direction = heading (no sideways command).
    velocity = np.diff(turn.body_world_m[:, :2], axis=0)
    direction = np.arctan2(velocity[:, 1], velocity[:, 0])
    np.testing.assert_allclose(direction, 0.5 * (heading[1:] + heading[:-1]), atol=1e-9)

    back = plan(GaitParams(stride_m=-0.1), robot)
    forward = plan(GaitParams(stride_m=0.1), robot)
    assert back.body_speed_mps == -0.1
    assert np.all(np.diff(back.body_world_m[:, 0]) < 0)
    # Backward is the forward trot played in reverse: in the body frame, backward at t is
    # forward at β·T - t (the support sweep and the cycloid both run the other way).
    k = np.arange(forward.frames)
    reverse = (round(0.5 * forward.frames) - k) % forward.frames
    np.testing.assert_allclose(back.feet_body_m, forward.feet_body_m[reverse], atol=1e-12)
    np.testing.assert_allclose(back.joint_angles_rad, forward.joint_angles_rad[reverse], atol=1e-9)


def test_sideways_moves_the_feet_sideways_only(robot):
    result = plan(GaitParams(stride_m=0.0, lateral_stride_m=0.05, keyframes=40), robot)
    hip = robot.hip_positions_m
    np.testing.assert_allclose(result.feet_body_m[..., 0], np.broadcast_to(hip[:, 0], (40, 4)))
    sweep = result.feet_body_m[..., 1] - hip[:, 1]
    stance = sweep[result.contact]
    # The support sweep runs from b·β/2 left of the hip at touch-down to b·β/2 right of it.
    assert stance.max() == pytest.approx(0.05 * 0.5 / 2, abs=1e-12)
    assert stance.min() == pytest.approx(-0.05 * 0.5 / 2 + 0.05 / 40, abs=1e-12)
    assert result.body_world_m[-1, 1] == pytest.approx(0.05 * 39 / 40)


# --- the gait library ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", [n for n in GAIT_NAMES if n != "custom"])
def test_each_library_gait_plans(name, robot):
    pattern = GAITS[name]
    params = GaitParams(gait=name, period_s=2.0 if name == "walk" else 1.0)
    assert params.phase_offsets == pattern.phase_offsets
    assert params.duty == pattern.default_duty
    result = plan(params, robot)
    if name == "pronk":  # all feet leave together: a flight the constant-height body cannot make
        assert {p.kind for p in result.problems} == {"no_support"}
    else:
        assert result.feasible, result.problems[:3]
    # Turning 0.3 rad per cycle.
    turn = params.model_copy(update={"yaw_rate_rad_s": 0.3 / params.period_s})
    assert {p.kind for p in plan(turn, robot).problems} <= {"no_support"}
    assert_stance_fixed(turn, robot)


@settings(max_examples=60, deadline=None)
@given(
    duty=st.floats(0.75, 0.99),
    keyframes=st.integers(2, 400),
    period_s=st.floats(0.5, 5.0),
    yaw=st.floats(-1.0, 1.0),
)
def test_the_walk_keeps_three_feet_down_at_every_keyframe(duty, keyframes, period_s, yaw):
    params = GaitParams(
        gait="walk", duty=duty, keyframes=keyframes, period_s=period_s, yaw_rate_rad_s=yaw
    )
    result = plan(params, default_robot())
    assert np.all(result.contact.sum(axis=1) >= 3)
    assert not any(p.kind == "no_support" for p in result.problems)


def test_the_walk_lifts_one_foot_at_a_time_in_crawl_order(robot):
    result = plan(GaitParams(gait="walk", keyframes=400, period_s=2.0), robot)
    lifted = np.flatnonzero(result.contact.sum(axis=1) == 3)
    order = [LEGS[int(np.flatnonzero(~result.contact[k])[0])] for k in lifted]
    sequence = [order[0]] + [b for a, b in itertools.pairwise(order) if a != b]
    start = sequence.index("LH")
    assert (sequence[start:] + sequence[:start])[:4] == ["LH", "LF", "RH", "RF"]


def test_gait_and_offsets_agree_and_the_walk_refuses_a_low_duty():
    assert GaitParams().gait == "trot"
    assert GaitParams(phase_offsets=(0.0, 0.5, 0.5, 0.0)).gait == "pace"
    assert GaitParams(phase_offsets=(0.1, 0.3, 0.55, 0.9)).gait == "custom"
    assert GaitParams(gait="walk", duty=0.9).duty == 0.9
    with pytest.raises(ValidationError) as info:
        GaitParams(gait="walk", duty=0.5)
    assert info.value.errors()[0]["loc"] == ("duty",)
    assert "at least 0.75" in info.value.errors()[0]["msg"]
    with pytest.raises(ValidationError) as info:
        GaitParams(gait="bound", phase_offsets=(0.0, 0.5, 0.0, 0.5))
    assert info.value.errors()[0]["loc"] == ("phase_offsets",)
    with pytest.raises(ValidationError):
        GaitParams(gait="gallop")
    # A round trip through JSON keeps everything.
    for name in GAIT_NAMES:
        params = (
            GaitParams(gait=name, phase_offsets=(0.2, 0.4, 0.6, 0.8))
            if name == "custom"
            else GaitParams(gait=name)
        )
        assert GaitParams.model_validate_json(params.model_dump_json()) == params


def test_updating_the_gait_brings_its_offsets_and_duty():
    trot = GaitParams(duty=0.6, stride_m=0.07)
    walk = trot.updated(gait="walk")
    assert (walk.phase_offsets, walk.duty, walk.stride_m) == (
        GAITS["walk"].phase_offsets,
        0.8,
        0.07,
    )
    assert trot.updated(gait="walk", duty=0.85).duty == 0.85
    assert trot.updated(gait="trot") == trot  # same gait: the duty stays
    custom = walk.updated(phase_offsets=(0.0, 0.25, 0.5, 0.75))
    assert custom.gait == "custom" and custom.duty == 0.8
    assert custom.updated(gait="custom") == custom
    assert custom.updated(phase_offsets=GAITS["bound"].phase_offsets).gait == "bound"
    with pytest.raises(ValidationError):
        trot.updated(gait="walk", duty=0.5)


# --- output --------------------------------------------------------------------------------------


def test_plan_json_and_csv_carry_the_heading_and_the_world_feet(robot):
    params = GaitParams(yaw_rate_rad_s=0.5, lateral_stride_m=0.02, gait="pace", keyframes=12)
    result = plan(params, robot)
    data = json.loads(json.dumps(result.to_dict()))
    assert data["params"]["yaw_rate_rad_s"] == 0.5
    assert data["params"]["lateral_stride_m"] == 0.02
    assert data["params"]["gait"] == "pace"
    assert GaitParams.model_validate(data["params"]) == params
    for k, frame in enumerate(data["frames"]):
        assert frame["body_yaw_rad"] == result.body_yaw_rad[k]
        assert frame["feet_world_m"] == dict(
            zip(LEGS, result.feet_world_m[k].tolist(), strict=True)
        )
    rows = list(csv.DictReader(io.StringIO(result.to_csv())))
    for k, row in enumerate(rows):
        assert float(row["body_yaw_rad"]) == pytest.approx(result.body_yaw_rad[k], abs=1e-9)
        for i, leg in enumerate(LEGS):
            for j, axis in enumerate("xyz"):
                value = float(row[f"{leg}_foot_world_{axis}_m"])
                assert value == pytest.approx(result.feet_world_m[k, i, j], abs=1e-6)
