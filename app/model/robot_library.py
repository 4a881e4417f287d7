"""The robot library: the built-in robots (``assets/robots/*``) and the user's own
(``<data dir>/robots/*``), each a folder with a ``robot.json``.

``resolve_robot("NAME" | "PATH")`` is what ``--robot`` takes on every subcommand: a name from
the library, or a path to a robot folder (anything with a ``/``, or an existing folder).
Built-in names cannot be taken by a user's robot, so a name means one folder.

``user_files_dir(folder)`` is where what a user saves for a robot (its calibration) goes: the
folder itself for the user's own robots, ``<data dir>/robots/NAME/`` for a built-in one, so the
installed package is never written to. That folder holds no ``robot.json``, so it is not a
robot of the library, and a built-in name cannot be taken by a user's robot.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app.core.errors import UserError
from app.core.paths import user_robots_dir
from app.model.geometry import Robot
from app.model.robot import ASSETS_DIR
from app.model.robot_files import ROBOT_FILE

BUILTIN_ROBOTS_DIR = ASSETS_DIR / "robots"


class RobotLibraryError(UserError, ValueError):
    """An unknown robot name or a folder that is not a robot; one line."""


@dataclass(frozen=True)
class RobotEntry:
    name: str
    path: Path
    builtin: bool

    def to_dict(self) -> dict:
        return {"name": self.name, "path": str(self.path), "builtin": self.builtin}


def _robot_folders(parent: Path) -> list[Path]:
    try:
        children = sorted(parent.iterdir())
    except OSError:
        return []
    return [
        child
        for child in children
        if not child.name.startswith(".") and (child / ROBOT_FILE).is_file()
    ]


def builtin_robot_names() -> set[str]:
    return {folder.name for folder in _robot_folders(BUILTIN_ROBOTS_DIR)}


def is_builtin(folder: Path) -> bool:
    """True for a folder of the built-in robots (part of the installed package)."""
    try:
        return Path(folder).resolve().parent == BUILTIN_ROBOTS_DIR.resolve()
    except OSError:
        return False


def user_files_dir(folder: Path) -> Path:
    """Where the user's own files for the robot in ``folder`` are saved (see the docstring)."""
    folder = Path(folder)
    return user_robots_dir() / folder.name if is_builtin(folder) else folder


def list_robots() -> list[RobotEntry]:
    """Built-in robots first, then the user's, each sorted by name."""
    builtin = [RobotEntry(f.name, f, True) for f in _robot_folders(BUILTIN_ROBOTS_DIR)]
    taken = {entry.name for entry in builtin}
    user = [
        RobotEntry(f.name, f, False)
        for f in _robot_folders(user_robots_dir())
        if f.name not in taken
    ]
    return builtin + user


def _robot_folder(path: Path, spec: str) -> Path:
    folder = path.parent if path.name == ROBOT_FILE else path
    if not folder.is_dir():
        raise RobotLibraryError(
            f"robot {spec!r}: no such folder (a robot folder has a {ROBOT_FILE})"
        )
    if not (folder / ROBOT_FILE).is_file():
        raise RobotLibraryError(f"robot {spec!r}: the folder has no {ROBOT_FILE}")
    try:
        json.loads((folder / ROBOT_FILE).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RobotLibraryError(f"robot {spec!r}: cannot read its {ROBOT_FILE} ({exc})") from None
    return folder


def resolve_robot(spec: str) -> Path:
    """The robot folder for ``NAME`` (from the library) or ``PATH`` (to a robot folder)."""
    text = spec.strip()
    if not text:
        raise RobotLibraryError("robot: give a robot name or a robot folder path")
    looks_like_path = "/" in text or "\\" in text or text in (".", "..") or text.startswith("~")
    if not looks_like_path:
        for entry in list_robots():
            if entry.name == text:
                return entry.path
        if Path(text).is_dir():
            return _robot_folder(Path(text), spec)
        known = ", ".join(entry.name for entry in list_robots()) or "none"
        raise RobotLibraryError(
            f"unknown robot {text!r}; known robots: {known} (or give a robot folder path)"
        )
    return _robot_folder(Path(text).expanduser(), spec)


def robot_model_dict(robot: Robot, folder: Path) -> dict[str, Any]:
    """The robot's model for the API and ``trotter robot show``: ``Robot.to_dict()`` (name,
    dimensions, legs, joint map, limits, base link and rotation) plus its library name, folder
    and servo."""
    data: dict[str, Any] = dict(robot.to_dict())
    # A paper-layout robot read without a joint map uses our names in the URDF's base frame.
    data.setdefault("joint_map", {name: name for name in robot.joint_names})
    data.setdefault("base_link", "base_link")
    data.setdefault("base_rotation", np.eye(3).tolist())
    servo = robot.servo
    data.update(
        library_name=Path(folder).name,
        path=str(folder),
        builtin=is_builtin(Path(folder)),
        servo={
            "name": servo.name,
            "source": servo.source,
            "seconds_per_60deg": servo.seconds_per_60deg,
            "stall_torque_nm": servo.stall_torque_nm,
            "top_speed_rad_s": servo.top_speed_rad_s,
        },
    )
    return data
