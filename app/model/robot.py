"""Robot geometry and limits, read from the URDF: the single source of truth.

A leg is three revolute joints on the way from the base link to a foot point: a hip rolling about
the body's ±x axis, then a shoulder and a knee pitching about parallel axes perpendicular to it,
with any fixed offsets (and fixed joints) between them: a lateral hip offset, a thigh offset
along the roll axis, a knee offset along x, a foot offset. Axis signs may differ per leg and the
zero pose need not be the leg hanging straight down. Each leg's parameters are read from the
URDF's joint origins (rotated ones composed), axes and foot point, at the zero pose, in Trotter's
body frame (x forward, y left, z up, origin at the base link's origin; ``base_rotation`` turns the
URDF base frame into it), as ``(4, ...)`` arrays in ``LEGS`` order (``LegGeometry``).

The paper's robot (Fig. 2, equations (1)-(7)) is the special case ``PaperLayout``: each hip at
(±b, ±w, -h) rolling about +x on the left and -x on the right, the shoulder pitching about -y at
L1 below it, the knee about -y at L2 below that, the foot L3 below the knee, all legs alike.
Such a robot keeps the paper's numbers and the paper's fast IK (``app.model.kinematics``).

A robot folder is ``robot.json`` plus the URDF it names::

    {"name": ..., "urdf": "robot.urdf", "servo": {...},
     "base_link": "base_link",   # default: the URDF's root link
     "forward": "+x",            # which base-link axis points forward: +x, -x, +y, -y
     "joint_map": {"LF_hip": "<urdf joint>", ...},             # default: our names
     "feet": {"LF": {"link": "<urdf link>", "xyz_m": [x, y, z], "radius_m": r}, ...},
                                 # default: LF_foot, its origin, a point foot (radius 0)
     "knee_branch": {"LF": 1, ...},                             # default: chosen to stand
     "default_gait": {"stride_m": 0.05, ...}}   # GaitParams fields (app.planning.default_gait)

A foot is a point fixed to its link (``radius_m`` 0 or left out: the built-in robot's) or a
sphere: ``xyz_m`` is then the sphere's centre and ``radius_m`` its radius. Planning is about the
foot's *contact point*: the point the plan puts on the ground. For a sphere that is its centre
less one radius straight down in the body frame (which the plan keeps level), so it is where the
sphere touches flat ground whatever the foot link's tilt; for a point foot it is the point.
``app.model.kinematics`` solves and reports contact points (``Robot.foot_contact_offset_m``).

Everything optional may be left out. A URDF or setting that does not describe such a robot is
refused with one line naming the joint, link or field (``RobotModelError``).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cache, cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from app.core.errors import UserError
from app.model.urdf_joints import (
    JointTree,
    MalformedXmlError,
    UrdfJoint,
    UrdfReadError,
    joint_tree_of,
    read_joint_tree,
)

if TYPE_CHECKING:
    import yourdfpy

LEGS: tuple[str, ...] = ("LF", "RF", "RH", "LH")
JOINTS: tuple[str, ...] = ("hip", "shoulder", "knee")
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{joint}" for leg in LEGS for joint in JOINTS)
# Sign of the hip position along x (front +1) and y (left +1), per leg in LEGS order.
LEG_SIGN_X = np.array([1.0, 1.0, -1.0, -1.0])
LEG_SIGN_Y = np.array([1.0, -1.0, -1.0, 1.0])

# Which base-link axis points forward (z is up): the turn from the URDF base frame to the body's.
FORWARD_ROTATIONS: dict[str, np.ndarray] = {
    "+x": np.eye(3),
    "-x": np.diag([-1.0, -1.0, 1.0]),
    "+y": np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
    "-y": np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
}

_TOL_M = 1e-9
# Joint axes this close (rad) to the ideal directions are taken as ideal: URDFs in the wild write
# π/2 as 1.5708 or 1.57. Within it the model's feet stay within AXIS_TOLERANCE_RAD · leg length
# of the URDF's; ``Robot.axis_error_rad`` says how far off the worst axis was.
AXIS_TOLERANCE_RAD = 1e-3
# A link shorter than this (m) has no direction: the thigh and the shank need a length.
_MIN_LINK_M = 1e-6
# The stance the knee branch is chosen for: the foot below the shoulder axis, this far from the
# leg's shortest to its longest reach (thigh ± shank).
STANCE_EXTENSION = 0.8
# A stance joint angle this far (rad) inside its limits counts as a comfortable fit.
_STANCE_MARGIN_RAD = 0.1
# A foot sphere this big (m) or bigger is a typing error, not a foot.
_MAX_FOOT_RADIUS_M = 0.5


class RobotModelError(UserError, ValueError):
    """The URDF or robot settings do not describe a robot Trotter can plan for."""


def _package_assets() -> Path:
    package = Path(__file__).resolve().parents[1]
    bundled = package / "_assets"
    return bundled if bundled.is_dir() else package.parent / "assets"


ASSETS_DIR = _package_assets()
DEFAULT_ROBOT_DIR = ASSETS_DIR / "robots" / "little_quadruped"


@dataclass(frozen=True)
class ServoSpec:
    """The hobby servo model a robot uses (from the robot folder's ``robot.json``).

    The physics check (``app.physics``) models the servo as a DC motor behind a proportional
    position loop: the drive torque is ``stiffness · error`` clipped to the stall torque, less the
    back-EMF damping ``damping · speed``, so the unloaded servo tops out at ``top_speed_rad_s``.
    """

    name: str
    seconds_per_60deg: float  # datasheet no-load speed
    stall_torque_nm: float  # datasheet stall torque
    full_torque_error_deg: float = 5.0  # position error at which the drive saturates (deg)
    armature_kg_m2: float = 0.0  # motor rotor inertia reflected through the gearbox (kg·m²)
    damping_nm_s_per_rad: float | None = None  # None: stall torque / top speed (back-EMF)
    source: str = ""  # where the figures come from

    @property
    def top_speed_rad_s(self) -> float:
        return float(np.pi / 3.0 / self.seconds_per_60deg)

    @property
    def stiffness_nm_per_rad(self) -> float:
        return float(self.stall_torque_nm / np.radians(self.full_torque_error_deg))

    @property
    def effective_damping_nm_s_per_rad(self) -> float:
        if self.damping_nm_s_per_rad is not None:
            return float(self.damping_nm_s_per_rad)
        return self.stall_torque_nm / self.top_speed_rad_s


@dataclass(frozen=True)
class PaperLayout:
    """The paper's numbers (Fig. 2): hip offsets b, w, h and link lengths L1-L3 (m)."""

    b_m: float
    w_m: float
    h_m: float
    l1_m: float
    l2_m: float
    l3_m: float


@dataclass(frozen=True, eq=False)
class LegGeometry:
    """Each leg at the zero pose in the body frame, ``(4, ...)`` arrays in ``LEGS`` order.

    The hip joint turns the leg about the line through ``hip_m`` along ``hip_axis_sign · x``; the
    shoulder and the knee turn it about lines along ``pitch_axis`` (ñ) through the shoulder and
    the knee. ñ is chosen (of ± the shoulder axis) so that a positive turn about it moves a foot
    below the shoulder forward; ``plane_up`` = ñ × x completes the leg plane (x, plane_up), which
    points up when ñ is -y. The URDF's own axes are ``shoulder_axis_sign · ñ`` and
    ``knee_axis_sign · ñ``, so a joint's URDF angle is its sign times the turn about x or ñ.
    """

    hip_m: np.ndarray  # (4, 3) origin of the hip joint
    hip_axis_sign: np.ndarray  # (4,) the hip joint's axis is this times +x
    pitch_axis: np.ndarray  # (4, 3) ñ, unit, perpendicular to x
    shoulder_axis_sign: np.ndarray  # (4,)
    knee_axis_sign: np.ndarray  # (4,)
    shoulder_offset_m: np.ndarray  # (4, 3) hip joint origin -> shoulder joint origin
    thigh_m: np.ndarray  # (4, 3) shoulder joint origin -> knee joint origin
    shank_m: np.ndarray  # (4, 3) knee joint origin -> foot point

    @cached_property
    def plane_up(self) -> np.ndarray:
        """(4, 3) ñ × x: the leg plane's second axis."""
        return np.cross(self.pitch_axis, [1.0, 0.0, 0.0])

    def _along(self, vectors: np.ndarray) -> np.ndarray:
        """(4, 3) of (x, plane_up, ñ) components of (4, 3) body-frame vectors."""
        return np.stack(
            [
                vectors[:, 0],
                np.sum(vectors * self.plane_up, axis=-1),
                np.sum(vectors * self.pitch_axis, axis=-1),
            ],
            axis=-1,
        )

    @cached_property
    def shoulder_plane(self) -> np.ndarray:
        """(4, 3) the shoulder offset as (x, plane_up, ñ) components."""
        return self._along(self.shoulder_offset_m)

    @cached_property
    def thigh_plane(self) -> np.ndarray:
        """(4, 3) the thigh as (x, plane_up, ñ) components: its turn about ñ acts on the first
        two as a complex number x + i·up."""
        return self._along(self.thigh_m)

    @cached_property
    def shank_plane(self) -> np.ndarray:
        """(4, 3) the shank as (x, plane_up, ñ) components."""
        return self._along(self.shank_m)

    @cached_property
    def lateral_offset_m(self) -> np.ndarray:
        """(4,) ℓ: the foot's constant distance along ñ from the hip roll axis (hip offset, thigh
        and foot offsets along the pitch axis); 0 for the paper's leg."""
        return self.shoulder_plane[:, 2] + self.thigh_plane[:, 2] + self.shank_plane[:, 2]

    @cached_property
    def thigh_length_m(self) -> np.ndarray:
        """(4,) shoulder-to-knee distance in the leg plane (the paper's L2)."""
        return np.hypot(self.thigh_plane[:, 0], self.thigh_plane[:, 1])

    @cached_property
    def shank_length_m(self) -> np.ndarray:
        """(4,) knee-to-foot distance in the leg plane (the paper's L3)."""
        return np.hypot(self.shank_plane[:, 0], self.shank_plane[:, 1])

    @cached_property
    def knee_bend_at_zero_rad(self) -> np.ndarray:
        """(4,) δ: the shank's angle from the thigh's line about ñ at the zero pose (0 straight)."""
        thigh = self.thigh_plane[:, 0] + 1j * self.thigh_plane[:, 1]
        shank = self.shank_plane[:, 0] + 1j * self.shank_plane[:, 1]
        return np.angle(shank * np.conj(thigh))

    @cached_property
    def stance_anchor_m(self) -> np.ndarray:
        """(4, 3) where each foot stands and steps about: under the shoulder axis (its x), at the
        foot's y with the leg plane rolled upright, level with the hip roll axis (z). For the
        paper's leg it is the hip position (±b, ±w, -h)."""
        anchor = self.hip_m.copy()
        anchor[:, 0] += self.shoulder_plane[:, 0]
        anchor[:, 1] -= self.lateral_offset_m  # upright, ñ is -y
        return anchor

    @cached_property
    def stance_depth_m(self) -> np.ndarray:
        """(4,) how far below the hip roll axis the foot stands in the default stance: the
        shoulder's depth plus ``STANCE_EXTENSION`` of the way from the leg's shortest to its
        longest reach."""
        inner = np.abs(self.thigh_length_m - self.shank_length_m)
        outer = self.thigh_length_m + self.shank_length_m
        return -self.shoulder_plane[:, 1] + inner + STANCE_EXTENSION * (outer - inner)

    def zero_pose_points_m(self) -> np.ndarray:
        """(4, 4, 3) hip, shoulder, knee and foot at the zero pose, body frame."""
        shoulder = self.hip_m + self.shoulder_offset_m
        knee = shoulder + self.thigh_m
        return np.stack([self.hip_m, shoulder, knee, knee + self.shank_m], axis=1)


@dataclass(frozen=True, eq=False)
class Robot:
    """A quadruped Trotter can plan for: leg geometry (m), joint limits (rad), servo, and how its
    parts are named in its URDF. Compared by identity."""

    name: str
    urdf_path: Path
    legs: LegGeometry
    joint_lower_rad: np.ndarray  # (4, 3) in LEGS x JOINTS order, the URDF's own zero and sign
    joint_upper_rad: np.ndarray  # (4, 3)
    servo: ServoSpec
    urdf_joint_names: tuple[str, ...]  # (12,) the URDF's name of each of JOINT_NAMES
    base_link: str
    base_rotation: np.ndarray  # (3, 3) body frame <- URDF base link frame
    root_in_body: np.ndarray  # (4, 4) pose of the URDF's root link in the body frame
    foot_links: tuple[str, ...]  # (4,) the link each foot point is fixed to
    foot_points_m: np.ndarray  # (4, 3) the foot point in its link's frame (a sphere's centre)
    knee_branch: np.ndarray  # (4,) ±1: the default knee branch (see app.model.kinematics)
    paper: PaperLayout | None = None  # the paper's numbers, when the robot has its layout
    axis_error_rad: float = 0.0  # how far the worst URDF axis was from its ideal direction
    # robot.json's "default_gait": GaitParams fields (read by app.planning.default_gait); None: none
    # kept. A plain dict, so the robot pickles into the tuner's worker processes; never changed.
    default_gait: Mapping[str, Any] | None = None
    foot_radius_m: np.ndarray = field(default_factory=lambda: np.zeros(4))  # (4,) 0: a point

    @cached_property
    def foot_contact_offset_m(self) -> np.ndarray:
        """(4, 3) from each foot point to its contact point, body frame: one radius straight
        down (zero for a point foot)."""
        offset = np.zeros((4, 3))
        offset[:, 2] = -self.foot_radius_m
        return offset

    @property
    def sphere_feet(self) -> bool:
        """True if any foot is a sphere (its contact point is not fixed to its link)."""
        return bool(np.any(self.foot_radius_m))

    @cached_property
    def hip_positions_m(self) -> np.ndarray:
        """(4, 3) hip-roll axis origins in the body frame."""
        if self.paper is not None:
            p = self.paper
            return np.stack([LEG_SIGN_X * p.b_m, LEG_SIGN_Y * p.w_m, np.full(4, -p.h_m)], axis=-1)
        return self.legs.hip_m.copy()

    @cached_property
    def stance_anchor_m(self) -> np.ndarray:
        """(4, 3) the point each foot steps about (x, y; z is the hip roll axis's): for the paper's
        layout exactly the hip positions."""
        if self.paper is not None:
            return self.hip_positions_m
        return self.legs.stance_anchor_m

    @property
    def default_body_height_m(self) -> float:
        """A body height the legs stand comfortably at (the knee branch is chosen for it)."""
        depth = self.legs.stance_depth_m - self.legs.hip_m[:, 2]
        if self.sphere_feet:
            depth = depth + self.foot_radius_m  # the ground is one radius below the centre
        return float(np.min(depth))

    def _paper_number(self, key: str) -> float:
        if self.paper is None:
            raise AttributeError(f"robot {self.name} does not have the paper's layout: no {key}")
        return getattr(self.paper, key)

    @property
    def b_m(self) -> float:
        """The paper's b: hip offset along x (paper layout only)."""
        return self._paper_number("b_m")

    @property
    def w_m(self) -> float:
        """The paper's w: hip offset along y (paper layout only)."""
        return self._paper_number("w_m")

    @property
    def h_m(self) -> float:
        """The paper's h: hip offset below the body centre (paper layout only)."""
        return self._paper_number("h_m")

    @property
    def l1_m(self) -> float:
        """The paper's L1: hip roll axis to shoulder pitch axis (paper layout only)."""
        return self._paper_number("l1_m")

    @property
    def l2_m(self) -> float:
        """The paper's L2: the thigh (paper layout only)."""
        return self._paper_number("l2_m")

    @property
    def l3_m(self) -> float:
        """The paper's L3: the shank (paper layout only)."""
        return self._paper_number("l3_m")

    @property
    def max_joint_speed_rad_s(self) -> float:
        return self.servo.top_speed_rad_s

    @property
    def joint_names(self) -> list[str]:
        """Trotter's joint names in LEGS x JOINTS order: LF_hip, LF_shoulder, LF_knee, RF_hip..."""
        return list(JOINT_NAMES)

    @property
    def joint_map(self) -> dict[str, str]:
        """Our joint name -> the URDF's joint name."""
        return dict(zip(JOINT_NAMES, self.urdf_joint_names, strict=True))

    def limits_dict(self) -> dict[str, dict[str, float]]:
        return {
            f"{leg}_{joint}": {
                "lower_rad": float(self.joint_lower_rad[i, j]),
                "upper_rad": float(self.joint_upper_rad[i, j]),
            }
            for i, leg in enumerate(LEGS)
            for j, joint in enumerate(JOINTS)
        }

    def legs_dict(self) -> dict[str, dict[str, Any]]:
        """Per leg, at the zero pose in the body frame: joint positions, link vectors, the URDF's
        joint axes, the foot and the default knee branch."""
        g = self.legs
        points = g.zero_pose_points_m()
        x_axis = np.array([1.0, 0.0, 0.0])
        out: dict[str, dict[str, Any]] = {}
        for i, leg in enumerate(LEGS):
            out[leg] = {
                "hip_m": points[i, 0].tolist(),
                "shoulder_m": points[i, 1].tolist(),
                "knee_m": points[i, 2].tolist(),
                "foot_m": points[i, 3].tolist(),
                "shoulder_offset_m": g.shoulder_offset_m[i].tolist(),
                "thigh_m": g.thigh_m[i].tolist(),
                "shank_m": g.shank_m[i].tolist(),
                "hip_axis": (g.hip_axis_sign[i] * x_axis).tolist(),
                "shoulder_axis": (g.shoulder_axis_sign[i] * g.pitch_axis[i]).tolist(),
                "knee_axis": (g.knee_axis_sign[i] * g.pitch_axis[i]).tolist(),
                "foot_link": self.foot_links[i],
                "foot_xyz_m": self.foot_points_m[i].tolist(),
                "foot_radius_m": float(self.foot_radius_m[i]),
                "knee_branch": int(self.knee_branch[i]),
            }
        return out

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {"name": self.name, "layout": "general"}
        if self.paper is not None:
            data["layout"] = "paper"
            data.update(
                b_m=self.paper.b_m,
                w_m=self.paper.w_m,
                h_m=self.paper.h_m,
                l1_m=self.paper.l1_m,
                l2_m=self.paper.l2_m,
                l3_m=self.paper.l3_m,
            )
        data.update(
            joint_limits=self.limits_dict(),
            servo_top_speed_rad_s=self.max_joint_speed_rad_s,
            joint_map=self.joint_map,
            base_link=self.base_link,
            base_rotation=self.base_rotation.tolist(),
            leg_geometry=self.legs_dict(),
        )
        return data


# --- reading the URDF ------------------------------------------------------------------------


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


def _origin(joint: UrdfJoint) -> np.ndarray:
    return np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=float)


