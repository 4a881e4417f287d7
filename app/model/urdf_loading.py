"""Reading a URDF file: its checked tree for planning (lxml alone, fast) or all of it (yourdfpy).

Planning needs only the joints (``load_joint_tree``) and, for the body sway, the links' inertials
(``load_urdf_tree``), both read with ``app.model.urdf_tree``, whose numbers are yourdfpy's to the
last bit; yourdfpy reads meshes and the scene graph for the physics model and the 3D view
(``load_urdf``), and importing it takes seconds on a small machine, so it happens only there.
Links that no joint reaches stand as further roots, as yourdfpy reads them (the leg reading then
names the joint that is missing). Errors are one line (``RobotModelError``).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import TYPE_CHECKING

from app.model.errors import RobotModelError
from app.model.urdf_tree import (
    MalformedXmlError,
    UrdfTree,
    UrdfTreeError,
    parse_document,
    tree_from_document,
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


def load_joint_tree(urdf_path: Path) -> UrdfTree:
    """The URDF's joints and link names, all that planning needs, read without yourdfpy
    (``app.model.urdf_tree``): a link planning never looks at cannot stop it."""
    return _read(Path(urdf_path), link_contents=False)


def load_urdf_tree(urdf_path: Path) -> UrdfTree:
    """The URDF's checked tree with its links' inertials and shapes (for the mass model), read
    without yourdfpy (``app.model.urdf_tree``)."""
    return _read(Path(urdf_path), link_contents=True)


def _read(urdf_path: Path, link_contents: bool) -> UrdfTree:
    """A file that is not well-formed XML is read as yourdfpy reads it, from what lxml can
    recover of it (all of it, links too); if that is no robot tree, the error names the XML
    error."""
    name = urdf_path.name

    def refused(exc: Exception) -> RobotModelError:
        detail = str(exc).removeprefix(f"{name}: ")
        return RobotModelError(f"{name}: cannot read the URDF ({detail})")

    if not os.path.isfile(urdf_path):
        raise RobotModelError(f"{name}: cannot read the URDF ({urdf_path} is not a file)")
    try:
        data = urdf_path.read_bytes()
    except OSError as exc:
        raise refused(exc) from exc
    try:
        document = parse_document(data, name)
        return tree_from_document(document, name, link_contents=link_contents, one_root=False)
    except MalformedXmlError as malformed:
        try:  # all of what is recovered must read, links too, as yourdfpy reads it
            recovered = parse_document(data, name, recover=True)
            return tree_from_document(recovered, name, link_contents=True, one_root=False)
        except UrdfTreeError:
            raise refused(malformed) from malformed
    except UrdfTreeError as exc:
        raise refused(exc) from exc
