"""The state of one import: the parsed tree, its base and zero-pose link poses, the mesh
resolver, the legs' hips and feet once found, and the warnings so far; plus the shapes of a
link (its own, or a stand-in) that masses and missing meshes need."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from app.model.urdf_tree import Geometry, UrdfTree
from app.robot_import.feet import FootPoint
from app.robot_import.geometry import (
    Shape,
    base_stand_in,
    link_stand_in,
    place_mesh,
    primitive_mesh,
    read_mesh_file,
    shin_stand_in,
    sphere_shape,
)
from app.robot_import.legs import choose_base, link_poses
from app.robot_import.mesh_paths import MeshResolver


class ImportContext:
    """One import in progress; ``hips`` and ``feet`` are set once the legs are found."""

    def __init__(self, tree: UrdfTree, resolver: MeshResolver):
        self.tree = tree
        self.resolver = resolver
        self.warnings: list[str] = []
        self.base = choose_base(tree)
        self.poses = link_poses(tree, self.base)
        self.hips = np.zeros((4, 3))  # base frame, LEGS order
        self.feet: dict[str, FootPoint] = {}
        self._mesh_files: dict[Path, trimesh.Trimesh | None] = {}

    def mesh_of(self, shape: Geometry) -> trimesh.Trimesh | None:
        """A shape as a mesh in its link's frame; None for a mesh file that is not found."""
        if shape.kind != "mesh":
            return primitive_mesh(shape.kind, shape.size_m, shape.origin)
        path = self.resolver.resolve(shape.filename) if shape.filename else None
        if path is None:
            return None
        if path not in self._mesh_files:  # links often share a file: read it once
            self._mesh_files[path] = read_mesh_file(path)
        mesh = self._mesh_files[path]
        return None if mesh is None else place_mesh(mesh, shape.scale, shape.origin)

    def child_points(self, link: str) -> list[np.ndarray]:
        """The origins of the link's child joints, in its frame."""
        return [joint.origin[:3, 3] for joint in self.tree.child_joints[link]]

    def stand_in(self, link: str) -> Shape:
        """A box for the base; a foot's contact sphere for a foot link fixed to its leg; a
        cylinder ending at the foot's sphere, half its radius wide, for the link carrying one;
        else a cylinder to the link's child joints (see ``geometry``)."""
        if link == self.base:
            return base_stand_in(self.hips)
        if link not in self.poses:  # above the base: an empty root such as "world"
            return link_stand_in([])
        to_link = np.linalg.inv(self.poses[link])
        for foot in self.feet.values():
            if foot.link == link and self.is_fixed_foot_link(link):
                return sphere_shape(np.asarray(foot.xyz_m), foot.sphere_radius_m)
            if foot.link == link or self._is_below(foot.link, link):
                T = to_link @ self.poses[foot.link]
                centre = T[:3, :3] @ np.asarray(foot.xyz_m) + T[:3, 3]
                return shin_stand_in(centre, foot.sphere_radius_m)
        return link_stand_in(self.child_points(link))

    def is_fixed_foot_link(self, link: str) -> bool:
        """Whether a foot sits on ``link`` and ``link`` hangs from its leg by a fixed joint
        (a toe or Unitree's ``FL_foot``): the contact sphere is all of it."""
        joint = self.tree.parent_joint.get(link)
        return (
            joint is not None
            and not joint.moves
            and any(foot.link == link for foot in self.feet.values())
        )

    def _is_below(self, link: str, ancestor: str) -> bool:
        """Whether ``link`` hangs from ``ancestor`` through fixed joints only."""
        while link in self.tree.parent_joint:
            joint = self.tree.parent_joint[link]
            if joint.moves:
                return False
            link = joint.parent
            if link == ancestor:
                return True
        return False

    def geometry_points(self, link: str) -> tuple[np.ndarray | None, str]:
        """The vertices of the link's collision shapes, else its visual ones, and which."""
        node = self.tree.links[link]
        for shapes, what in ((node.collisions, "collision"), (node.visuals, "visual")):
            meshes = [m for m in (self.mesh_of(s) for s in shapes) if m is not None]
            if meshes:
                return np.concatenate([np.asarray(m.vertices) for m in meshes]), what
        return None, ""
