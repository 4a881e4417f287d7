"""Reading a URDF file: its joint tree for planning (lxml alone, fast) or all of it (yourdfpy).

Planning needs only the joints (``load_joint_tree``); yourdfpy reads meshes, inertials and the
scene graph for the physics model and the 3D view (``load_urdf``), and importing it takes seconds
on a small machine, so it happens only there. Errors are one line (``RobotModelError``).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING

from app.model.errors import RobotModelError
from app.model.urdf_joints import (
    JointTree,
    MalformedXmlError,
    UrdfReadError,
    joint_tree_of,
    read_joint_tree,
)

if TYPE_CHECKING:
    import yourdfpy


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
