"""Save a robot folder only once Trotter can plan for it.

The folder is first written into a scratch library and loaded with ``app.model.robot.load_robot``;
a robot the leg model refuses is refused here, in one line naming the joint, with nothing
written into the user's library. The robot's default gait is derived there too
(``app.planning.default_gait``) and kept in its ``robot.json``; a robot with no feasible trot is
still saved, without one (``app.planning.default_gait.default_gait_line`` then says why).
"""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

from app.core.paths import user_robots_dir
from app.model.errors import RobotModelError
from app.model.geometry import Robot
from app.model.robot import load_robot
from app.model.robot_files import ROBOT_FILE
from app.planning.default_gait import DefaultGaitError, default_gait_fields, derive_default_gait
from app.robot_import.errors import RobotFolderError, RobotNameTakenError
from app.robot_import.folder import RobotFolder, json_text
from app.robot_import.names import check_robot_name


def check_loads(folder: RobotFolder) -> RobotFolder:
    """``folder`` with its default gait in ``robot.json`` (one it brings is kept, none is
    added when the robot has no feasible trot); ``RobotFolderError`` when ``load_robot``
    refuses the folder's robot."""
    with tempfile.TemporaryDirectory(prefix="trotter-check-") as scratch:
        path = folder.save(robots_dir=Path(scratch))
        try:
            robot = load_robot(path)
        except RobotModelError as exc:
            raise RobotFolderError(
                f"robot {folder.name!r}: Trotter cannot plan for it: {exc}"
            ) from None
        if robot.default_gait is not None:
            return folder
        try:
            gait = derive_default_gait(robot)
        except DefaultGaitError:  # saved without: `default_gait_line` says why
            return folder
    settings = folder.json(ROBOT_FILE) | {"default_gait": default_gait_fields(gait)}
    return replace(folder, files={**folder.files, ROBOT_FILE: json_text(settings)})


def save_checked(
    folder: RobotFolder, overwrite: bool = False, robots_dir: Path | None = None
) -> tuple[Path, Robot]:
    """Check that the robot loads, then save it (with its default gait) into the library;
    returns its path and model."""
    target = (robots_dir or user_robots_dir()) / check_robot_name(folder.name)
    if target.exists() and not overwrite:
        raise RobotNameTakenError(
            f"robot {folder.name!r} already exists; choose another name or overwrite it"
        )
    path = check_loads(folder).save(overwrite=overwrite, robots_dir=robots_dir)
    try:
        return path, load_robot(path)
    except RobotModelError as exc:  # the same files loaded a moment ago
        raise RobotFolderError(f"robot {folder.name!r}: {exc}") from None
