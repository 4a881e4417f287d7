"""PCA9685 quantisation against the NXP datasheet's numbers, and its refusals."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from app.planning.gait import plan
from app.servo.calibration import JOINT_NAMES, PlanRefusedError, default_servo_map, validate_plan
from app.servo.pca9685_counts import (
    actual_frequency_hz,
    check_quantised,
    counts_to_us,
    prescale_for,
    pulse_counts,
    pwm_timing,
    step_us,
)


@pytest.mark.parametrize(
    ("frequency_hz", "prescale"),
    [
        (50.0, 121),  # 25e6 / (4096 * 50) = 122.07
        (60.0, 101),  # 101.73
        (200.0, 30),  # the datasheet's example, and PRE_SCALE's power-on value 0x1E
        (1526.0, 3),  # the highest rate: the hardware's minimum prescale
        (24.0, 253),  # 254.31
    ],
)
def test_prescale_is_the_datasheets_rounding(frequency_hz, prescale):
    assert prescale_for(frequency_hz) == prescale


def test_the_chip_runs_the_prescaled_period_not_the_requested_one():
    assert actual_frequency_hz(121) == pytest.approx(50.0288, abs=1e-4)  # 25e6 / (4096 * 122)
    assert actual_frequency_hz(30) == pytest.approx(196.89, abs=0.01)  # NXP UM10574: 197 Hz
    # One step is (prescale + 1) oscillator cycles: 122 / 25 MHz.
    assert step_us(50.0) == pytest.approx(4.88)
    assert step_us(60.0) == pytest.approx(102 / 25)
    timing = pwm_timing(50.0)
    assert timing.period_us == pytest.approx(4096 * 4.88)
    assert "50.03 Hz" in timing.summary() and "4.88 µs" in timing.summary()
    # A measured oscillator (boards are a few % off) moves the steps with it.
    assert step_us(50.0, oscillator_hz=26e6) == pytest.approx(1e6 * 127 / 26e6)  # prescale 126


@pytest.mark.parametrize("frequency_hz", [0.0, -50.0, float("nan"), float("inf"), 10.0, 2000.0])
def test_a_frequency_the_chip_cannot_run_is_refused_in_one_line(frequency_hz):
    with pytest.raises(ValueError) as caught:
        prescale_for(frequency_hz)
    assert "\n" not in str(caught.value)
    assert "Hz" in str(caught.value)


def test_counts_are_off_counts_rounded_to_the_nearest_step():
    counts = pulse_counts(np.array([1500.0, 1000.0, 2000.0, 2.44, 2.45]), 50.0)
    # 1500 / 4.88 = 307.38, 1000 / 4.88 = 204.92, 2000 / 4.88 = 409.84, then half a step.
    assert counts.tolist() == [307, 205, 410, 1, 1]
    assert counts.dtype == np.int64
    assert counts_to_us(counts[:1], 50.0)[0] == pytest.approx(307 * 4.88)


@given(st.floats(500.0, 2500.0), st.sampled_from([50.0, 60.0, 100.0, 330.0]))
def test_a_quantised_pulse_is_within_half_a_step(pulse_us, frequency_hz):
    back = counts_to_us(pulse_counts(np.array([pulse_us]), frequency_hz), frequency_hz)[0]
    assert abs(back - pulse_us) <= step_us(frequency_hz) / 2 + 1e-9


@pytest.mark.parametrize("pulse_us", [0.0, 1.0, 20000.0, float("nan")])
def test_a_pulse_the_chip_cannot_output_is_refused(pulse_us):
    with pytest.raises(ValueError):
        pulse_counts(np.array([1500.0, pulse_us]), 50.0)


def _map_with_range(joint: str, min_us: float, max_us: float):
    return default_servo_map().with_joint(joint, min_us=min_us, max_us=max_us)


def test_a_plan_inside_the_calibration_gives_its_counts():
    servo_map = default_servo_map()
    frames = validate_plan(plan(), servo_map)
    counts = check_quantised(frames.pulses_us, servo_map, 50.0, frames.times_s)
    assert counts.shape == (frames.frames, 12)
    assert np.abs(counts * 4.88 - frames.pulses_us).max() <= 4.88 / 2


def test_a_pulse_that_rounds_above_the_calibrated_max_is_refused_naming_joint_and_frame():
    step = step_us(50.0)
    # The max sits a quarter-step below a count: a pulse at the max rounds up past it.
    max_us = 400 * step - step / 4
    servo_map = _map_with_range("RF_knee", 1000.0, max_us)
    pulses = np.full((3, 12), 1500.0)
    pulses[2, JOINT_NAMES.index("RF_knee")] = max_us  # inside the calibration as planned
    times = np.array([0.0, 0.02, 0.04])
    with pytest.raises(PlanRefusedError) as caught:
        check_quantised(pulses, servo_map, 50.0, times)
    refusal = caught.value
    assert (refusal.frame, refusal.joint, refusal.leg) == (2, "RF_knee", "RF")
    message = str(refusal)
    assert message.startswith("refused before sending: frame 2 (t=0.040 s), joint RF_knee:")
    assert f"quantises to {400 * step:.1f} µs" in message
    assert f"above the calibrated max {max_us:.1f} µs" in message
    assert "\n" not in message
    # A quarter-step lower it rounds down, inside: accepted.
    pulses[2, JOINT_NAMES.index("RF_knee")] = max_us - step / 2
    check_quantised(pulses, servo_map, 50.0, times)


def test_a_pulse_that_rounds_below_the_calibrated_min_is_refused_as_a_pose():
    step = step_us(60.0)
    min_us = 200 * step + step / 4
    servo_map = _map_with_range("LH_hip", min_us, 2500.0)
    pulses = np.full(12, 1500.0)
    pulses[JOINT_NAMES.index("LH_hip")] = min_us
    with pytest.raises(PlanRefusedError) as caught:
        check_quantised(pulses, servo_map, 60.0, single_pose=True)
    assert caught.value.frame is None and caught.value.joint == "LH_hip"
    assert str(caught.value).startswith("refused before sending: pose, joint LH_hip:")
    assert "below the calibrated min" in str(caught.value)


def test_a_pulse_longer_than_the_period_is_refused_not_wrapped():
    # At 1000 Hz a period is 1000 µs: 1500 µs cannot be output at all.
    servo_map = default_servo_map()
    with pytest.raises(PlanRefusedError, match="outside the PCA9685's 1-4095") as caught:
        check_quantised(np.full((1, 12), 1500.0), servo_map, 1000.0)
    assert caught.value.joint == JOINT_NAMES[0]
