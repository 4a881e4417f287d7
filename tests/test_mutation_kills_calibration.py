"""The servo map's edges that a mutation run (tests/mutation) found untested: pulses exactly at
the calibrated limits, the order of min, neutral and max, the interval check, read-only
columns, every error naming its source, the per-protocol fallback map and the limit check."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest

from app.model.robot import default_robot
from app.planning.gait import GaitParams, plan
from app.servo.calibration import (
    JOINT_NAMES,
    CalibrationError,
    PlanRefusedError,
    PulseFrames,
    default_lx16a_servo_map,
    default_servo_map,
    load_servo_map,
    robot_servo_map,
    save_servo_map,
    servo_map_from_dict,
    uncovered_limits,
    validate_plan,
    validate_pose,
)


def _joint(**fields: float) -> dict:
    joint = {
        "channel": 0,
        "direction": 1,
        "neutral_us": 1500.0,
        "us_per_rad": 400.0,
        "min_us": 500.0,
        "max_us": 2500.0,
    }
    return joint | fields


def _map_with_lf_hip(**fields: float) -> dict:
    data = json.loads(default_servo_map().to_json())
    data["joints"]["LF_hip"] = _joint(**fields)
    return data


def test_a_pulse_exactly_at_the_calibrated_min_or_max_is_allowed():
    servo_map = default_servo_map()
    at_limits = np.where(np.arange(12) % 2 == 0, servo_map.min_us, servo_map.max_us)
    frames = PulseFrames(np.stack([at_limits, servo_map.neutral_us]), 0.02, servo_map)
    assert np.array_equal(frames.pulses_us[0], at_limits)
    below = at_limits.copy()
    below[0] = np.nextafter(servo_map.min_us[0], 0)
    with pytest.raises(PlanRefusedError, match=r"joint LF_hip: pulse 500\.0 µs is below"):
        PulseFrames(below, 0.02, servo_map)
    above = at_limits.copy()
    above[1] = np.nextafter(servo_map.max_us[1], 5000)
    with pytest.raises(PlanRefusedError, match=r"joint LF_shoulder: pulse 2500\.0 µs is above"):
        PulseFrames(above, 0.02, servo_map)


def test_neutral_may_sit_on_either_limit_but_min_must_be_below_max():
    for neutral in (500.0, 2500.0):
        servo_map_from_dict(_map_with_lf_hip(neutral_us=neutral))
    with pytest.raises(CalibrationError, match=r"LF_hip: min_us 1500\.0 must be below max_us"):
        servo_map_from_dict(_map_with_lf_hip(min_us=1500.0, max_us=1500.0))
    with pytest.raises(CalibrationError, match=r"neutral_us 2600.0 must lie in \[min_us"):
        servo_map_from_dict(_map_with_lf_hip(neutral_us=2600.0))


def test_the_refusal_gives_the_angle_that_needed_the_pulse():
    servo_map = default_servo_map().with_joint("RF_knee", neutral_us=1400.0, direction=-1)
    pulses = servo_map.neutral_us.copy()
    pulses[5] = 2600.0  # RF_knee: (2600 - 1400) / -424.413 rad
    with pytest.raises(PlanRefusedError, match=r"RF_knee: pulse 2600.0 µs .*angle -2.827 rad"):
        PulseFrames(pulses, 0.02, servo_map)


def test_a_nan_pulse_says_so_and_the_count_of_the_others_is_exact():
    servo_map = default_servo_map()
    pulses = np.tile(servo_map.neutral_us, (3, 1))
    pulses[1, 4] = math.nan
    with pytest.raises(PlanRefusedError) as one:
        PulseFrames(pulses, 0.02, servo_map)
    assert str(one.value) == (
        "refused before sending: frame 1, joint RF_shoulder: the angle is not a number"
    )
    pulses[2, 0] = pulses[2, 7] = 9000.0
    with pytest.raises(PlanRefusedError) as three:
        PulseFrames(pulses, 0.02, servo_map)
    assert str(three.value).endswith(": the angle is not a number (and 2 more out-of-range pulses)")


@pytest.mark.parametrize("interval_s", [0.0, -0.02, math.inf, math.nan])
def test_an_interval_that_is_not_a_positive_number_is_refused(interval_s):
    servo_map = default_servo_map()
    with pytest.raises(PlanRefusedError, match=f"refused before sending: interval {interval_s} s"):
        PulseFrames(servo_map.neutral_us, interval_s, servo_map)


def test_the_map_columns_the_check_reads_cannot_be_changed():
    servo_map = default_servo_map()
    for column in (servo_map.min_us, servo_map.max_us, servo_map.neutral_us):
        assert column.dtype == np.float64
        with pytest.raises(ValueError, match="read-only"):
            column[0] = 0.0


def test_a_pose_of_the_wrong_shape_is_refused_naming_the_shape():
    with pytest.raises(PlanRefusedError, match=r"a pose is \(4, 3\) angles, not \(12,\)"):
        validate_pose(np.zeros(12), default_servo_map())


def test_every_error_names_its_source_and_counts_the_others(tmp_path):
    data = _map_with_lf_hip(min_us=-1.0, max_us=-2.0)
    with pytest.raises(CalibrationError) as two:
        servo_map_from_dict(data, "my map")
    assert str(two.value) == (
        "my map: joints.LF_hip.min_us: Input should be greater than 0 (and 1 more)"
    )
    with pytest.raises(CalibrationError) as default_source:
        servo_map_from_dict([1, 2])
    assert str(default_source.value).startswith("servo map: value: Input should be")
    with pytest.raises(CalibrationError, match=r"^servo map: joints.LF_hip: min_us 2600.0 must"):
        default_servo_map().with_joint("LF_hip", min_us=2600.0)
    path = tmp_path / "servo_map.json"
    path.write_text(json.dumps(_map_with_lf_hip(max_us=400.0)), encoding="utf-8")
    with pytest.raises(CalibrationError, match=f"^{path}: joints.LF_hip: min_us 500.0 must"):
        load_servo_map(path)


def test_an_unknown_joint_is_refused_listing_the_joints_expected():
    data = json.loads(default_servo_map().to_json())
    data["joints"]["LF_tail"] = _joint(channel=40)
    expected = re.escape(f"unknown joint LF_tail (expected {', '.join(JOINT_NAMES)})")
    with pytest.raises(CalibrationError, match=expected):
        servo_map_from_dict(data)


def test_the_saved_file_is_indented_and_keeps_its_units_readable(tmp_path):
    path = tmp_path / "servo_map.json"
    save_servo_map(default_lx16a_servo_map(), path)
    text = path.read_text(encoding="utf-8")
    assert '\n  "robot": "little_quadruped",\n' in text
    assert "240°" in text and "\\u00b0" not in text


def test_the_default_maps_carry_the_robots_name():
    robot = dataclasses.replace(default_robot(), name="other_dog")
    assert default_servo_map(robot).robot == "other_dog"
    assert default_lx16a_servo_map(robot).robot == "other_dog"
    assert default_servo_map().robot == default_lx16a_servo_map().robot == "little_quadruped"


def test_a_robot_folder_without_maps_falls_back_per_protocol(tmp_path):
    assert robot_servo_map(tmp_path, "lx16a") == default_lx16a_servo_map()
    assert robot_servo_map(tmp_path, "ssc32") == default_servo_map()
    assert robot_servo_map(tmp_path, "maestro") == default_servo_map()
    shifted = default_servo_map().with_joint("LH_knee", neutral_us=1510.0)
    save_servo_map(shifted, tmp_path / "servo_map.json")
    assert robot_servo_map(tmp_path) == shifted
    assert robot_servo_map(tmp_path, "lx16a") == default_lx16a_servo_map()


def test_uncovered_limits_names_each_joint_and_bound_beyond_the_map():
    robot = default_robot()
    servo_map = default_servo_map().with_joint("RH_knee", min_us=1000.0, max_us=2000.0)
    lower_pulse = servo_map.angles_to_pulses(robot.joint_lower_rad)[8]
    upper_pulse = servo_map.angles_to_pulses(robot.joint_upper_rad)[8]
    lower_rad, upper_rad = robot.joint_lower_rad[2, 2], robot.joint_upper_rad[2, 2]
    assert uncovered_limits(servo_map, robot) == [
        f"RH_knee lower limit {lower_rad:.3f} rad needs {lower_pulse:.1f} µs",
        f"RH_knee upper limit {upper_rad:.3f} rad needs {upper_pulse:.1f} µs",
    ]
    exact = default_servo_map().with_joint("RH_knee", min_us=lower_pulse, max_us=upper_pulse)
    assert uncovered_limits(exact, robot) == []


def test_missing_fields_are_listed_for_their_joint_and_the_rest_counted():
    data = json.loads(default_servo_map().to_json())
    del data["joints"]["LF_knee"]["neutral_us"], data["joints"]["LF_knee"]["us_per_rad"]
    data["joints"]["LF_knee"]["max_us"] = -1.0  # another error on the same joint
    del data["joints"]["RF_hip"]["min_us"]  # and one on another joint
    with pytest.raises(CalibrationError) as info:
        servo_map_from_dict(data, "map.json")
    assert str(info.value) == (
        "map.json: joint LF_knee: neutral_us, us_per_rad are missing (every joint needs "
        "channel, direction, neutral_us, us_per_rad, min_us, max_us) (and 2 more)"
    )


def test_an_infeasible_plan_is_refused_with_its_first_problem_and_the_count_of_the_rest():
    infeasible = plan(GaitParams(duty=0.49, keyframes=20))
    assert len(infeasible.problems) == 2
    with pytest.raises(PlanRefusedError) as info:
        validate_plan(infeasible, default_servo_map())
    first = infeasible.problems[0]
    assert str(info.value) == (
        f"refused before sending: infeasible plan: {first.message} (and 1 more problems)"
    )
    assert (info.value.frame, info.value.joint, info.value.leg) == (first.frame, None, None)


def test_a_single_error_is_one_line_with_no_count():
    with pytest.raises(CalibrationError) as info:
        servo_map_from_dict(_map_with_lf_hip(max_us=6000.0), "map.json")
    assert str(info.value) == "map.json: joints.LF_hip.max_us: Input should be less than 5000"