def _unit_axis(joint: UrdfJoint) -> np.ndarray:
    axis = np.asarray(joint.axis, dtype=float)
    norm = float(np.linalg.norm(axis))
    if not (norm > 1e-9 and np.isfinite(norm)):
        raise RobotModelError(f"joint {joint.name}: axis {axis.tolist()} has no direction")
    return axis / norm


def _revolute_limits(joint: UrdfJoint) -> tuple[float, float]:
    if joint.type != "revolute":
        raise RobotModelError(
            f"joint {joint.name}: type {joint.type!r} should be revolute (with limits)"
        )
    if joint.limit is None or joint.limit.lower is None or joint.limit.upper is None:
        raise RobotModelError(f"joint {joint.name}: needs <limit lower=... upper=...>")
    lower, upper = float(joint.limit.lower), float(joint.limit.upper)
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


def _path_down(urdf: JointTree, top: str | None, bottom: str) -> list[UrdfJoint] | None:
    """The joints from link ``top`` down to link ``bottom`` in that order; None if ``bottom`` is
    not below ``top``."""
    parent_joint = {joint.child: joint for joint in urdf.joints}
    chain: list[UrdfJoint] = []
    link = bottom
    while link != top:
        joint = parent_joint.get(link)
        if joint is None or len(chain) > len(parent_joint):  # the root, or a cycle
            return None
        chain.append(joint)
        link = joint.parent
    chain.reverse()
    return chain


