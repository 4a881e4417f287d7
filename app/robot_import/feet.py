"""Find each leg's foot: the contact sphere at the end of its last link.

Every imported foot is a sphere (``app.model.robot``: the foot point is its centre, and the plan
puts its lowest point on the ground, straight below the centre, whatever the link's tilt). In order:
1. ``foot_link_sphere``: a foot link (a fixed child of the last link, such as a toe or
   Unitree's ``FL_foot``) with a collision sphere: that sphere;
2. ``foot_link_geometry`` / ``foot_link``: such a foot link without a sphere: the lowest point
   of its other collision (else visual) shapes, else its origin;
3. ``collision_sphere``: the last link's collision sphere;
4. ``collision_geometry`` / ``visual_geometry``: the lowest point of the last link's other
   collision (else visual) shapes.
"Lowest" is along the base frame's -z with every joint at zero (of several spheres, the one
reaching lowest). Where the URDF has no sphere (2 and 4), the importer adds a
``FOOT_SPHERE_RADIUS_M`` one (``shape_edits``) whose lowest point is the point found, at the
zero pose.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import trimesh

from app.model.urdf_tree import Geometry, UrdfTree
from app.robot_import.errors import RobotImportError
from app.robot_import.names import words

_FOOT_WORDS = {"foot", "toe", "tip", "contact", "paw", "feet", "end", "ee"}
_DOWN = np.array([0.0, 0.0, -1.0])
# The contact sphere added to a foot that has none (m).
FOOT_SPHERE_RADIUS_M = 0.008


@dataclass(frozen=True)
class FootPoint:
    """A leg's foot: its contact sphere, in the frame of the link it is fixed to."""

    link: str
    xyz_m: tuple[float, float, float]  # the sphere's centre, in the link's frame
    source: str
    sphere_radius_m: float
    sphere_in_urdf: bool  # False: the importer adds the sphere

    def contact_base_m(self, pose: np.ndarray) -> np.ndarray:
        """The sphere's lowest point in the base frame, the link at ``pose`` (base frame)."""
        centre = pose[:3, :3] @ np.asarray(self.xyz_m) + pose[:3, 3]
        return centre + self.sphere_radius_m * _DOWN


def _fixed_subtree(tree: UrdfTree, link: str) -> list[str]:
    found: list[str] = []
    stack = [link]
    while stack:
        for joint in tree.child_joints[stack.pop()]:
            if joint.type == "fixed":
                found.append(joint.child)
                stack.append(joint.child)
    return found


def _foot_link(tree: UrdfTree, last: str, poses: Mapping[str, np.ndarray]) -> str | None:
    candidates = _fixed_subtree(tree, last)
    if not candidates:
        return None
    leaves = [name for name in candidates if not tree.child_joints[name]]
    named = [name for name in candidates if _FOOT_WORDS & set(words(name))]
    pool = [n for n in named if n in leaves] or named or leaves or candidates
    origin = poses[last][:3, 3]
    return max(pool, key=lambda name: float(np.linalg.norm(poses[name][:3, 3] - origin)))


def _lowest_sphere(
    link: str, shapes: tuple[Geometry, ...], pose: np.ndarray
) -> tuple[np.ndarray, float] | None:
    """The centre (link frame) and radius of the collision sphere reaching lowest."""
    best = None
    for shape in shapes:
        if shape.kind != "sphere":
            continue
        radius = shape.size_m[0]
        centre = shape.origin[:3, 3]
        height = float((pose[:3, :3] @ centre + pose[:3, 3])[2]) - radius
        if best is None or height < best[0]:
            best = (height, centre, radius)
    return None if best is None else (best[1], best[2])


def _added_sphere(link: str, point: np.ndarray, pose: np.ndarray, source: str) -> FootPoint:
    """The contact sphere the importer adds, its lowest point at ``point`` (link frame)."""
    up_local = -(pose[:3, :3].T @ _DOWN)
    centre = np.asarray(point, dtype=float) + FOOT_SPHERE_RADIUS_M * up_local
    return FootPoint(link, _xyz(centre), source, FOOT_SPHERE_RADIUS_M, False)


def _lowest_vertex(
    shapes: tuple[Geometry, ...],
    pose: np.ndarray,
    mesh_of: Callable[[Geometry], trimesh.Trimesh | None],
) -> np.ndarray | None:
    points = []
    for shape in shapes:
        mesh = mesh_of(shape)
        if mesh is not None and len(mesh.vertices):
            points.append(np.asarray(mesh.vertices))
    if not points:
        return None
    local = np.concatenate(points)
    heights = local @ pose[:3, :3].T[:, 2] + pose[2, 3]
    return local[int(np.argmin(heights))]


def find_foot(
    tree: UrdfTree,
    leg: str,
    last_link: str,
    poses: Mapping[str, np.ndarray],
    mesh_of: Callable[[Geometry], trimesh.Trimesh | None],
) -> FootPoint:
    """The foot point of the leg ending in ``last_link`` (see the module docstring)."""
    foot = _foot_link(tree, last_link, poses)
    if foot is not None:
        sphere = _lowest_sphere(foot, tree.links[foot].collisions, poses[foot])
        if sphere is not None:
            return FootPoint(foot, _xyz(sphere[0]), "foot_link_sphere", sphere[1], True)
        foot_link = tree.links[foot]
        for found in (foot_link.collisions, foot_link.visuals):
            point = _lowest_vertex(found, poses[foot], mesh_of)
            if point is not None:
                return _added_sphere(foot, point, poses[foot], "foot_link_geometry")
        return _added_sphere(foot, np.zeros(3), poses[foot], "foot_link")
    link = tree.links[last_link]
    sphere = _lowest_sphere(last_link, link.collisions, poses[last_link])
    if sphere is not None:
        return FootPoint(last_link, _xyz(sphere[0]), "collision_sphere", sphere[1], True)
    for shapes, source in (
        (link.collisions, "collision_geometry"),
        (link.visuals, "visual_geometry"),
    ):
        point = _lowest_vertex(shapes, poses[last_link], mesh_of)
        if point is not None:
            return _added_sphere(last_link, point, poses[last_link], source)
    raise RobotImportError(
        f"leg {leg}: no foot point: link {last_link} has no fixed foot link (such as a toe), "
        "no collision sphere and no geometry to find its lowest point"
    )


def _xyz(point: np.ndarray) -> tuple[float, float, float]:
    return (float(point[0]), float(point[1]), float(point[2]))
