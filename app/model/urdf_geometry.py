"""Each leg read from the URDF's joint tree: offsets, axes and limits at the zero pose.

``geometry_from_urdf`` follows every leg's joint chain from the base link to its foot link
(``app.model.urdf_tree``), composes the fixed transforms between the hip, shoulder and knee
joints, turns them into the body frame (``robot.json``'s ``forward``) and checks that the leg is
Trotter's (``app.model.geometry``): a hip rolling about x, a shoulder and a knee pitching about
one sideways axis. It recognises the paper's layout (Li et al. 2011, Fig. 2), whose legs the
paper's IK (5)-(7) then solves. A URDF that does not describe such a robot is refused with one
line naming the joint or link (``RobotModelError``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.model.errors import RobotModelError
from app.model.geometry import JOINTS, LEG_SIGN_X, LEG_SIGN_Y, LEGS, LegGeometry, PaperDimensions
from app.model.settings_json import FORWARD_ROTATIONS, RobotSettings
from app.model.urdf_tree import Joint, UrdfTree

_TOL_M = 1e-9
# Joint axes this close (rad) to the ideal directions are taken as ideal: URDFs in the wild write
# π/2 as 1.5708 or 1.57. Within it the model's feet stay within AXIS_TOLERANCE_RAD · leg length
# of the URDF's; ``Robot.axis_error_rad`` says how far off the worst axis was.
AXIS_TOLERANCE_RAD = 1e-3
# A link shorter than this (m) has no direction: the thigh and the shank need a length.
_MIN_LINK_M = 1e-6


def _origin(joint: Joint) -> np.ndarray:
    return np.asarray(joint.origin, dtype=float)


def _unit_axis(joint: Joint) -> np.ndarray:
    """The joint's axis, a unit vector (the reader makes a moving joint's one, refuses zero)."""
    axis = np.asarray(joint.axis, dtype=float)
    norm = float(np.linalg.norm(axis))
    if not (norm > 1e-9 and np.isfinite(norm)):
        raise RobotModelError(f"joint {joint.name}: axis {axis.tolist()} has no direction")
    return axis


def _revolute_limits(joint: Joint) -> tuple[float, float]:
    if joint.type != "revolute":
        raise RobotModelError(
            f"joint {joint.name}: type {joint.type!r} should be revolute (with limits)"
        )
    if joint.lower is None or joint.upper is None:
        raise RobotModelError(f"joint {joint.name}: needs <limit lower=... upper=...>")
    lower, upper = float(joint.lower), float(joint.upper)
    if not lower < upper:
        raise RobotModelError(f"joint {joint.name}: limit lower {lower} is not below upper {upper}")
    if upper - lower > 2.0 * math.pi + 1e-9:
        raise RobotModelError(f"joint {joint.name}: its limits span more than a full turn")
    return lower, upper


def _angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) between unit vectors, accurate near 0."""
    return float(math.atan2(np.linalg.norm(np.cross(a, b)), float(np.dot(a, b))))


@dataclass(frozen=True)
class _LegReading:
    """One leg as read from the URDF: body-frame offsets and axes at the zero pose."""

    hip_m: np.ndarray  # the hip joint's origin
    shoulder_offset_m: np.ndarray  # hip joint origin -> shoulder joint origin
    thigh_m: np.ndarray  # shoulder joint origin -> knee joint origin
    shank_m: np.ndarray  # knee joint origin -> foot point
    hip_axis: np.ndarray
    shoulder_axis: np.ndarray
    knee_axis: np.ndarray
    lower_rad: tuple[float, float, float]
    upper_rad: tuple[float, float, float]


def _path_down(urdf: UrdfTree, top: str | None, bottom: str) -> list[Joint] | None:
    """The joints from link ``top`` down to link ``bottom`` in that order; None if ``bottom`` is
    not below ``top``."""
    parent_joint = urdf.parent_joint
    chain: list[Joint] = []
    link = bottom
    while link != top:
        joint = parent_joint.get(link)
        if joint is None or len(chain) > len(parent_joint):  # the root, or a cycle
            return None
        chain.append(joint)
        link = joint.parent
    chain.reverse()
    return chain