def _leg_chain(urdf: JointTree, base_link: str, foot_link: str, leg: str) -> list[UrdfJoint]:
    """The joints from ``base_link`` down to the foot link, in that order."""
    if foot_link not in urdf.link_names:
        raise RobotModelError(
            f"link {foot_link}: missing from the URDF (robot.json feet.{leg}.link names the foot)"
        )
    chain = _path_down(urdf, base_link, foot_link)
    if chain is None:
        raise RobotModelError(f"link {foot_link}: not below the base link {base_link}")
    return chain


def _read_leg(
    urdf: JointTree,
    settings: RobotSettings,
    base_link: str,
    rotation: np.ndarray,
    leg_index: int,
) -> _LegReading:
    leg = LEGS[leg_index]
    names = settings.joint_map[3 * leg_index : 3 * leg_index + 3]
    joints = []
    for name in names:
        joint = urdf.joint_map.get(name)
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


def _paper_layout(
    legs: LegGeometry, rotation: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> PaperLayout | None:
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
    return PaperLayout(*(float(v) for v in values[0]))


def geometry_from_urdf(urdf: JointTree, settings: RobotSettings | None = None) -> dict:
    """Read every leg from the URDF, check it fits Trotter's leg, and give the ``Robot`` fields
    that come from the URDF (all but name, path, servo and knee branch)."""
    settings = settings or RobotSettings()
    base_link = settings.base_link or urdf.base_link
    if base_link not in urdf.link_names:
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
    for joint in urdf.joints:
        if joint.type != "fixed" and joint.name not in leg_joints:
            raise RobotModelError(
                f"joint {joint.name}: moves but is not one of the 12 leg joints; Trotter drives "
                "exactly a hip, a shoulder and a knee per leg"
            )

    # The URDF's root in the body frame: the fixed chain from the root down to the base link.
    root_to_base = np.eye(4)
    for joint in _path_down(urdf, urdf.base_link, base_link) or []:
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
        "paper": _paper_layout(legs, rotation, lower, upper),
        "axis_error_rad": axis_error,
    }


