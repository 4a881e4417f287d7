"""The servo map: how each joint angle becomes a pulse, and the check before any byte is sent.

For joint j: ``pulse_us = neutral_us + direction * us_per_rad * angle_rad``, which must lie in
``[min_us, max_us]``. Nothing is clamped: a plan that is infeasible (the paper's reach and
joint limits, eq. 5-7, or the servo's speed) or that needs a pulse outside the calibrated range
is refused with a message naming the joint and the frame.

Every field of every joint is required: a map that leaves one out is refused naming the joint
and the field (``joint RF_knee: us_per_rad is missing``), never completed with a default.

A ``PulseFrames`` table can only exist validated: its constructor runs the range check, so the
streamer, which accepts nothing else, cannot send an unchecked pulse.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from app.core.errors import UserError
from app.core.files import write_atomic
from app.model.geometry import JOINTS, LEGS, Robot
from app.model.robot import DEFAULT_ROBOT_DIR
from app.model.robot_library import user_files_dir
from app.planning.gait import GaitPlan

JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{joint}" for leg in LEGS for joint in JOINTS)
SERVO_MAP_FILE = "servo_map.json"
LX16A_SERVO_MAP_FILE = "servo_map_lx16a.json"
# A 270° hobby servo: 500-2500 µs over 270°.
PWM_270_US_PER_RAD = 2000.0 / math.radians(270.0)
# The LX-16A: positions 0-1000 over 240°, carried as 500-2500 µs (app.servo.protocols).
LX16A_US_PER_RAD = 2000.0 / math.radians(240.0)


class CalibrationError(UserError, ValueError):
    """A servo map that cannot be read or is not valid; the message names the field."""


class PlanRefusedError(UserError, ValueError):
    """A plan or pose that must not reach the servos; names the frame, leg and joint (the
    full joint name, ``LF_knee``), each None when the refusal is not about one."""

    def __init__(
        self,
        message: str,
        frame: int | None = None,
        joint: str | None = None,
        leg: str | None = None,
    ):
        super().__init__(message)
        self.frame = frame
        self.joint = joint
        self.leg = leg if leg is not None or joint is None else joint.split("_", 1)[0]


# The validators' rules are plain functions (pydantic calls them through the decorated methods):
# mutation testing (tests/mutation) leaves decorated functions alone.
def check_pulse_order(min_us: float, neutral_us: float, max_us: float) -> None:
    if not min_us < max_us:
        raise ValueError(f"min_us {min_us} must be below max_us {max_us}")
    if not min_us <= neutral_us <= max_us:
        raise ValueError(f"neutral_us {neutral_us} must lie in [min_us, max_us]")


def twelve_joints_in_order(joints: dict[str, JointServo]) -> dict[str, JointServo]:
    """Every joint of ``JOINT_NAMES`` once, none other, no channel twice; in that order."""
    unknown = [name for name in joints if name not in JOINT_NAMES]
    if unknown:
        raise ValueError(f"unknown joint {unknown[0]} (expected {', '.join(JOINT_NAMES)})")
    missing = [name for name in JOINT_NAMES if name not in joints]
    if missing:
        raise ValueError(f"missing joint {missing[0]}")
    seen: dict[int, str] = {}
    for name in JOINT_NAMES:
        channel = joints[name].channel
        if channel in seen:
            raise ValueError(f"{name} uses channel {channel}, already used by {seen[channel]}")
        seen[channel] = name
    return {name: joints[name] for name in JOINT_NAMES}


class JointServo(BaseModel):
    """One joint's servo: where it is wired, and its linear angle-to-pulse map. Every field is
    required: a map that leaves one out is refused, never completed with a guess."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    channel: int = Field(ge=0, le=253, description="Controller channel, or LX-16A bus ID")
    direction: Literal[-1, 1] = Field(
        description="+1: the pulse grows with the joint angle; -1: it shrinks"
    )
    neutral_us: float = Field(gt=0.0, lt=5000.0, description="Pulse at 0 rad (µs)")
    us_per_rad: float = Field(gt=0.0, le=5000.0, description="Pulse change per radian (µs/rad)")
    min_us: float = Field(gt=0.0, lt=5000.0, description="Lowest allowed pulse (µs)")
    max_us: float = Field(gt=0.0, lt=5000.0, description="Highest allowed pulse (µs)")

    @model_validator(mode="after")
    def _ordered(self) -> JointServo:
        check_pulse_order(self.min_us, self.neutral_us, self.max_us)
        return self