def _leg_chain(urdf: UrdfTree, base_link: str, foot_link: str, leg: str) -> list[Joint]:
    """The joints from ``base_link`` down to the foot link, in that order."""
    if foot_link not in urdf.links:
        raise RobotModelError(
            f"link {foot_link}: missing from the URDF (robot.json feet.{leg}.link names the foot)"
        )
    chain = _path_down(urdf, base_link, foot_link)
    if chain is None:
        raise RobotModelError(f"link {foot_link}: not below the base link {base_link}")
    return chain


def _read_leg(
    urdf: UrdfTree,
    settings: RobotSettings,
    base_link: str,
    rotation: np.ndarray,
    leg_index: int,
) -> _LegReading:
    leg = LEGS[leg_index]
    names = settings.joint_map[3 * leg_index : 3 * leg_index + 3]
    joints = []
    for name in names:
        joint = urdf.joints.get(name)
        if joint is None:
            raise RobotModelError(f"joint {name}: missing from the URDF")
        joints.append(joint)
    limits = [_revolute_limits(joint) for joint in joints]

    foot_link = settings.foot_links[leg_index]
    chain = _leg_chain(urdf, base_link, foot_link, leg)
    moving = [joint for joint in chain if joint.type != "fixed"]
    for joint, role in zip(joints, JOINTS, strict=True):
        if joint not in moving:
            raise RobotModelError(
                f"joint {joint.name}: the {leg} foot link {foot_link} is not below this {role} "
                f"joint"
            )
    for joint in moving:
        if joint.name not in names:
            raise RobotModelError(
                f"joint {joint.name}: a fourth moving joint in leg {leg} (between the base link "
                f"and the foot link {foot_link}); a leg is exactly hip, shoulder and knee"
            )
    if [joint.name for joint in moving] != list(names):
        raise RobotModelError(
            f"joint {moving[0].name}: leg {leg} must run hip, shoulder, knee from the base link "
            f"to the foot, not {', '.join(joint.name for joint in moving)}"
        )

    # The fixed transforms between the joints, all at zero: base link -> hip joint frame, hip ->
    # shoulder, shoulder -> knee, knee -> foot link. Each offset is then turned into the body
    # frame on its own (not taken as a difference of positions), so the paper's plain offsets
    # come out exactly as written in the URDF.
    segments = [np.eye(4) for _ in range(4)]
    segment = 0
    for joint in chain:
        segments[segment] = segments[segment] @ _origin(joint)
        if joint.type != "fixed":
            segment += 1
    foot = segments[3] @ np.append(np.asarray(settings.foot_points_m[leg_index], dtype=float), 1.0)
    hip, shoulder, knee = joints
    at_hip = rotation @ segments[0][:3, :3]
    at_shoulder = at_hip @ segments[1][:3, :3]
    at_knee = at_shoulder @ segments[2][:3, :3]
    return _LegReading(
        hip_m=rotation @ segments[0][:3, 3],
        shoulder_offset_m=at_hip @ segments[1][:3, 3],
        thigh_m=at_shoulder @ segments[2][:3, 3],
        shank_m=at_knee @ foot[:3],
        hip_axis=at_hip @ _unit_axis(hip),
        shoulder_axis=at_shoulder @ _unit_axis(shoulder),
        knee_axis=at_knee @ _unit_axis(knee),
        lower_rad=(limits[0][0], limits[1][0], limits[2][0]),
        upper_rad=(limits[0][1], limits[1][1], limits[2][1]),
    )


