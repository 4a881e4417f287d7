"""Synthetic quadruped URDFs in the styles real robots use, for tests.

``QuadrupedSpec`` describes a robot in Trotter's body frame at its zero pose (hip positions,
offsets, link vectors, axis signs, the knee's bend at zero); ``write_robot`` turns it into a URDF
written the way a given description package would write it (joint and link names, the base
frame's heading, rotated joint frames, fixed mount and toe links) plus the ``robot.json`` that
says how to read it. The ground truth of every test is yourdfpy's FK of the written URDF, never
the spec, so the factory need not agree with Trotter's model, only describe a valid robot.

Styles:
- ``ours``: LF_hip / LF_shoulder / LF_knee, LF_foot_joint to the link LF_foot (no joint map);
- ``unitree``: FL_hip_joint / FL_thigh_joint / FL_calf_joint, a fixed FL_foot_fixed to FL_foot,
  a massless root link ``base`` above the ``trunk``, every axis along +x / +y;
- ``anymal``: lf_haa / lf_hfe / lf_kfe, links LF_HIP ... LF_FOOT;
- ``spot``: front_left_shoulder / front_left_leg / front_left_foot (the knee) and a fixed toe
  link, the foot point an offset in it, a fixed mount link between the base and each hip.
"""

from __future__ import annotations

import json
import math
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from app.model.robot import DEFAULT_ROBOT_DIR, FORWARD_ROTATIONS, LEG_SIGN_X, LEG_SIGN_Y, LEGS

STYLE_LEGS = {
    "ours": ("LF", "RF", "RH", "LH"),
    "unitree": ("FL", "FR", "RR", "RL"),
    "anymal": ("lf", "rf", "rh", "lh"),
    "spot": ("front_left", "front_right", "rear_right", "rear_left"),
}


