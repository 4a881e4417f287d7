"""Import a quadruped URDF, or build one from its dimensions, as a Trotter robot folder.

A robot folder (``robots/NAME/``) holds the URDF, ``robot.json`` (servo, base link, forward
direction, joint map, feet), the default ``servo_map.json`` and the meshes; see
``importer`` and ``builder``. What needs yourdfpy or trimesh is imported when first used, so
that the ``trotter`` commands that only name a robot stay quick.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.core.lazy_exports import lazy_exports
from app.robot_import.errors import (
    RobotBuildError,
    RobotFolderError,
    RobotImportError,
    RobotNameTakenError,
)
from app.robot_import.folder import RobotFolder, save_robot_folder

if TYPE_CHECKING:
    from app.robot_import.importer import import_urdf, import_urdf_text
    from app.robot_import.result import ImportResult, LegReport

# Imported when first used: the importer reads URDFs with yourdfpy, and results carry trimesh's
# foot points; naming a robot needs neither.
_MODULE_OF = {
    "import_urdf": "importer",
    "import_urdf_text": "importer",
    "ImportResult": "result",
    "LegReport": "result",
}

__all__ = [
    "ImportResult",
    "LegReport",
    "RobotBuildError",
    "RobotFolder",
    "RobotFolderError",
    "RobotImportError",
    "RobotNameTakenError",
    "import_urdf",
    "import_urdf_text",
    "save_robot_folder",
]


__getattr__, _ = lazy_exports(__name__, _MODULE_OF, globals(), __all__)