class _HeldLog(logging.Handler):
    def __init__(self) -> None:
        super().__init__()
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


def load_urdf(urdf_path: Path) -> yourdfpy.URDF:
    """Read a URDF with yourdfpy (no meshes): links, inertials and the scene graph, for the
    physics model. Importing yourdfpy imports trimesh, scipy and networkx, seconds on a small
    machine, so it happens here; planning reads only the joints (``load_joint_tree``)."""
    import yourdfpy

    # yourdfpy logs a malformed file's XML error, then "Using different parsing approach.":
    # held here, the XML error becomes the one line of the RobotModelError.
    logger = logging.getLogger("yourdfpy")
    held, propagate = _HeldLog(), logger.propagate
    logger.addHandler(held)
    logger.propagate = False
    try:
        return yourdfpy.URDF.load(str(urdf_path), load_meshes=False, build_scene_graph=True)
    except Exception as exc:
        reason = held.messages[0] if held.messages else str(exc)
        raise RobotModelError(f"{urdf_path.name}: cannot read the URDF ({reason})") from exc
    finally:
        logger.removeHandler(held)
        logger.propagate = propagate


def load_joint_tree(urdf_path: Path) -> JointTree:
    """The URDF's joints and link names, all that planning needs, read without yourdfpy
    (``app.model.urdf_joints``); a file that is not well-formed XML goes to yourdfpy, which reads
    what can be recovered of it or says where it broke."""
    try:
        return read_joint_tree(urdf_path)
    except MalformedXmlError:
        pass
    except Exception as exc:
        raise RobotModelError(f"{urdf_path.name}: cannot read the URDF ({exc})") from exc
    urdf = load_urdf(urdf_path)  # a RobotModelError naming the XML error if nothing is recovered
    try:
        return joint_tree_of(urdf)
    except UrdfReadError as exc:
        raise RobotModelError(f"{urdf_path.name}: cannot read the URDF ({exc})") from exc


