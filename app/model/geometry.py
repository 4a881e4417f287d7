"""A quadruped as Trotter plans for it: leg geometry, joint limits, servo (read elsewhere).

A leg is three revolute joints on the way from the base link to a foot point: a hip rolling about
the body's ±x axis, then a shoulder and a knee pitching about parallel axes perpendicular to it,
with any fixed offsets (and fixed joints) between them: a lateral hip offset, a thigh offset
along the roll axis, a knee offset along x, a foot offset. Axis signs may differ per leg and the
zero pose need not be the leg hanging straight down. Each leg's parameters are read from the
URDF's joint origins (rotated ones composed), axes and foot point, at the zero pose, in Trotter's
body frame (x forward, y left, z up, origin at the base link's origin; ``base_rotation`` turns the
URDF base frame into it), as ``(4, ...)`` arrays in ``LEGS`` order (``LegGeometry``; read by
``app.model.urdf_geometry``).

The paper's robot (Fig. 2, equations (1)-(7)) is the special case ``PaperDimensions``: each hip at
(±b, ±w, -h) rolling about +x on the left and -x on the right, the shoulder pitching about -y at
L1 below it, the knee about -y at L2 below that, the foot L3 below the knee, all legs alike.
Such a robot keeps the paper's numbers and the paper's fast IK (``app.model.kinematics``).

A foot is a point fixed to its link (``radius_m`` 0 or left out: the built-in robot's) or a
sphere: ``xyz_m`` is then the sphere's centre and ``radius_m`` its radius. Planning is about the
foot's *contact point*: the point the plan puts on the ground. For a sphere that is its centre
less one radius straight down in the body frame (which the plan keeps level), so it is where the
sphere touches flat ground whatever the foot link's tilt; for a point foot it is the point.
``app.model.kinematics`` solves and reports contact points (``Robot.foot_contact_offset_m``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

LEGS: tuple[str, ...] = ("LF", "RF", "RH", "LH")
JOINTS: tuple[str, ...] = ("hip", "shoulder", "knee")
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{joint}" for leg in LEGS for joint in JOINTS)
# Sign of the hip position along x (front +1) and y (left +1), per leg in LEGS order.
LEG_SIGN_X = np.array([1.0, 1.0, -1.0, -1.0])
LEG_SIGN_Y = np.array([1.0, -1.0, -1.0, 1.0])
# The stance the knee branch is chosen for: the foot below the shoulder axis, this far from the
# leg's shortest to its longest reach (thigh ± shank).
STANCE_EXTENSION = 0.8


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
class PaperDimensions:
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
    paper: PaperDimensions | None = None  # the paper's numbers, when the robot has its layout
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