JOINT_FIELDS: tuple[str, ...] = tuple(JointServo.model_fields)


class ServoMap(BaseModel):
    """The twelve joints' servos of one robot, keyed by joint name (``LF_hip`` … ``LH_knee``)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    robot: str = Field(description="Name of the robot this map was made for")
    servo: str = Field("", description="Servo model and pulse convention, for people")
    joints: dict[str, JointServo]

    @field_validator("joints")
    @classmethod
    def _twelve_joints(cls, joints: dict[str, JointServo]) -> dict[str, JointServo]:
        return twelve_joints_in_order(joints)

    def __eq__(self, other: object) -> bool:
        # pydantic's __eq__ would also compare the cached numpy columns in __dict__.
        if not isinstance(other, ServoMap):
            return NotImplemented
        return (self.robot, self.servo, self.joints) == (other.robot, other.servo, other.joints)

    __hash__ = None  # type: ignore[assignment]

    def _column(self, field: str) -> np.ndarray:
        values = np.array([getattr(self.joints[n], field) for n in JOINT_NAMES], dtype=float)
        values.setflags(write=False)
        return values

    @cached_property
    def channels(self) -> tuple[int, ...]:
        """Channel (bus ID) of each joint, in ``JOINT_NAMES`` order."""
        return tuple(self.joints[name].channel for name in JOINT_NAMES)

    @cached_property
    def neutral_us(self) -> np.ndarray:
        return self._column("neutral_us")

    @cached_property
    def gain_us_per_rad(self) -> np.ndarray:
        """Signed gain: direction times µs per radian, (12,)."""
        return self._column("direction") * self._column("us_per_rad")

    @cached_property
    def min_us(self) -> np.ndarray:
        return self._column("min_us")

    @cached_property
    def max_us(self) -> np.ndarray:
        return self._column("max_us")

    def angles_to_pulses(self, angles_rad: np.ndarray) -> np.ndarray:
        """(..., 4, 3) joint angles (rad) to (..., 12) pulses (µs), unclamped."""
        angles = np.asarray(angles_rad, dtype=float)
        flat = angles.reshape(*angles.shape[:-2], 12)
        return self.neutral_us + self.gain_us_per_rad * flat

    def pulses_to_angles(self, pulses_us: np.ndarray) -> np.ndarray:
        """(..., 12) pulses (µs) to (..., 4, 3) joint angles (rad)."""
        pulses = np.asarray(pulses_us, dtype=float)
        angles = (pulses - self.neutral_us) / self.gain_us_per_rad
        return angles.reshape(*pulses.shape[:-1], 4, 3)

    def with_joint(self, name: str, **changes: object) -> ServoMap:
        """A copy with one joint's fields changed (validated), e.g. ``neutral_us=1510``."""
        if name not in JOINT_NAMES:
            raise CalibrationError(f"unknown joint {name}")
        data = self.model_dump()
        data["joints"][name].update(changes)
        return servo_map_from_dict(data, "servo map")

    def to_json(self) -> str:
        return json.dumps(self.model_dump(mode="json"), indent=2, ensure_ascii=False) + "\n"


def _missing_joint_fields(errors: list) -> tuple[str, list[str]] | None:
    """The first joint with missing fields, and all of its missing fields, if that is the
    first error (pydantic reports each as ``joints.<joint>.<field>: Field required``)."""
    loc = errors[0]["loc"]
    if errors[0]["type"] != "missing" or len(loc) != 3 or loc[0] != "joints":
        return None
    joint = str(loc[1])
    fields = [
        str(e["loc"][2])
        for e in errors
        if e["type"] == "missing" and len(e["loc"]) == 3 and tuple(e["loc"][:2]) == loc[:2]
    ]
    return joint, fields


def _error_message(exc: ValidationError, source: str) -> str:
    errors = exc.errors()
    missing = _missing_joint_fields(errors)
    if missing is not None:
        joint, fields = missing
        verb = "is" if len(fields) == 1 else "are"
        message = (
            f"{source}: joint {joint}: {', '.join(fields)} {verb} missing "
            f"(every joint needs {', '.join(JOINT_FIELDS)})"
        )
        more = len(errors) - len(fields)
    else:
        first = errors[0]
        field = ".".join(str(part) for part in first["loc"]) or "value"
        message = f"{source}: {field}: " + first["msg"].removeprefix("Value error, ")
        more = len(errors) - 1
    return message + (f" (and {more} more)" if more else "")


