"""Shapes of a link as trimesh meshes, and the stand-in shape of a link that has none.

A stand-in is a box for the base (spanning the hips) and, for any other link, a cylinder from
its origin to its farthest child joint (or foot point), sized from those offsets. Next to a foot
the contact sphere rules (``context.ImportContext.stand_in``): a foot link's stand-in is the
sphere itself, and the link carrying it gets a cylinder ending at the sphere, half its radius
wide, so no stand-in comes within half a radius of the ground the sphere stands on while the
shin points anywhere from straight down to level (``shin_stand_in``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

MAX_MESH_BYTES = 64 * 1024 * 1024
_SECTIONS = 16


@dataclass(frozen=True)
class Shape:
    """A primitive in a link frame: ``box`` (x, y, z), ``cylinder`` (radius, length) or
    ``sphere`` (radius,)."""

    kind: str
    size_m: tuple[float, ...]
    origin: np.ndarray  # 4x4, link frame; a cylinder lies along the origin's z

    def mesh(self) -> trimesh.Trimesh:
        return primitive_mesh(self.kind, self.size_m, self.origin)


def primitive_mesh(kind: str, size_m: tuple[float, ...], origin: np.ndarray) -> trimesh.Trimesh:
    if kind == "box":
        return trimesh.creation.box(extents=size_m, transform=origin)
    if kind == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size_m[0])
        return mesh.apply_transform(origin)
    if kind == "capsule":
        return trimesh.creation.capsule(
            radius=size_m[0], height=size_m[1], count=[_SECTIONS, _SECTIONS]
        ).apply_transform(origin)
    return trimesh.creation.cylinder(
        radius=size_m[0], height=size_m[1], transform=origin, sections=_SECTIONS
    )


def read_mesh_file(path: Path) -> trimesh.Trimesh | None:
    """The mesh in ``path`` (as it is in the file), or None if it cannot be read as one."""
    try:
        if path.stat().st_size > MAX_MESH_BYTES:
            return None
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception:  # any unreadable mesh file is treated as missing
        return None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.vertices) == 0:
        return None
    if not np.all(np.isfinite(mesh.vertices)):
        return None
    return mesh


def place_mesh(
    mesh: trimesh.Trimesh, scale: tuple[float, float, float], origin: np.ndarray
) -> trimesh.Trimesh:
    """A copy of a file's mesh, scaled and placed in the link frame."""
    placed = mesh.copy()
    placed.vertices = placed.vertices * np.asarray(scale)
    return placed.apply_transform(origin)


def align_z(direction: np.ndarray) -> np.ndarray:
    """A 3x3 rotation taking +z to ``direction``."""
    return trimesh.geometry.align_vectors([0.0, 0.0, 1.0], direction)[:3, :3]


def rpy_of(rotation: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw of a rotation matrix (the inverse of
    ``app.model.urdf_tree.rpy_matrix``)."""
    R = np.asarray(rotation, dtype=float)
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    if abs(R[2, 0]) < 1.0 - 1e-9:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    return roll, pitch, yaw


def base_stand_in(hips_m: np.ndarray) -> Shape:
    """A box spanning the four hips (base frame), as deep as a third of its smaller side."""
    low, high = hips_m.min(axis=0), hips_m.max(axis=0)
    extent = np.maximum(high - low, 0.02)
    depth = max(0.3 * min(extent[0], extent[1]), 0.01)
    origin = np.eye(4)
    origin[:2, 3] = (low[:2] + high[:2]) / 2.0
    return Shape("box", (float(extent[0]), float(extent[1]), float(depth)), origin)


def link_stand_in(points_m: list[np.ndarray]) -> Shape:
    """A cylinder from the link origin to its farthest point (child joints, foot)."""
    farthest = max(points_m, key=lambda p: float(np.linalg.norm(p)), default=np.zeros(3))
    length = float(np.linalg.norm(farthest))
    if length < 0.01:
        return Shape("box", (0.02, 0.02, 0.02), np.eye(4))
    return _cylinder_to(farthest, min(max(0.12 * length, 0.004), 0.03))


def sphere_shape(centre_m: np.ndarray, radius_m: float) -> Shape:
    origin = np.eye(4)
    origin[:3, 3] = centre_m
    return Shape("sphere", (float(radius_m),), origin)


def shin_stand_in(foot_centre_m: np.ndarray, foot_radius_m: float) -> Shape:
    """A cylinder from the link origin to the foot sphere's surface, at most half the sphere's
    radius wide (the sphere itself if the centre is that close to the origin).

    With the shin anywhere from straight down to level, the cylinder then stays at least half
    the radius above the sphere's lowest point: room for the contact's give in the physics
    check, where a loaded sphere sinks a few millimetres into the ground.
    """
    distance = float(np.linalg.norm(foot_centre_m))
    length = distance - foot_radius_m
    if length < 0.01:
        return sphere_shape(foot_centre_m, foot_radius_m)
    end = foot_centre_m * (length / distance)
    return _cylinder_to(end, min(max(0.12 * length, 0.004), 0.03, 0.5 * foot_radius_m))


def _cylinder_to(end_m: np.ndarray, radius_m: float) -> Shape:
    length = float(np.linalg.norm(end_m))
    axis = end_m / length
    origin = np.eye(4)
    origin[:3, :3] = align_z(-axis if axis[2] < 0 else axis)  # a cylinder has no up or down
    origin[:3, 3] = end_m / 2.0
    return Shape("cylinder", (radius_m, length), origin)