def _leg_parameters(reading: _LegReading, names: tuple[str, ...]) -> tuple[dict, float]:
    """Check one leg's axes, snap them to the ideal directions, and give its parameters."""
    hip_name, shoulder_name, knee_name = names
    x_axis = np.array([1.0, 0.0, 0.0])
    hip_sign = 1.0 if reading.hip_axis[0] >= 0 else -1.0
    hip_error = _angle_between(reading.hip_axis, hip_sign * x_axis)
    if hip_error > AXIS_TOLERANCE_RAD:
        raise RobotModelError(
            f"joint {hip_name}: axis {np.round(reading.hip_axis, 6).tolist()} (body frame) is "
            "not along the body's x axis (forward); the hip joint must roll about it"
        )
    across = reading.shoulder_axis - reading.shoulder_axis[0] * x_axis
    shoulder_error = abs(math.asin(min(1.0, abs(float(reading.shoulder_axis[0])))))
    if shoulder_error > AXIS_TOLERANCE_RAD:
        raise RobotModelError(
            f"joint {shoulder_name}: axis {np.round(reading.shoulder_axis, 6).tolist()} (body "
            f"frame) is not perpendicular to the hip's roll axis ({hip_name})"
        )
    pitch = across / np.linalg.norm(across)
    pitch[np.abs(pitch) < 1e-12] = 0.0  # exact zeros: the IK skips multiplying by them
    pitch /= np.linalg.norm(pitch)
    up = np.cross(pitch, x_axis)
    if abs(up[2]) < 1e-6:
        raise RobotModelError(
            f"joint {shoulder_name}: axis is vertical at the zero pose; roll the hip's zero so "
            "the shoulder pitches about a sideways axis"
        )
    shoulder_sign = 1.0
    if up[2] < 0:  # pick ñ so that the leg plane's second axis points up
        pitch, shoulder_sign = -pitch, -1.0
    knee_sign = 1.0 if reading.knee_axis @ pitch >= 0 else -1.0
    knee_error = _angle_between(reading.knee_axis, knee_sign * pitch)
    if knee_error > AXIS_TOLERANCE_RAD:
        raise RobotModelError(
            f"joint {knee_name}: axis {np.round(reading.knee_axis, 6).tolist()} (body frame) is "
            f"not parallel to the shoulder's ({shoulder_name})"
        )
    thigh, shank = reading.thigh_m, reading.shank_m
    for vector, what, name in ((thigh, "knee", knee_name), (shank, "foot", knee_name)):
        in_plane = vector - (vector @ pitch) * pitch
        if np.linalg.norm(in_plane) < _MIN_LINK_M:
            raise RobotModelError(
                f"joint {name}: the {what} lies on the axis before it; "
                "the thigh and the shank need a length"
            )
    return (
        {
            "hip_m": reading.hip_m,
            "hip_axis_sign": hip_sign,
            "pitch_axis": pitch,
            "shoulder_axis_sign": shoulder_sign,
            "knee_axis_sign": knee_sign,
            "shoulder_offset_m": reading.shoulder_offset_m,
            "thigh_m": thigh,
            "shank_m": shank,
        },
        max(hip_error, shoulder_error, knee_error),
    )


def _check_sides(legs: LegGeometry, joint_map: tuple[str, ...]) -> None:
    """Front legs ahead of the hind ones and left legs left of the right ones."""
    anchor = legs.hip_m + legs.shoulder_offset_m
    centre = anchor.mean(axis=0)
    for i, leg in enumerate(LEGS):
        hip = joint_map[3 * i]
        if LEG_SIGN_X[i] * (anchor[i, 0] - centre[0]) <= _TOL_M:
            where = "ahead of" if LEG_SIGN_X[i] > 0 else "behind"
            raise RobotModelError(
                f"joint {hip}: leg {leg} must be {where} the other pair of legs (x along the "
                "body's forward axis); check the joint map and robot.json forward"
            )
        if LEG_SIGN_Y[i] * (anchor[i, 1] - centre[1]) <= _TOL_M:
            side = "left" if LEG_SIGN_Y[i] > 0 else "right"
            raise RobotModelError(
                f"joint {hip}: leg {leg} must be on the {side} (y along the body's left axis); "
                "check the joint map and robot.json forward"
            )