@dataclass(frozen=True)
class QuadrupedSpec:
    """A quadruped in Trotter's body frame at its zero pose (m, rad)."""

    style: str = "ours"
    name: str = "synthetic"
    forward: str = "+x"  # which base-link axis points forward in the URDF
    hip_x_m: float = 0.12
    hip_y_m: float = 0.05
    hip_z_m: float = 0.0
    shoulder_out_m: float = 0.0  # lateral hip offset: the shoulder this far outward of the hip
    shoulder_forward_m: float = 0.0  # thigh offset along the roll axis
    shoulder_drop_m: float = 0.0  # the shoulder this far below the hip roll axis
    thigh_m: float = 0.1
    shank_m: float = 0.1
    knee_forward_m: float = 0.0  # knee offset along x from the thigh's line
    foot_out_m: float = 0.0  # the foot this far outward of the knee
    thigh_at_zero_rad: float = 0.0  # the thigh's angle from straight down at zero (+: forward)
    knee_at_zero_rad: float = 0.0  # the knee's bend at zero (+: the shank turned forward)
    # URDF axis signs: the hip's against +x (None: +x on the left, -x on the right, the paper's),
    # the shoulder's and the knee's against -y.
    hip_axis: float | None = None
    shoulder_axis: float = 1.0
    knee_axis: float = 1.0
    flip_right_axes: bool = False  # negate every axis of the right legs
    hind_knees_forward: bool = False  # hind legs bend their knee forward (φ < 0)
    rotated_frames_seed: int | None = None  # random rotations of the joint frames
    mount_links: bool = False  # a fixed mount link between the base and each hip
    toe_xyz_m: tuple[float, float, float] | None = None  # a toe link at this offset
    stance_knee_rad: float = 1.2  # |knee bend| the joint limits are centred about
    hip_limit_rad: float = 0.7
    extra: dict = field(default_factory=dict)  # robot.json fields to add or override


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _rpy(rotation: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (fixed axes x, y, z) of a rotation matrix."""
    pitch = math.asin(max(-1.0, min(1.0, -rotation[2, 0])))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(rotation[2, 1], rotation[2, 2])
        yaw = math.atan2(rotation[1, 0], rotation[0, 0])
    else:  # gimbal lock: put it all in yaw
        roll = 0.0
        yaw = math.atan2(-rotation[0, 1], rotation[1, 1])
    return roll, pitch, yaw


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _turn_forward(angle: float) -> np.ndarray:
    """(0, 0, -1) turned by ``angle`` about -y: forward for a positive angle."""
    return np.array([math.sin(angle), 0.0, -math.cos(angle)])


def _names(style: str, prefix: str) -> dict[str, str]:
    if style == "ours":
        return {
            "hip": f"{prefix}_hip",
            "shoulder": f"{prefix}_shoulder",
            "knee": f"{prefix}_knee",
            "foot_joint": f"{prefix}_foot_joint",
            "hip_link": f"{prefix}_hip_link",
            "thigh_link": f"{prefix}_thigh",
            "shank_link": f"{prefix}_shank",
            "foot_link": f"{prefix}_foot",
        }
    if style == "unitree":
        return {
            "hip": f"{prefix}_hip_joint",
            "shoulder": f"{prefix}_thigh_joint",
            "knee": f"{prefix}_calf_joint",
            "foot_joint": f"{prefix}_foot_fixed",
            "hip_link": f"{prefix}_hip",
            "thigh_link": f"{prefix}_thigh",
            "shank_link": f"{prefix}_calf",
            "foot_link": f"{prefix}_foot",
        }
    if style == "anymal":
        upper = prefix.upper()
        return {
            "hip": f"{prefix}_haa",
            "shoulder": f"{prefix}_hfe",
            "knee": f"{prefix}_kfe",
            "foot_joint": f"{prefix}_shank_fixed_foot",
            "hip_link": f"{upper}_HIP",
            "thigh_link": f"{upper}_THIGH",
            "shank_link": f"{upper}_SHANK",
            "foot_link": f"{upper}_FOOT",
        }
    if style == "spot":
        return {
            "hip": f"{prefix}_shoulder",
            "shoulder": f"{prefix}_leg",
            "knee": f"{prefix}_foot",
            "foot_joint": f"{prefix}_toe",
            "hip_link": f"{prefix}_shoulder_link",
            "thigh_link": f"{prefix}_leg_link",
            "shank_link": f"{prefix}_foot_link",
            "foot_link": f"{prefix}_toe_link",
        }
    raise ValueError(f"unknown style {style!r}")


def _box_inertial(link: ET.Element, mass: float, size: tuple[float, float, float]) -> None:
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(mass))
    a, b, c = size
    ET.SubElement(
        inertial,
        "inertia",
        ixx=repr(mass * (b * b + c * c) / 12),
        iyy=repr(mass * (a * a + c * c) / 12),
        izz=repr(mass * (a * a + b * b) / 12),
        ixy="0",
        ixz="0",
        iyz="0",
    )


def _link(robot: ET.Element, name: str, mass: float | None, box=(0.02, 0.02, 0.02)) -> ET.Element:
    link = ET.SubElement(robot, "link", name=name)
    if mass is not None:
        _box_inertial(link, mass, box)
    return link


def _joint(
    robot: ET.Element,
    name: str,
    kind: str,
    parent: str,
    child: str,
    origin: np.ndarray,
    axis: np.ndarray | None = None,
    limits: tuple[float, float] | None = None,
) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type=kind)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    ET.SubElement(joint, "origin", xyz=_fmt(origin[:3, 3]), rpy=_fmt(_rpy(origin[:3, :3])))
    if axis is not None:
        ET.SubElement(joint, "axis", xyz=_fmt(axis))
    if limits is not None:
        ET.SubElement(
            joint,
            "limit",
            lower=repr(limits[0]),
            upper=repr(limits[1]),
            effort="2.0",
            velocity="7.0",
        )


def _pose(rotation: np.ndarray, position: np.ndarray) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = position
    return pose


def _sorted(a: float, b: float) -> tuple[float, float]:
    return (a, b) if a < b else (b, a)


def quadruped_urdf(spec: QuadrupedSpec) -> tuple[str, dict]:
    """The URDF text of ``spec`` and the robot.json fields that say how to read it."""
    rng = np.random.default_rng(spec.rotated_frames_seed)
    rotate = spec.rotated_frames_seed is not None
    body_from_base = FORWARD_ROTATIONS[spec.forward]
    robot = ET.Element("robot", name=spec.name)

    if spec.style == "unitree":
        root, base = "base", "trunk"
        _link(robot, root, None)  # a massless root, as Unitree's descriptions have
        _joint(robot, "floating_base", "fixed", root, base, np.eye(4))
    else:
        root = base = "base_link" if spec.style in ("ours", "spot") else "base"
    base_link = _link(robot, base, 1.0, (0.3, 0.15, 0.06))
    collision = ET.SubElement(base_link, "collision")
    ET.SubElement(collision, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(ET.SubElement(collision, "geometry"), "box", size="0.3 0.15 0.06")

    joint_map: dict[str, str] = {}
    feet: dict[str, dict] = {}
    for i, leg in enumerate(LEGS):
        sx, sy = LEG_SIGN_X[i], LEG_SIGN_Y[i]
        names = _names(spec.style, STYLE_LEGS[spec.style][i])
        right = sy < 0
        flip = -1.0 if (spec.flip_right_axes and right) else 1.0
        hind_forward = spec.hind_knees_forward and sx < 0
        bend_zero = -spec.knee_at_zero_rad if hind_forward else spec.knee_at_zero_rad
        thigh_zero = -spec.thigh_at_zero_rad if hind_forward else spec.thigh_at_zero_rad

        # Body-frame points and axes at the zero pose.
        hip = np.array([sx * spec.hip_x_m, sy * spec.hip_y_m, spec.hip_z_m])
        shoulder = hip + np.array(
            [spec.shoulder_forward_m, sy * spec.shoulder_out_m, -spec.shoulder_drop_m]
        )
        knee = (
            shoulder
            + spec.thigh_m * _turn_forward(thigh_zero)
            + np.array([spec.knee_forward_m, 0, 0])
        )
        foot = (
            knee
            + spec.shank_m * _turn_forward(thigh_zero + bend_zero)
            + np.array([0, sy * spec.foot_out_m, 0])
        )
        hip_sign = (sy if spec.hip_axis is None else spec.hip_axis) * flip
        hip_axis = hip_sign * np.array([1.0, 0.0, 0.0])
        shoulder_axis = spec.shoulder_axis * flip * np.array([0.0, -1.0, 0.0])
        knee_axis = spec.knee_axis * flip * np.array([0.0, -1.0, 0.0])

        # Limits: the hip about upright; the shoulder and the knee about a stance with the knee
        # bent by stance_knee_rad (backward, or forward on forward-bending hind legs).
        stance_bend = -spec.stance_knee_rad if hind_forward else spec.stance_knee_rad
        bend_range = (0.1, 2.6) if stance_bend > 0 else (-2.6, -0.1)
        stance_thigh = -stance_bend / 2.0
        s_sign, k_sign = spec.shoulder_axis * flip, spec.knee_axis * flip
        shoulder_limits = _sorted(
            s_sign * (stance_thigh - 1.4 - thigh_zero), s_sign * (stance_thigh + 1.4 - thigh_zero)
        )
        knee_limits = _sorted(
            k_sign * (bend_range[0] - bend_zero), k_sign * (bend_range[1] - bend_zero)
        )
        hip_limits = (-spec.hip_limit_rad, spec.hip_limit_rad)

        # Frames: each joint's frame at zero, in the body frame (rotated if asked).
        frames = [_rotation(rng) if rotate else np.eye(3) for _ in range(4)]
        base_pose = _pose(body_from_base, np.zeros(3))
        poses = [_pose(frames[k], point) for k, point in enumerate((hip, shoulder, knee, foot))]

        parent_link, parent_pose = base, base_pose
        if spec.mount_links:
            mount = f"{names['hip_link']}_mount"
            mount_pose = _pose(frames[0] if rotate else np.eye(3), hip + np.array([0.0, 0.0, 0.01]))
            _link(robot, mount, 0.01)
            _joint(
                robot,
                f"{mount}_joint",
                "fixed",
                parent_link,
                mount,
                np.linalg.inv(parent_pose) @ mount_pose,
            )
            parent_link, parent_pose = mount, mount_pose
        chain = (
            ("hip", "hip_link", hip_axis, hip_limits, 0.08),
            ("shoulder", "thigh_link", shoulder_axis, shoulder_limits, 0.1),
            ("knee", "shank_link", knee_axis, knee_limits, 0.03),
        )
        for k, (role, link_key, axis, limits, mass) in enumerate(chain):
            pose = poses[k]
            _link(robot, names[link_key], mass)
            _joint(
                robot,
                names[role],
                "revolute",
                parent_link,
                names[link_key],
                np.linalg.inv(parent_pose) @ pose,
                axis=pose[:3, :3].T @ axis,
                limits=limits,
            )
            joint_map[f"{leg}_{role}"] = names[role]
            parent_link, parent_pose = names[link_key], pose

        foot_pose = poses[3]
        toe_xyz = np.zeros(3)
        if spec.toe_xyz_m is not None:
            toe_xyz = np.asarray(spec.toe_xyz_m, dtype=float)
            foot_pose = _pose(frames[3], foot - frames[3] @ toe_xyz)
        foot_link = _link(robot, names["foot_link"], 0.005)
        collision = ET.SubElement(foot_link, "collision")
        ET.SubElement(collision, "origin", xyz=_fmt(toe_xyz), rpy="0 0 0")
        ET.SubElement(ET.SubElement(collision, "geometry"), "sphere", radius="0.01")
        _joint(
            robot,
            names["foot_joint"],
            "fixed",
            parent_link,
            names["foot_link"],
            np.linalg.inv(parent_pose) @ foot_pose,
        )
        feet[leg] = {"link": names["foot_link"], "xyz_m": toe_xyz.tolist()}

    settings: dict = {"name": spec.name, "urdf": "robot.urdf"}
    if spec.forward != "+x":
        settings["forward"] = spec.forward
    if spec.style == "unitree":
        settings["base_link"] = base
    if spec.style != "ours":
        settings["joint_map"] = joint_map
    if spec.style != "ours" or spec.toe_xyz_m is not None:
        settings["feet"] = feet
    settings.update(spec.extra)
    ET.indent(robot)
    return ET.tostring(robot, encoding="unicode"), settings


def write_robot(folder: Path, spec: QuadrupedSpec) -> Path:
    """Write ``spec`` as a robot folder (robot.urdf, robot.json with the default servo, the default
    servo map) and return the folder."""
    folder.mkdir(parents=True, exist_ok=True)
    text, settings = quadruped_urdf(spec)
    (folder / "robot.urdf").write_text(text)
    default = json.loads((DEFAULT_ROBOT_DIR / "robot.json").read_text())
    (folder / "robot.json").write_text(
        json.dumps({**settings, "servo": default["servo"]}, indent=1)
    )
    shutil.copy(DEFAULT_ROBOT_DIR / "servo_map.json", folder / "servo_map.json")
    return folder


# The synthetic robots every general test runs on, by name.
SYNTHETIC_ROBOTS: dict[str, QuadrupedSpec] = {
    # Unitree-like: hip axes all +x, pitch axes all +y, a lateral hip offset, knees that bend only
    # to negative angles, a massless root above the trunk.
    "unitree": QuadrupedSpec(
        style="unitree",
        name="unitree_like",
        hip_x_m=0.18,
        hip_y_m=0.047,
        shoulder_out_m=0.08,
        thigh_m=0.2,
        shank_m=0.2,
        hip_axis=1.0,
        shoulder_axis=-1.0,
        knee_axis=-1.0,
        hip_limit_rad=0.8,
    ),
    # ANYmal-like: the base frame faces -x, the right legs' axes flipped, frames rotated, the
    # hind knees bend forward, knee offsets along x and a thigh offset along the roll axis.
    "anymal": QuadrupedSpec(
        style="anymal",
        name="anymal_like",
        forward="-x",
        hip_x_m=0.25,
        hip_y_m=0.1,
        shoulder_out_m=0.06,
        shoulder_forward_m=0.03,
        shoulder_drop_m=0.01,
        thigh_m=0.25,
        shank_m=0.3,
        knee_forward_m=0.02,
        foot_out_m=-0.01,
        flip_right_axes=True,
        hind_knees_forward=True,
        rotated_frames_seed=12,
    ),
    # SpotMicro-like: knees bent at zero (a non-zero zero pose), the base frame's +y forward,
    # fixed mount links, a fixed toe link holding the foot point at an offset.
    "spot": QuadrupedSpec(
        style="spot",
        name="spot_like",
        forward="+y",
        hip_x_m=0.1,
        hip_y_m=0.04,
        shoulder_out_m=0.05,
        thigh_m=0.11,
        shank_m=0.12,
        thigh_at_zero_rad=-0.6,
        knee_at_zero_rad=1.2,
        knee_axis=-1.0,
        mount_links=True,
        toe_xyz_m=(0.0, 0.0, -0.01),
        rotated_frames_seed=5,
    ),
    # Our names with every offset at once, rotated frames, no joint map (robot.json defaults).
    "ours": QuadrupedSpec(
        style="ours",
        name="offset_ours",
        hip_x_m=0.1,
        hip_y_m=0.05,
        hip_z_m=-0.01,
        shoulder_out_m=0.03,
        shoulder_drop_m=0.015,
        thigh_m=0.09,
        shank_m=0.1,
        knee_forward_m=-0.01,
        knee_at_zero_rad=-1.6,  # the knee window reaches past π: [1.7, 4.2] rad
        rotated_frames_seed=3,
    ),
}


def spec_named(name: str, **changes) -> QuadrupedSpec:
    return replace(SYNTHETIC_ROBOTS[name], **changes)


def yourdfpy_feet(urdf, robot, angles_rad: np.ndarray) -> np.ndarray:
    """(n, 4, 3) the feet in Trotter's body frame by yourdfpy's FK of the URDF, for URDF joint
    angles (n, 4, 3) in Trotter's joint order (mapped through ``robot.joint_map``): the foot
    point, less one radius straight down for a sphere foot (its contact point)."""
    angles = np.asarray(angles_rad, dtype=float).reshape(-1, 4, 3)
    feet = np.empty(angles.shape)
    for k, q in enumerate(angles):
        urdf.update_cfg(dict(zip(robot.urdf_joint_names, q.reshape(12).tolist(), strict=True)))
        for i in range(4):
            link = urdf.get_transform(frame_to=robot.foot_links[i], frame_from=urdf.base_link)
            point = robot.root_in_body @ link @ np.append(robot.foot_points_m[i], 1.0)
            feet[k, i] = point[:3] + robot.foot_contact_offset_m[i]
    return feet


def knee_bend_rad(angles_rad: np.ndarray, robot) -> np.ndarray:
    """(..., 4) the knee's bend φ in (-π, π] from the thigh's line (the sign is the branch)."""
    q = np.asarray(angles_rad, dtype=float)
    bend = q[..., 2] * robot.legs.knee_axis_sign + robot.legs.knee_bend_at_zero_rad
    return np.angle(np.exp(1j * bend))
