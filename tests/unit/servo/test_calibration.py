"""The servo map: shipped defaults, conversions, files, and refusal before any byte."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.model.robot import DEFAULT_ROBOT_DIR, default_robot
from app.planning.gait import GaitParams, plan
from app.servo.calibration import (
    JOINT_NAMES,
    LX16A_US_PER_RAD,
    PWM_270_US_PER_RAD,
    CalibrationError,
    JointServo,
    PlanRefusedError,
    PulseFrames,
    ServoMap,
    default_lx16a_servo_map,
    default_servo_map,
    load_servo_map,
    robot_servo_map,
    save_servo_map,
    servo_map_from_dict,
    servo_map_path,
    uncovered_limits,
    validate_plan,
    validate_pose,
)

SHIPPED = DEFAULT_ROBOT_DIR / "servo_map.json"


def test_shipped_map_is_channels_0_to_11_at_1500_us():
    servo_map = load_servo_map(SHIPPED)
    assert list(servo_map.joints) == list(JOINT_NAMES)
    assert servo_map.channels == tuple(range(12))
    assert np.all(servo_map.neutral_us == 1500.0)
    # 270° hobby servos: 500-2500 µs over 270°
    assert pytest.approx(2000 / (1.5 * math.pi)) == PWM_270_US_PER_RAD
    assert np.allclose(servo_map.gain_us_per_rad, 424.413, atol=1e-3)
    assert servo_map == default_servo_map(default_robot())


def test_shipped_map_covers_the_urdf_joint_limits():
    robot = default_robot()
    servo_map = load_servo_map(SHIPPED)
    assert uncovered_limits(servo_map, robot) == []
    # The knee (±2.356 rad) needs nearly all of the 270° servo's travel.
    knee = servo_map.angles_to_pulses(robot.joint_upper_rad)[2]
    assert 2490 < knee <= 2500


def test_lx16a_map_is_its_own_file_and_plays_the_default_gait():
    lx16a = robot_servo_map(DEFAULT_ROBOT_DIR, "lx16a")
    assert servo_map_path(DEFAULT_ROBOT_DIR, "lx16a").name == "servo_map_lx16a.json"
    assert lx16a == default_lx16a_servo_map(default_robot())
    assert lx16a.channels == tuple(range(1, 13))
    assert np.allclose(np.abs(lx16a.gain_us_per_rad), LX16A_US_PER_RAD)
    frames = validate_plan(plan(), lx16a)
    assert frames.pulses_us.shape == (20, 12)
    # 240° cannot cover the knee's ±135°: the lower knee limit is left out, and said so.
    assert all("knee lower" in problem for problem in uncovered_limits(lx16a, default_robot()))


@settings(max_examples=40, deadline=None)
@given(
    directions=st.lists(st.sampled_from([-1, 1]), min_size=12, max_size=12),
    neutrals=st.lists(st.floats(1200, 1800), min_size=12, max_size=12),
    gains=st.lists(st.floats(100, 900), min_size=12, max_size=12),
    frames=st.integers(1, 5),
    seed=st.integers(0, 2**32 - 1),
)
def test_angles_to_pulses_and_back(directions, neutrals, gains, frames, seed):
    joints = {
        name: JointServo(
            channel=k,
            direction=directions[k],
            neutral_us=neutrals[k],
            us_per_rad=gains[k],
            min_us=500.0,
            max_us=2500.0,
        )
        for k, name in enumerate(JOINT_NAMES)
    }
    servo_map = ServoMap(robot="test", joints=joints)
    angles = np.random.default_rng(seed).uniform(-1, 1, (frames, 4, 3))
    pulses = servo_map.angles_to_pulses(angles)
    assert pulses.shape == (frames, 12)
    flat = angles.reshape(frames, 12)
    assert np.allclose(pulses, np.array(neutrals) + np.array(directions) * gains * flat)
    assert np.allclose(servo_map.pulses_to_angles(pulses), angles)


def test_direction_minus_one_turns_the_pulse_around():
    servo_map = default_servo_map().with_joint("RF_knee", direction=-1, neutral_us=1510)
    angles = np.zeros((4, 3))
    angles[1, 2] = 1.0
    pulses = servo_map.angles_to_pulses(angles)
    assert pulses[5] == pytest.approx(1510 - PWM_270_US_PER_RAD)
    assert np.all(np.delete(pulses, 5) == 1500)


def test_save_and_load_round_trip(tmp_path):
    servo_map = default_servo_map().with_joint("LH_hip", neutral_us=1432.5, min_us=900)
    path = tmp_path / "robot" / "servo_map.json"
    save_servo_map(servo_map, path)
    assert load_servo_map(path) == servo_map
    assert json.loads(path.read_text())["joints"]["LH_hip"]["neutral_us"] == 1432.5


def test_a_failed_save_leaves_the_old_file_intact(tmp_path, monkeypatch):
    path = tmp_path / "servo_map.json"
    save_servo_map(default_servo_map(), path)
    before = path.read_bytes()

    def disk_full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", disk_full)
    with pytest.raises(OSError, match="No space"):
        save_servo_map(default_servo_map().with_joint("LF_hip", neutral_us=1600), path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["servo_map.json"]  # no temp file left


def _broken(tmp_path, edit) -> str:
    data = json.loads(SHIPPED.read_text())
    edit(data)
    path = tmp_path / "servo_map.json"
    path.write_text(json.dumps(data))
    with pytest.raises(CalibrationError) as info:
        load_servo_map(path)
    message = str(info.value)
    assert "\n" not in message
    assert path.read_text() == json.dumps(data)  # loading never rewrites the file
    return message


def test_malformed_files_name_the_field(tmp_path):
    def set_field(joint, field, value):
        return lambda data: data["joints"][joint].__setitem__(field, value)

    message = _broken(tmp_path, set_field("RF_knee", "neutral_us", "centre"))
    assert "joints.RF_knee.neutral_us" in message and "valid number" in message
    message = _broken(tmp_path, set_field("LH_hip", "direction", 2))
    assert "joints.LH_hip.direction" in message
    message = _broken(tmp_path, set_field("LF_shoulder", "min_us", 2600))
    assert "joints.LF_shoulder" in message and "min_us 2600.0 must be below max_us" in message
    message = _broken(tmp_path, set_field("RH_knee", "colour", "red"))
    assert "joints.RH_knee.colour" in message and "Extra inputs" in message
    message = _broken(tmp_path, lambda data: data["joints"].pop("LH_knee"))
    assert "joints: missing joint LH_knee" in message
    message = _broken(tmp_path, set_field("RF_hip", "channel", 0))
    assert "RF_hip uses channel 0, already used by LF_hip" in message
    message = _broken(tmp_path, lambda data: data.pop("joints"))
    assert "joints: Field required" in message


def test_unreadable_files(tmp_path):
    path = tmp_path / "servo_map.json"
    path.write_text("{ not json")
    with pytest.raises(CalibrationError, match="not JSON"):
        load_servo_map(path)
    with pytest.raises(CalibrationError, match="cannot read"):
        load_servo_map(tmp_path / "missing.json")


def test_a_feasible_plan_becomes_read_only_pulse_frames():
    gait = plan()
    frames = validate_plan(gait, default_servo_map())
    assert frames.pulses_us.shape == (gait.frames, 12)
    assert frames.interval_s == gait.keyframe_interval_s
    assert np.allclose(frames.angles_rad, gait.joint_angles_rad)
    with pytest.raises(ValueError, match="read-only"):
        frames.pulses_us[0, 0] = 2600


def test_an_infeasible_plan_is_refused_naming_frame_and_joint():
    gait = plan(GaitParams(stride_m=0.1, period_s=0.3))  # far too fast for the servos
    assert not gait.feasible
    with pytest.raises(PlanRefusedError) as info:
        validate_plan(gait, default_servo_map())
    first = gait.problems[0]
    assert (info.value.frame, info.value.leg, info.value.joint) == (
        first.frame,
        first.leg,
        first.joint,
    )
    assert first.joint in default_servo_map().joints  # the servo map's name for it
    assert f"frame {first.frame}" in str(info.value)
    assert f"joint {first.joint}" in str(info.value)
    assert "infeasible" in str(info.value)


def test_a_pulse_beyond_the_calibration_is_refused_not_clamped():
    gait = plan()
    servo_map = default_servo_map().with_joint("RF_knee", max_us=2200)
    pulses = default_servo_map().angles_to_pulses(gait.joint_angles_rad)
    first_frame = int(np.flatnonzero(pulses[:, 5] > 2200)[0])
    assert first_frame > 0  # the test means something: not every frame is out of range
    with pytest.raises(PlanRefusedError) as info:
        validate_plan(gait, servo_map)
    assert (info.value.frame, info.value.leg, info.value.joint) == (first_frame, "RF", "RF_knee")
    message = str(info.value)
    assert f"frame {first_frame} (t={gait.times_s[first_frame]:.3f} s)" in message
    assert "joint RF_knee" in message and "above the calibrated max 2200.0" in message


def test_pulse_frames_cannot_be_built_unchecked():
    servo_map = default_servo_map().with_joint("LH_shoulder", min_us=1000)
    pulses = np.full((3, 12), 1500.0)
    pulses[2, 10] = 999.0
    with pytest.raises(
        PlanRefusedError, match=r"frame 2, joint LH_shoulder: pulse 999.0 µs is below"
    ):
        PulseFrames(pulses, 0.02, servo_map)
    pulses[2, 10] = np.nan
    with pytest.raises(PlanRefusedError, match="not a number"):
        PulseFrames(pulses, 0.02, servo_map)


def test_a_pose_is_checked_too():
    angles = np.zeros((4, 3))
    assert np.all(validate_pose(angles, default_servo_map()) == 1500)
    angles[3, 0] = 2.4
    with pytest.raises(PlanRefusedError, match="pose, joint LH_hip") as info:
        validate_pose(angles, default_servo_map())
    assert info.value.frame is None and info.value.joint == "LH_hip"


def test_with_joint_validates():
    with pytest.raises(CalibrationError, match=r"neutral_us 2600\.0 must lie"):
        default_servo_map().with_joint("LF_hip", neutral_us=2600)
    with pytest.raises(CalibrationError, match="unknown joint"):
        default_servo_map().with_joint("LF_tail", neutral_us=1500)


# --- found untested by a mutation run -------------------------------------------------------------
# The servo map's edges that a mutation run (tests/mutation) found untested: pulses exactly at
# the calibrated limits, the order of min, neutral and max, the interval check, read-only
# columns, every error naming its source, the per-protocol fallback map and the limit check.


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
