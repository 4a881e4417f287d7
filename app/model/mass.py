"""The robot's mass model from its URDF: link masses lumped per leg segment, the centre of mass.

Every URDF link's mass sits at its inertial origin; each leg is posed by its joint angles through
the URDF's own joint chain, so the body-frame centre of mass at joint angles q is

    c(q) = (m_body·c_body + Σ m_k·(p_k(q) + R_k(q)·c_k)) / M,

summed from the foot up per leg (``MassModel.com_body_m``). The body sway of
``app.planning.sway`` and the servo strength check (``app.servo.strength``) use it.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np

from app.model.errors import RobotModelError
from app.model.geometry import JOINTS, LEGS, Robot
from app.model.urdf_loading import load_urdf_tree
from app.model.urdf_tree import Joint, UrdfTree


def _rodrigues_basis(axes: np.ndarray) -> np.ndarray:
    """(..., 3, 3, 3): (I, K, K²) of unit axes (..., 3), K the cross-product matrix."""
    x, y, z = axes[..., 0], axes[..., 1], axes[..., 2]
    zero = np.zeros_like(x)
    k = np.stack(
        [
            np.stack([zero, -z, y], axis=-1),
            np.stack([z, zero, -x], axis=-1),
            np.stack([-y, x, zero], axis=-1),
        ],
        axis=-2,
    )
    eye = np.broadcast_to(np.eye(3), k.shape)
    return np.stack([eye, k, k @ k], axis=-3)


@dataclass(frozen=True, eq=False)
class MassModel:
    """The robot's masses from its URDF, lumped per leg segment, for the CoM at any leg pose.

    Segment j of leg i is everything that turns with joint j and not with a later joint of that
    leg: the links from the joint's child link down to the next leg joint. Every pose is in the
    body frame of ``app.model.robot`` (the base link's frame).
    """

    total_mass_kg: float
    body_moment_kg_m: np.ndarray  # (3,) mass × CoM of everything rigid with the base
    segment_mass_kg: np.ndarray  # (4, 3)
    segment_moment_kg_m: np.ndarray  # (4, 3, 3) mass × CoM, in the segment's own frame
    # Segment j's frame = segment j-1's frame (the body for the hip) · (joint_offset_m,
    # joint_rotation) · Rot(joint_axis, q_j), the URDF chain between the two joints composed.
    joint_offset_m: np.ndarray  # (4, 3, 3)
    joint_rotation: np.ndarray  # (4, 3, 3, 3)
    joint_axis: np.ndarray  # (4, 3, 3) unit, in the joint's child frame

    @cached_property
    def _turn_basis(self) -> np.ndarray:
        """(4, 3, 9, 3): per leg and joint, A·Rot(q)·v = [v, sin q·v, (1 - cos q)·v] times this
        (9 x 3) matrix, from Rodrigues' Rot = I + sin q·K + (1 - cos q)·K²."""
        basis = self.joint_rotation[:, :, None] @ _rodrigues_basis(self.joint_axis)
        return np.ascontiguousarray(np.swapaxes(basis, -1, -2).reshape(4, 3, 9, 3))

    @cached_property
    def _carried_offset(self) -> np.ndarray:
        """(4, 3, 3) M_j·o_j: the first moment joint j's offset adds for the mass it carries."""
        distal = np.cumsum(self.segment_mass_kg[:, ::-1], axis=1)[:, ::-1]
        return distal[..., None] * self.joint_offset_m

    def com_body_m(self, angles_rad: np.ndarray) -> np.ndarray:
        """(..., 3) the whole robot's CoM in the body frame, for joint angles (..., 4, 3).

        Summed from the foot up: W_j = M_j·o_j + A_j·Rot_j(q_j)·(moment_j + W_j+1) is the first
        moment of segments j.. in segment j-1's frame, so the legs' total is Σ W_0. The legs run
        along the first axis, so each joint is four (n x 9)·(9 x 3) matrix products.
        """
        q = np.asarray(angles_rad, dtype=float)
        lead = q.shape[:-2]
        q = q.reshape(-1, 4, 3).transpose(1, 0, 2)  # (4, n, 3)
        sin, one_minus_cos = np.sin(q), 1.0 - np.cos(q)
        stacked = np.empty((4, q.shape[1], 9))
        moment = np.zeros(q.shape)
        for j in (2, 1, 0):
            inner = np.add(moment, self.segment_moment_kg_m[:, None, j], out=stacked[..., :3])
            np.multiply(inner, sin[:, :, j, None], out=stacked[..., 3:6])
            np.multiply(inner, one_minus_cos[:, :, j, None], out=stacked[..., 6:])
            moment = stacked @ self._turn_basis[:, j]
            moment += self._carried_offset[:, None, j]
        com = (self.body_moment_kg_m + moment.sum(axis=0)) / self.total_mass_kg
        return com.reshape(*lead, 3)


@dataclass(frozen=True)
class LinkMass:
    """A URDF link's ``<inertial>``: its mass and its centre of mass in the link frame."""

    mass_kg: float
    com_m: np.ndarray  # (3,) the inertial origin's xyz


def _joint_transform(joint: Joint) -> np.ndarray:
    return np.asarray(joint.origin, dtype=float)


def mass_model_from_urdf(
    joints: Sequence[Joint],
    link_masses: dict[str, LinkMass],
    joint_names: Sequence[Sequence[str]],
    base_link: str,
    body_from_base: np.ndarray | None = None,
) -> MassModel:
    """Lump the links' masses onto the leg segments of ``joint_names`` ((4, 3) URDF names).

    ``joints`` are the URDF's joints (``app.model.urdf_tree``); joints outside the legs are
    taken at 0; ``body_from_base`` (4, 4) places the base link in the body frame (identity: the base
    link's frame is the body frame).
    """
    joint_map = {joint.name: joint for joint in joints}
    parent_joint = {joint.child: joint for joint in joints}
    leg_joint = {
        name: (i, j) for i, names in enumerate(joint_names) for j, name in enumerate(names)
    }
    for name in leg_joint:
        if name not in joint_map:
            raise RobotModelError(f"joint {name}: missing from the URDF")

    pose: dict[str, np.ndarray] = {}  # every link in the root's frame, all joints at 0

    def pose_of(link: str) -> np.ndarray:
        if link not in pose:
            joint = parent_joint.get(link)
            pose[link] = (
                np.eye(4) if joint is None else pose_of(joint.parent) @ _joint_transform(joint)
            )
        return pose[link]

    def segment_of(link: str) -> tuple[int, int] | None:
        """The last leg joint on the way from the base (or root) to ``link``, if any."""
        while link in parent_joint:
            joint = parent_joint[link]
            if joint.name in leg_joint:
                return leg_joint[joint.name]
            link = joint.parent
        return None

    base_frame = pose_of(base_link)
    body = np.eye(4) if body_from_base is None else np.asarray(body_from_base, dtype=float)
    to_body = body @ np.linalg.inv(base_frame)

    frame_in_root = np.empty((4, 3, 4, 4))
    offset = np.zeros((4, 3, 3))
    rotation = np.zeros((4, 3, 3, 3))
    axis = np.zeros((4, 3, 3))
    for name, (i, j) in leg_joint.items():
        joint = joint_map[name]
        if joint.type not in ("revolute", "continuous"):
            raise RobotModelError(f"joint {name}: a leg joint must turn (revolute)")
        frame_in_root[i, j] = pose_of(joint.child)
        previous = segment_of(joint.parent)
        if previous != ((i, j - 1) if j else None):
            raise RobotModelError(
                f"joint {name}: the leg chain should be {LEGS[i]} "
                + " -> ".join(JOINTS)
                + " from the base link"
            )
        before = np.linalg.inv(to_body) if j == 0 else frame_in_root[i, j - 1]
        relative = np.linalg.solve(before, frame_in_root[i, j])
        offset[i, j], rotation[i, j] = relative[:3, 3], relative[:3, :3]
        axis[i, j] = joint.axis  # a unit vector: the reader normalises a moving joint's axis

    total = 0.0
    body_moment = np.zeros(3)
    segment_mass = np.zeros((4, 3))
    segment_moment = np.zeros((4, 3, 3))
    for link, inertial in link_masses.items():
        if not inertial.mass_kg > 0:
            continue
        com_in_root = pose_of(link) @ np.append(inertial.com_m, 1.0)
        total += inertial.mass_kg
        segment = segment_of(link)
        if segment is None:
            body_moment += inertial.mass_kg * (to_body @ com_in_root)[:3]
        else:
            i, j = segment
            local = np.linalg.solve(frame_in_root[i, j], com_in_root)
            segment_mass[i, j] += inertial.mass_kg
            segment_moment[i, j] += inertial.mass_kg * local[:3]
    if total <= 0:
        raise RobotModelError("no link of the URDF has a mass, so there is no centre of mass")
    return MassModel(
        total_mass_kg=total,
        body_moment_kg_m=body_moment,
        segment_mass_kg=segment_mass,
        segment_moment_kg_m=segment_moment,
        joint_offset_m=offset,
        joint_rotation=rotation,
        joint_axis=axis,
    )


def link_masses(tree: UrdfTree) -> dict[str, LinkMass]:
    """Every link's ``<inertial>`` mass and the xyz of its origin (a link without one is left
    out; a missing ``<mass>`` is 0)."""
    return {
        name: LinkMass(link.inertial.mass_kg, link.inertial.origin[:3, 3].copy())
        for name, link in tree.links.items()
        if link.inertial is not None
    }


def read_link_masses(urdf_path: Path) -> dict[str, LinkMass]:
    """Every link's ``<inertial>`` mass and origin, read without yourdfpy (planning stays light;
    ``app.model.urdf_loading.load_urdf_tree``)."""
    return link_masses(load_urdf_tree(urdf_path))


@lru_cache(maxsize=16)
def _cached_mass_model(
    urdf_path: Path,
    _stamp: tuple[int, int],
    joint_names: tuple[tuple[str, ...], ...],
    base_link: str,
    base_rotation: tuple[float, ...],
) -> MassModel:
    body_from_base = np.eye(4)
    body_from_base[:3, :3] = np.reshape(base_rotation, (3, 3))
    tree = load_urdf_tree(urdf_path)
    return mass_model_from_urdf(
        tuple(tree.joints.values()),
        link_masses(tree),
        joint_names,
        base_link,
        body_from_base,
    )


def robot_mass_model(robot: Robot) -> MassModel:
    """The mass model of ``robot``'s URDF through its joint map, read once per file version."""
    path = Path(robot.urdf_path)
    try:
        stat = os.stat(path)
        stamp = (stat.st_mtime_ns, stat.st_size)
    except OSError:
        stamp = (-1, -1)
    names = tuple(tuple(robot.urdf_joint_names[3 * i : 3 * i + 3]) for i in range(len(LEGS)))
    rotation = tuple(float(v) for v in np.asarray(robot.base_rotation).reshape(9))
    return _cached_mass_model(path, stamp, names, robot.base_link, rotation)
