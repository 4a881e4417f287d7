"""What viser's ``ViserUrdf`` drew, read from its private attributes: a fenced use of its internals.

Why: ``app.ui.fast_urdf.FastViserUrdf`` poses the robot's joint frames itself (viser's own
``update_cfg`` is too slow for 60 Hz playback) and tints each leg's meshes, so it needs the
frame viser added for each joint, the mesh handles in the order of the URDF scene's geometry,
the scale and the yourdfpy model. ``ViserUrdf`` has no public way to get them; it keeps them in
``_urdf``, ``_joint_map_values`` with ``_joint_frames`` (one frame per joint, in that order),
``_meshes`` and ``_scale``.

``read_urdf_drawing`` reads them all once, as each robot is drawn (first at the designer's
start), and raises ``ViserUrdfUnsupportedError`` naming viser's version if an upgrade moved any
of them, so the designer fails loudly instead of drawing a robot that does not move
(``tests/unit/ui/test_urdf_internals.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import viser
from viser.extras import ViserUrdf

from app.core.errors import TrotterError


class ViserUrdfUnsupportedError(TrotterError, RuntimeError):
    """This viser keeps what ``ViserUrdf`` drew elsewhere."""


@dataclass(frozen=True)
class UrdfDrawing:
    """The parts of a drawn ``ViserUrdf``: viser's own objects, not copies."""

    model: Any  # the yourdfpy.URDF it drew (yourdfpy has no type hints)
    frame_of_joint: dict[str, viser.SceneNodeHandle]  # each joint's child frame, by joint name
    meshes: list[viser.SceneNodeHandle]  # in the order of model.scene.geometry
    scale: float


def read_urdf_drawing(urdf: ViserUrdf) -> UrdfDrawing:
    """``urdf``'s parts; ``ViserUrdfUnsupportedError`` if this viser keeps them elsewhere."""
    try:
        model = urdf._urdf
        joints = urdf._joint_map_values
        frames = urdf._joint_frames
        meshes = urdf._meshes
        scale = urdf._scale
        if not (isinstance(joints, list) and isinstance(frames, list)):
            raise TypeError("the joints or their frames are not lists")
        if len(frames) != len(joints):
            raise TypeError(f"{len(frames)} frames for {len(joints)} joints")
        if not all(isinstance(frame, viser.SceneNodeHandle) for frame in frames):
            raise TypeError("a joint frame is not a scene node")
        if not (isinstance(meshes, list) and isinstance(scale, (int, float))):
            raise TypeError("the meshes are not a list or the scale is not a number")
        model.joint_map, model.scene  # noqa: B018  # attribute access is the check
        frame_of_joint = dict(zip([joint.name for joint in joints], frames, strict=True))
    except (AttributeError, TypeError) as exc:
        raise ViserUrdfUnsupportedError(
            f"viser {viser.__version__} moved what app.ui.urdf_internals reads from ViserUrdf "
            f"({exc}): update that module"
        ) from None
    return UrdfDrawing(model, frame_of_joint, meshes, float(scale))