# --- robot.json ---------------------------------------------------------------------------------

# Optional servo settings: absent or null means the ServoSpec default.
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


def _servo_spec(settings: dict, path: Path) -> ServoSpec:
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


def _object(settings: dict, key: str, path: Path) -> dict | None:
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

    joint_map = _object(settings, "joint_map", path)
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

    feet = _object(settings, "feet", path)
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

    branches = _object(settings, "knee_branch", path)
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


def _stance_angles(robot: Robot, branch: float | np.ndarray) -> np.ndarray:
    """(4, 3) URDF joint angles of the default stance on a knee branch (±1, or (4,) per leg;
    NaN for a leg that cannot reach it): the leg's closed form for this one target, the foot
    straight below the shoulder axis with the leg plane upright. ``app.model.kinematics`` solves any
    target the same way; the robot model sits below it, so it cannot call it."""
    g = robot.legs
    height = robot.default_body_height_m
    # The target about the hip: along x, and in the (up, ñ) plane as a complex number.
    across = g.stance_anchor_m - g.hip_m
    across[:, 2] = -height - g.hip_m[:, 2]
    if robot.sphere_feet:
        across[:, 2] += robot.foot_radius_m  # the foot point is the sphere's centre
    about_roll = np.sum(across * g.plane_up, axis=-1) + 1j * np.sum(across * g.pitch_axis, axis=-1)
    lateral = g.lateral_offset_m
    with np.errstate(invalid="ignore"):
        height_in_plane = -np.sqrt(np.abs(about_roll) ** 2 - lateral**2)  # the foot below
        hip = np.angle(about_roll * np.conj(height_in_plane + 1j * lateral))
        target = (across[:, 0] - g.shoulder_plane[:, 0]) + 1j * (
            height_in_plane - g.shoulder_plane[:, 1]
        )
        k, f = g.thigh_length_m, g.shank_length_m
        bend = branch * np.arccos((np.abs(target) ** 2 - k**2 - f**2) / (2 * k * f))
    knee = bend - g.knee_bend_at_zero_rad
    thigh = g.thigh_plane[:, 0] + 1j * g.thigh_plane[:, 1]
    shank = g.shank_plane[:, 0] + 1j * g.shank_plane[:, 1]
    shoulder = np.angle(target) - np.angle(thigh + shank * np.exp(1j * knee))
    signs = np.stack([g.hip_axis_sign, g.shoulder_axis_sign, g.knee_axis_sign], axis=-1)
    angles = np.stack([hip, shoulder, knee], axis=-1) * signs
    centre = 0.5 * (robot.joint_lower_rad + robot.joint_upper_rad)
    return centre + np.angle(np.exp(1j * (angles - centre)))  # into [centre - π, centre + π]


