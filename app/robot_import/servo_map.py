"""The default servo map of a new robot folder (the format of ``app.servo.calibration``).

Channels 0-11 in LF, RF, RH, LH x hip, shoulder, knee order (LX-16A bus IDs 1-12 in
``servo_map_lx16a.json``), direction +1, the servo's pulse range spread over its travel. The
pulse at 0 rad is the middle of the range, unless the joint's URDF range does not fit the
travel centred on 0 rad: then the travel is shifted to cover it (as the built-in LX-16A map
centres its knees at +60°), or centred on the range when the range is wider than the travel.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from app.model.geometry import JOINTS, LEGS
from app.model.servo_library import ServoModel

SERVO_MAP_FILE = "servo_map.json"
LX16A_SERVO_MAP_FILE = "servo_map_lx16a.json"
JOINT_NAMES = tuple(f"{leg}_{joint}" for leg in LEGS for joint in JOINTS)


def _centre_rad(lower: float, upper: float, half_travel: float) -> float:
    if lower >= -half_travel and upper <= half_travel:
        return 0.0
    if upper - lower <= 2.0 * half_travel:
        return min(max(0.0, upper - half_travel), lower + half_travel)
    return (lower + upper) / 2.0


def default_servo_maps(
    robot_name: str, servo: ServoModel, limits_rad: Mapping[str, tuple[float, float]]
) -> tuple[dict[str, dict], list[str]]:
    """File name -> servo map document, and notes on shifted or too-narrow servos."""
    wide: list[str] = []
    shifted: list[str] = []
    half = servo.travel_rad / 2.0
    middle_us = (servo.pulse_min_us + servo.pulse_max_us) / 2.0
    gain = servo.us_per_rad
    joints: dict[str, dict] = {}
    for k, name in enumerate(JOINT_NAMES):
        lower, upper = limits_rad[name]
        centre = _centre_rad(lower, upper, half)
        neutral = min(max(middle_us - gain * centre, servo.pulse_min_us), servo.pulse_max_us)
        if upper - lower > 2.0 * half + 1e-9:
            wide.append(f"{name} ({math.degrees(upper - lower):.0f}°)")
        elif centre != 0.0:
            shifted.append(f"{name} {neutral:.0f} µs")
        joints[name] = {
            "channel": k,
            "direction": 1,
            "neutral_us": round(neutral, 3),
            "us_per_rad": gain,
            "min_us": servo.pulse_min_us,
            "max_us": servo.pulse_max_us,
        }
    notes: list[str] = []
    if wide:
        notes.append(
            f"servo map: the URDF ranges of {', '.join(wide)} are wider than the {servo.key}'s "
            f"{servo.travel_deg:.0f}° travel; the map covers their middle"
        )
    if shifted:
        notes.append(
            f"servo map: URDF ranges that do not fit the {servo.key}'s travel centred on 0 rad; "
            f"0 rad is at {', '.join(shifted)} (mount those servos so)"
        )
    label = (
        f"{servo.key}, {servo.pulse_min_us:.0f}-{servo.pulse_max_us:.0f} µs over "
        f"{servo.travel_deg:.0f}°"
    )
    maps = {SERVO_MAP_FILE: {"robot": robot_name, "servo": label, "joints": joints}}
    if servo.protocol == "lx16a":
        bus = {name: {**joint, "channel": joint["channel"] + 1} for name, joint in joints.items()}
        maps[LX16A_SERVO_MAP_FILE] = {"robot": robot_name, "servo": label, "joints": bus}
    return maps, notes
