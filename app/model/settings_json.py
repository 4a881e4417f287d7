"""The settings of ``robot.json``, checked one by one (a one-line ``RobotModelError`` each).

A robot folder is ``robot.json`` plus the URDF it names::

    {"name": ..., "urdf": "robot.urdf", "servo": {...},
     "base_link": "base_link",   # default: the URDF's root link
     "forward": "+x",            # which base-link axis points forward: +x, -x, +y, -y
     "joint_map": {"LF_hip": "<urdf joint>", ...},             # default: our names
     "feet": {"LF": {"link": "<urdf link>", "xyz_m": [x, y, z], "radius_m": r}, ...},
                                 # default: LF_foot, its origin, a point foot (radius 0)
     "knee_branch": {"LF": 1, ...},                             # default: chosen to stand
     "default_gait": {"stride_m": 0.05, ...}}   # GaitParams fields (app.planning.default_gait)

Everything optional may be left out. ``servo_spec`` reads the servo, ``robot_settings`` the parts
that say how to read the URDF (``RobotSettings``, used by ``app.model.urdf_geometry``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app.model.errors import RobotModelError
from app.model.geometry import JOINT_NAMES, LEGS, ServoSpec

# Which base-link axis points forward (z is up): the turn from the URDF base frame to the body's.
FORWARD_ROTATIONS: dict[str, np.ndarray] = {
    "+x": np.eye(3),
    "-x": np.diag([-1.0, -1.0, 1.0]),
    "+y": np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
    "-y": np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
}
# A foot sphere this big (m) or bigger is a typing error, not a foot.
_MAX_FOOT_RADIUS_M = 0.5


@dataclass(frozen=True)
class RobotSettings:
    """The optional parts of ``robot.json`` that say how to read the URDF (defaults: ours)."""

    base_link: str | None = None  # None: the URDF's root link
    forward: str = "+x"
    joint_map: tuple[str, ...] = JOINT_NAMES  # the URDF name of each of JOINT_NAMES
    foot_links: tuple[str, ...] = tuple(f"{leg}_foot" for leg in LEGS)
    foot_points_m: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),) * 4
    foot_radii_m: tuple[float, ...] = (0.0,) * 4  # 0: a point foot; else a sphere's radius
    knee_branch: tuple[int | None, ...] = (None,) * 4  # None: chosen so the stance fits


_OPTIONAL_SERVO_NUMBERS = ("full_torque_error_deg", "armature_kg_m2", "damping_nm_s_per_rad")
_MAY_BE_ZERO = ("armature_kg_m2", "damping_nm_s_per_rad")


def _servo_number(servo: dict, key: str, path: Path) -> float:
    value = servo.get(key)
    try:
        number = float(value) if isinstance(value, (int, float)) else math.nan
    except OverflowError:  # an integer too long for a float
        number = math.inf
    lowest_ok = number >= 0 if key in _MAY_BE_ZERO else number > 0
    if isinstance(value, bool) or not (lowest_ok and number < math.inf):
        kind = "a number >= 0" if key in _MAY_BE_ZERO else "a positive number"
        raise RobotModelError(f"{path.name}: servo.{key} must be {kind}, not {value!r}")
    return number


def servo_spec(settings: dict, path: Path) -> ServoSpec:
    servo = settings.get("servo")
    if not isinstance(servo, dict):
        raise RobotModelError(
            f'{path.name}: needs a "servo" object with name, seconds_per_60deg, stall_torque_nm'
        )
    if not isinstance(servo.get("name"), str):
        raise RobotModelError(f"{path.name}: servo.name must be a string")
    fields: dict = {"name": servo["name"], "source": str(servo.get("source", ""))}
    for key in ("seconds_per_60deg", "stall_torque_nm", *_OPTIONAL_SERVO_NUMBERS):
        if key in _OPTIONAL_SERVO_NUMBERS and servo.get(key) is None:
            continue
        fields[key] = _servo_number(servo, key, path)
    return ServoSpec(**fields)


def json_object(settings: dict, key: str, path: Path) -> dict | None:
    value = settings.get(key)
    if value is None:
        return None
    if not isinstance(value, dict):
        raise RobotModelError(f"{path.name}: {key} must be an object, not {value!r}")
    return value


def _per_leg(value: dict, key: str, path: Path) -> dict:
    unknown = sorted(set(value) - set(LEGS))
    if unknown:
        raise RobotModelError(f"{path.name}: {key}.{unknown[0]} is not a leg (LF, RF, RH, LH)")
    return value


def _finite_xyz(value: Any, field: str, path: Path) -> tuple[float, float, float]:
    if (
        not isinstance(value, list)
        or len(value) != 3
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        or not all(math.isfinite(v) for v in value)
    ):
        raise RobotModelError(f"{path.name}: {field} must be [x, y, z] in m, not {value!r}")
    return (float(value[0]), float(value[1]), float(value[2]))


def _foot_radius(value: Any, field_name: str, path: Path) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not (0.0 <= value < _MAX_FOOT_RADIUS_M)
    ):
        raise RobotModelError(
            f"{path.name}: {field_name} must be a radius in m from 0 to {_MAX_FOOT_RADIUS_M}, "
            f"not {value!r}"
        )
    return float(value)


def robot_settings(settings: dict, path: Path) -> RobotSettings:
    """The optional URDF-reading parts of ``robot.json``, each checked (one-line errors)."""
    fields: dict[str, Any] = {}
    base_link = settings.get("base_link")
    if base_link is not None:
        if not isinstance(base_link, str) or not base_link:
            raise RobotModelError(f"{path.name}: base_link must be a link name, not {base_link!r}")
        fields["base_link"] = base_link
    forward = settings.get("forward", "+x")
    if forward not in FORWARD_ROTATIONS:
        raise RobotModelError(
            f"{path.name}: forward must be one of {', '.join(FORWARD_ROTATIONS)}, not {forward!r}"
        )
    fields["forward"] = forward

    joint_map = json_object(settings, "joint_map", path)
    if joint_map is not None:
        unknown = sorted(set(joint_map) - set(JOINT_NAMES))
        if unknown:
            raise RobotModelError(
                f"{path.name}: joint_map.{unknown[0]} is not one of Trotter's joints "
                "(LF_hip, LF_shoulder, LF_knee, RF_hip, ...)"
            )
        missing = [name for name in JOINT_NAMES if name not in joint_map]
        if missing:
            raise RobotModelError(f"{path.name}: joint_map lacks {', '.join(missing)}")
        for name in JOINT_NAMES:
            if not isinstance(joint_map[name], str) or not joint_map[name]:
                raise RobotModelError(f"{path.name}: joint_map.{name} must be a URDF joint name")
        seen: dict[str, str] = {}
        for name in JOINT_NAMES:
            urdf_name = joint_map[name]
            if urdf_name in seen:
                raise RobotModelError(
                    f"{path.name}: joint_map gives joint {urdf_name} to both {seen[urdf_name]} "
                    f"and {name}"
                )
            seen[urdf_name] = name
        fields["joint_map"] = tuple(joint_map[name] for name in JOINT_NAMES)

    feet = json_object(settings, "feet", path)
    if feet is not None:
        _per_leg(feet, "feet", path)
        links, points = list(RobotSettings.foot_links), list(RobotSettings.foot_points_m)
        radii = list(RobotSettings.foot_radii_m)
        for i, leg in enumerate(LEGS):
            foot = feet.get(leg)
            if foot is None:
                continue
            if not isinstance(foot, dict):
                raise RobotModelError(f"{path.name}: feet.{leg} must be an object, not {foot!r}")
            unknown = sorted(set(foot) - {"link", "xyz_m", "radius_m"})
            if unknown:
                raise RobotModelError(f"{path.name}: feet.{leg}.{unknown[0]} is not a foot field")
            link = foot.get("link", links[i])
            if not isinstance(link, str) or not link:
                raise RobotModelError(f"{path.name}: feet.{leg}.link must be a link name")
            links[i] = link
            if "xyz_m" in foot:
                points[i] = _finite_xyz(foot["xyz_m"], f"feet.{leg}.xyz_m", path)
            if foot.get("radius_m") is not None:
                radii[i] = _foot_radius(foot["radius_m"], f"feet.{leg}.radius_m", path)
        fields["foot_links"] = tuple(links)
        fields["foot_points_m"] = tuple(points)
        fields["foot_radii_m"] = tuple(radii)

    branches = json_object(settings, "knee_branch", path)
    if branches is not None:
        _per_leg(branches, "knee_branch", path)
        chosen: list[int | None] = [None] * 4
        for i, leg in enumerate(LEGS):
            value = branches.get(leg)
            if value is None:
                continue
            if isinstance(value, bool) or value not in (1, -1):
                raise RobotModelError(f"{path.name}: knee_branch.{leg} must be 1 or -1")
            chosen[i] = int(value)
        fields["knee_branch"] = tuple(chosen)
    return RobotSettings(**fields)
