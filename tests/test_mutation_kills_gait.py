"""The problem finder's messages, found unchecked by a mutation run (tests/mutation): what each
kind of problem says, which limit a joint passed, the speeds with two decimals, the support gap
in seconds for a period other than 1 s, and a gap after the last keyframe reported at frame 0."""

from __future__ import annotations

import re

import numpy as np
import pytest

from app.model.robot import JOINTS, LEGS, default_robot
from app.planning.gait import GaitParams, plan


@pytest.fixture(scope="module")
def robot():
    return default_robot()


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