def servo_map_from_dict(data: object, source: str = "servo map") -> ServoMap:
    try:
        return ServoMap.model_validate(data)
    except ValidationError as exc:
        raise CalibrationError(_error_message(exc, source)) from None


def load_servo_map(path: Path | str) -> ServoMap:
    """Read a servo map file; any problem is one ``CalibrationError`` line naming the field."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise CalibrationError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CalibrationError(f"{path}: not JSON ({exc.msg} at line {exc.lineno})") from None
    return servo_map_from_dict(data, str(path))


def save_servo_map(servo_map: ServoMap, path: Path | str) -> None:
    """Write atomically: a crash or a full disk leaves the previous file intact."""
    write_atomic(Path(path), servo_map.to_json())


def default_servo_map(
    robot: Robot | None = None,
    *,
    first_channel: int = 0,
    us_per_rad: float = PWM_270_US_PER_RAD,
    servo: str = "270° PWM hobby servo, 500-2500 µs over 270°",
) -> ServoMap:
    """Channels in LF, RF, RH, LH × hip, shoulder, knee order, 1500 µs at 0 rad, 500-2500 µs."""
    joints = {
        name: JointServo(
            channel=first_channel + k,
            direction=1,
            neutral_us=1500.0,
            us_per_rad=us_per_rad,
            min_us=500.0,
            max_us=2500.0,
        )
        for k, name in enumerate(JOINT_NAMES)
    }
    return ServoMap(robot=robot.name if robot else "little_quadruped", servo=servo, joints=joints)


def default_lx16a_servo_map(robot: Robot | None = None) -> ServoMap:
    """For LX-16A bus servos: IDs 1-12 in the same joint order (an LX-16A leaves the factory as
    ID 1), 477.46 µs/rad (240° over 500-2500 µs). 240° cannot cover the knee's ±2.356 rad, so
    the knee servo is mounted with its centre at +60°: neutral 1000 µs at 0 rad, reaching
    -1.047 to +3.142 rad, the paper's θ3 >= 0 branch."""
    base = default_servo_map(
        robot, first_channel=1, us_per_rad=LX16A_US_PER_RAD, servo="LX-16A bus servo, 240°"
    )
    knee_neutral_us = 1500.0 - LX16A_US_PER_RAD * math.radians(60.0)
    joints = {
        name: joint.model_copy(update={"neutral_us": knee_neutral_us})
        if name.endswith("_knee")
        else joint
        for name, joint in base.joints.items()
    }
    return ServoMap(robot=base.robot, servo=base.servo, joints=joints)


def bundled_servo_map_path(
    robot_dir: Path | str = DEFAULT_ROBOT_DIR, protocol: str = "ssc32"
) -> Path:
    """The servo map the robot folder ships for ``protocol`` (the LX-16A has its own file)."""
    name = LX16A_SERVO_MAP_FILE if protocol == "lx16a" else SERVO_MAP_FILE
    return Path(robot_dir) / name


def servo_map_path(robot_dir: Path | str = DEFAULT_ROBOT_DIR, protocol: str = "ssc32") -> Path:
    """Where the user's calibration of this robot for ``protocol`` is saved: the robot folder's
    map file for the user's own robots, ``<data dir>/robots/NAME/`` for a built-in robot (the
    installed package is never written to)."""
    name = bundled_servo_map_path(robot_dir, protocol).name
    return user_files_dir(Path(robot_dir)) / name


def robot_servo_map(robot_dir: Path | str = DEFAULT_ROBOT_DIR, protocol: str = "ssc32") -> ServoMap:
    """The robot's servo map for ``protocol``: the user's saved calibration if there is one,
    else the map the robot folder ships, else the built-in default."""
    for path in (servo_map_path(robot_dir, protocol), bundled_servo_map_path(robot_dir, protocol)):
        if path.exists():
            return load_servo_map(path)
    return default_lx16a_servo_map() if protocol == "lx16a" else default_servo_map()


def where_label(frame: int | None, times_s: np.ndarray | None) -> str:
    """How a refusal names its place: ``pose``, ``frame 3`` or ``frame 3 (t=0.060 s)``."""
    if frame is None:
        return "pose"
    if times_s is None:
        return f"frame {frame}"
    return f"frame {frame} (t={times_s[frame]:.3f} s)"