def _choose_knee_branch(robot: Robot, requested: tuple[int | None, ...]) -> np.ndarray:
    """Per leg, the requested branch, else the one whose stance (feet under ``stance_anchor_m``,
    the body at ``default_body_height_m``) fits the joint limits: +1 if it fits with a margin,
    else -1 if that does, else whichever fits at all, +1 first."""
    fits_with_margin, fits = [], []
    for branch in (1.0, -1.0):
        angles = _stance_angles(robot, branch)
        margin = np.minimum(angles - robot.joint_lower_rad, robot.joint_upper_rad - angles).min(
            axis=-1
        )
        fits.append(margin >= 0.0)  # False for NaN: out of reach
        fits_with_margin.append(margin >= _STANCE_MARGIN_RAD)
    automatic = np.select(
        [fits_with_margin[0], fits_with_margin[1], fits[0], fits[1]], [1.0, -1.0, 1.0, -1.0], 1.0
    )
    return np.array([automatic[i] if b is None else float(b) for i, b in enumerate(requested)])


def load_robot(robot_dir: Path | str = DEFAULT_ROBOT_DIR) -> Robot:
    """Load a robot folder: ``robot.json`` (servo, URDF file name, how to read it) and its URDF."""
    robot_dir = Path(robot_dir)
    settings_path = robot_dir / "robot.json"
    try:
        settings = json.loads(settings_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise RobotModelError(f"{settings_path}: cannot read robot settings ({exc})") from exc
    if not isinstance(settings, dict):
        raise RobotModelError(f"{settings_path.name}: robot settings must be a JSON object")
    urdf_name = settings.get("urdf", "robot.urdf")
    if not isinstance(urdf_name, str):
        raise RobotModelError(f"{settings_path.name}: urdf must be a file name, not {urdf_name!r}")
    urdf_path = robot_dir / urdf_name
    urdf = load_joint_tree(urdf_path)
    servo = _servo_spec(settings, settings_path)
    reading = robot_settings(settings, settings_path)
    default_gait = _object(settings, "default_gait", settings_path)
    robot = Robot(
        name=str(settings.get("name", urdf.name)),
        urdf_path=urdf_path,
        servo=servo,
        knee_branch=np.ones(4),
        default_gait=default_gait,
        **geometry_from_urdf(urdf, reading),
    )
    branch = _choose_knee_branch(robot, reading.knee_branch)
    if np.array_equal(branch, robot.knee_branch):
        return robot
    return replace(robot, knee_branch=branch)


@cache
def default_robot() -> Robot:
    return load_robot(DEFAULT_ROBOT_DIR)
