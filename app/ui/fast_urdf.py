"""The robot drawn from its URDF: viser's ViserUrdf with a fast analytic pose update, and adding
and removing one in a scene.

viser.extras imports yourdfpy and trimesh (seconds on a small machine), so the designer imports
this module once its page is served (``app.ui.scene`` and the panels that draw a robot).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
import viser
import viser.transforms as tf
from viser.extras import ViserUrdf

from app.model.errors import RobotModelError
from app.model.geometry import LEGS, Robot
from app.ui.frame_poses import send_orientations
from app.ui.urdf_internals import read_urdf_drawing


class FastViserUrdf(ViserUrdf):
    """ViserUrdf with an analytic ``update_cfg``.

    The stock method runs yourdfpy's scene-graph FK and 16 transform look-ups per call, about
    13 ms here: too slow for 60 Hz playback. A revolute joint's child frame is its origin
    followed by a rotation about its axis, so each frame's quaternion is origin ⊗ axis-angle and
    its position never changes; only the actuated joints' quaternions are sent.

    Planning reads the URDF with lxml alone (``app.model.urdf_tree``); this is where its links
    (meshes, materials) are read, so a URDF yourdfpy cannot read is a one-line ``RobotModelError``
    here. What viser drew (its frames, meshes and model) comes from ``app.ui.urdf_internals``,
    which fails loudly if a viser upgrade moved it.
    """

    def __init__(self, target: viser.ViserServer, urdf_path: Path, **kwargs: Any) -> None:
        try:
            super().__init__(target, urdf_path, **kwargs)
        except Exception as exc:
            raise RobotModelError(f"{urdf_path.name}: cannot read the URDF ({exc})") from exc
        self.root_frame: viser.FrameHandle | None = None  # set by add_robot_urdf
        self.drawing = read_urdf_drawing(self)
        self._actuated: list[tuple[viser.SceneNodeHandle, np.ndarray, np.ndarray]] = []
        names = list(self.get_actuated_joint_names())
        by_name = self.drawing.frame_of_joint
        for name in names:
            joint = self.drawing.model.joint_map[name]
            origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=float)
            origin_wxyz = tf.SO3.from_matrix(origin[:3, :3]).wxyz
            axis = np.asarray(joint.axis, dtype=float)
            self._actuated.append((by_name[name], origin_wxyz, axis / np.linalg.norm(axis)))
        self._origin_wxyz = np.array([o for _, o, _ in self._actuated])  # (n, 4)
        self._axes = np.array([a for _, _, a in self._actuated])  # (n, 3)
        self._frames = [frame for frame, _, _ in self._actuated]
        super().update_cfg(np.zeros(len(names)))  # positions and fixed joints, once

    def leg_meshes(
        self, hip_joints: Sequence[str]
    ) -> dict[str, list[tuple[viser.SceneNodeHandle, trimesh.Trimesh]]]:
        """Each leg's visual meshes, as (scene node, geometry in its link's frame as drawn).

        A link belongs to a leg when it hangs below that leg's hip joint: ``hip_joints`` are
        their URDF names in ``LEGS`` order (``Robot.urdf_joint_names[0::3]``).
        """
        model = self.drawing.model
        leg_of_link: dict[str, str] = {}
        for leg, hip in zip(LEGS, hip_joints, strict=True):
            below = [model.joint_map[hip].child]
            while below:
                link = below.pop()
                leg_of_link[link] = leg
                below += [j.child for j in model.joint_map.values() if j.parent == link]
        scene = model.scene
        meshes: dict[str, list[tuple[viser.SceneNodeHandle, trimesh.Trimesh]]] = {
            leg: [] for leg in LEGS
        }
        for (key, mesh), handle in zip(scene.geometry.items(), self.drawing.meshes, strict=True):
            link = scene.graph.transforms.parents[key]
            if link not in leg_of_link:
                continue
            drawn = mesh.copy()  # placed as ViserUrdf places it
            drawn.apply_scale(self.drawing.scale)
            drawn.apply_transform(model.get_transform(key, link, collision_geometry=False))
            meshes[leg_of_link[link]].append((handle, drawn))
        return meshes

    def cfg_index(self, joint_names: list[str]) -> np.ndarray:
        """Where each of ``joint_names`` sits in this URDF's configuration vector."""
        order = list(self.get_actuated_joint_names())
        return np.array([order.index(name) for name in joint_names])

    def update_cfg(self, configuration: np.ndarray) -> None:
        half = 0.5 * np.asarray(configuration, dtype=float)
        turn = np.concatenate([np.cos(half)[:, None], np.sin(half)[:, None] * self._axes], axis=1)
        w1, v1 = self._origin_wxyz[:, :1], self._origin_wxyz[:, 1:]
        w2, v2 = turn[:, :1], turn[:, 1:]
        wxyz = np.concatenate(
            [
                w1 * w2 - np.sum(v1 * v2, axis=1, keepdims=True),
                w1 * v2 + w2 * v1 + np.cross(v1, v2),
            ],
            axis=1,
        )
        send_orientations(self._frames, wxyz)


def remove_urdf(urdf: ViserUrdf) -> None:
    """Take a URDF robot out of the scene. viser's ``remove`` also removes the meshes its
    frames' removal already took, and warns for each: those warnings are expected here."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Attempted to remove already removed node")
        urdf.remove()
        root_frame = getattr(urdf, "root_frame", None)
        if root_frame is not None:
            root_frame.remove()


def add_robot_urdf(
    server: viser.ViserServer, robot: Robot, body_node: str, **kwargs: Any
) -> FastViserUrdf:
    """The robot's URDF drawn in the body frame node ``body_node``: its root link placed at
    ``robot.root_in_body`` (a child frame when that is not the identity, e.g. a base frame that
    faces -x). ``cfg_index`` of the result takes ``robot.urdf_joint_names``."""
    root, frame = body_node, None
    pose = robot.root_in_body
    if not np.array_equal(pose, np.eye(4)):
        root = f"{body_node}/urdf_root"
        frame = server.scene.add_frame(
            root,
            show_axes=False,
            wxyz=tf.SO3.from_matrix(pose[:3, :3]).wxyz,
            position=pose[:3, 3].copy(),
        )
    urdf = FastViserUrdf(server, robot.urdf_path, root_node_name=root, **kwargs)
    urdf.root_frame = frame
    return urdf