def _paper_dimensions(
    legs: LegGeometry, rotation: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> PaperDimensions | None:
    """The paper's numbers if the legs have exactly its layout (and limits within ±π)."""
    down = np.array([0.0, 0.0, -1.0])
    if not np.array_equal(rotation, np.eye(3)):
        return None
    if not (
        np.array_equal(legs.hip_axis_sign, LEG_SIGN_Y)
        and np.allclose(legs.pitch_axis, [0.0, -1.0, 0.0], rtol=0, atol=_TOL_M)
        and np.all(legs.shoulder_axis_sign == 1.0)
        and np.all(legs.knee_axis_sign == 1.0)
        and np.all(lower >= -math.pi)
        and np.all(upper <= math.pi)
    ):
        return None
    lengths = []
    for vectors in (legs.shoulder_offset_m, legs.thigh_m, legs.shank_m):
        length = -vectors[:, 2]
        if not np.allclose(vectors, length[:, None] * down, rtol=0, atol=_TOL_M):
            return None
        lengths.append(length)
    b, w, h = LEG_SIGN_X * legs.hip_m[:, 0], LEG_SIGN_Y * legs.hip_m[:, 1], -legs.hip_m[:, 2]
    values = np.stack([b, w, h, *lengths], axis=-1)
    if not np.allclose(values, values[0], rtol=0, atol=_TOL_M) or np.any(values[0] <= 0):
        return None
    return PaperDimensions(*(float(v) for v in values[0]))


def geometry_from_urdf(urdf: UrdfTree, settings: RobotSettings | None = None) -> dict:
    """Read every leg from the URDF, check it fits Trotter's leg, and give the ``Robot`` fields
    that come from the URDF (all but name, path, servo and knee branch)."""
    settings = settings or RobotSettings()
    base_link = settings.base_link or urdf.root
    if base_link not in urdf.links:
        raise RobotModelError(f"link {base_link}: the base link is missing from the URDF")
    rotation = FORWARD_ROTATIONS[settings.forward]

    parameters: list[dict] = []
    axis_error = 0.0
    lower = np.zeros((4, 3))
    upper = np.zeros((4, 3))
    for i in range(4):
        reading = _read_leg(urdf, settings, base_link, rotation, i)
        lower[i], upper[i] = reading.lower_rad, reading.upper_rad
        leg, error = _leg_parameters(reading, settings.joint_map[3 * i : 3 * i + 3])
        parameters.append(leg)
        axis_error = max(axis_error, error)
    legs = LegGeometry(**{key: np.array([leg[key] for leg in parameters]) for key in parameters[0]})
    _check_sides(legs, settings.joint_map)

    leg_joints = set(settings.joint_map)
    for joint in urdf.joints.values():
        if joint.type != "fixed" and joint.name not in leg_joints:
            raise RobotModelError(
                f"joint {joint.name}: moves but is not one of the 12 leg joints; Trotter drives "
                "exactly a hip, a shoulder and a knee per leg"
            )

    # The URDF's root in the body frame: the fixed chain from the root down to the base link.
    root_to_base = np.eye(4)
    for joint in _path_down(urdf, urdf.root, base_link) or []:
        if joint.type != "fixed":
            raise RobotModelError(
                f"joint {joint.name}: moves between the URDF's root and the base link {base_link}"
            )
        root_to_base = root_to_base @ _origin(joint)
    body_from_base = np.eye(4)
    body_from_base[:3, :3] = rotation
    return {
        "legs": legs,
        "joint_lower_rad": lower,
        "joint_upper_rad": upper,
        "urdf_joint_names": tuple(settings.joint_map),
        "base_link": base_link,
        "base_rotation": rotation.copy(),
        "root_in_body": body_from_base @ np.linalg.inv(root_to_base),
        "foot_links": tuple(settings.foot_links),
        "foot_points_m": np.array(settings.foot_points_m, dtype=float),
        "foot_radius_m": np.array(settings.foot_radii_m, dtype=float),
        "paper": _paper_dimensions(legs, rotation, lower, upper),
        "axis_error_rad": axis_error,
    }