def check_pulses(
    pulses_us: np.ndarray,
    servo_map: ServoMap,
    times_s: np.ndarray | None = None,
    single_pose: bool = False,
) -> None:
    """Raise ``PlanRefusedError`` naming the first frame and joint whose pulse is out of range."""
    pulses = np.asarray(pulses_us, dtype=float).reshape(-1, 12)
    bad = ~np.isfinite(pulses) | (pulses < servo_map.min_us) | (pulses > servo_map.max_us)
    if not bad.any():
        return
    hits = np.argwhere(bad)
    k, j = (int(v) for v in hits[0])
    frame = None if single_pose else k
    joint = JOINT_NAMES[j]
    value = pulses[k, j]
    angle = (value - servo_map.neutral_us[j]) / servo_map.gain_us_per_rad[j]
    if not np.isfinite(value):
        detail = "the angle is not a number"
    elif value < servo_map.min_us[j]:
        detail = (
            f"pulse {value:.1f} µs is below the calibrated min {servo_map.min_us[j]:.1f} µs "
            f"(angle {angle:.3f} rad)"
        )
    else:
        detail = (
            f"pulse {value:.1f} µs is above the calibrated max {servo_map.max_us[j]:.1f} µs "
            f"(angle {angle:.3f} rad)"
        )
    more = len(hits) - 1
    raise PlanRefusedError(
        f"refused before sending: {where_label(frame, times_s)}, joint {joint}: {detail}"
        + (f" (and {more} more out-of-range pulses)" if more else ""),
        frame=frame,
        joint=joint,
    )


@dataclass(frozen=True, eq=False)
class PulseFrames:
    """Validated keyframes: (frames, 12) pulses (µs) in ``JOINT_NAMES`` order, sent every
    ``interval_s``. Constructing one checks every pulse against the servo map."""

    pulses_us: np.ndarray
    interval_s: float
    servo_map: ServoMap
    times_s: np.ndarray | None = None

    def __post_init__(self) -> None:
        pulses = np.array(self.pulses_us, dtype=float).reshape(-1, 12)
        if not (math.isfinite(self.interval_s) and self.interval_s > 0):
            raise PlanRefusedError(f"refused before sending: interval {self.interval_s} s")
        check_pulses(pulses, self.servo_map, self.times_s)
        pulses.setflags(write=False)
        object.__setattr__(self, "pulses_us", pulses)

    @property
    def frames(self) -> int:
        return self.pulses_us.shape[0]

    @property
    def channels(self) -> tuple[int, ...]:
        return self.servo_map.channels

    @property
    def angles_rad(self) -> np.ndarray:
        return self.servo_map.pulses_to_angles(self.pulses_us)


def validate_plan(plan: GaitPlan, servo_map: ServoMap) -> PulseFrames:
    """Every keyframe of ``plan`` as pulses, or ``PlanRefusedError`` naming the frame and joint."""
    if not plan.feasible:
        first = plan.problems[0]
        more = len(plan.problems) - 1
        raise PlanRefusedError(
            f"refused before sending: infeasible plan: {first.message}"
            + (f" (and {more} more problems)" if more else ""),
            frame=first.frame,
            joint=first.joint,
            leg=first.leg,
        )
    pulses = servo_map.angles_to_pulses(plan.joint_angles_rad)
    return PulseFrames(pulses, plan.keyframe_interval_s, servo_map, plan.times_s)


def validate_pose(angles_rad: np.ndarray, servo_map: ServoMap) -> np.ndarray:
    """One pose (4, 3) as (12,) pulses, or ``PlanRefusedError`` naming the joint."""
    angles = np.asarray(angles_rad, dtype=float)
    if angles.shape != (4, 3):
        raise PlanRefusedError(
            f"refused before sending: a pose is (4, 3) angles, not {angles.shape}"
        )
    pulses = servo_map.angles_to_pulses(angles)
    check_pulses(pulses, servo_map, single_pose=True)
    return pulses


def uncovered_limits(servo_map: ServoMap, robot: Robot) -> list[str]:
    """Joints whose URDF limits need a pulse outside the servo map's range (for a map check)."""
    problems: list[str] = []
    for bound, limits in (("lower", robot.joint_lower_rad), ("upper", robot.joint_upper_rad)):
        pulses = servo_map.angles_to_pulses(limits)
        out = (pulses < servo_map.min_us) | (pulses > servo_map.max_us)
        problems.extend(
            f"{JOINT_NAMES[j]} {bound} limit {limits.reshape(12)[j]:.3f} rad needs "
            f"{pulses[j]:.1f} µs"
            for j in np.flatnonzero(out)
        )
    return problems
