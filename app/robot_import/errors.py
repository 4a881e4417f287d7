"""The one error type of robot import and build, a ``UserError`` (``app.core.errors``): a
one-line message naming the element."""

from __future__ import annotations

from app.core.errors import UserError
from app.model.errors import one_line

__all__ = [
    "RobotBuildError",
    "RobotFolderError",
    "RobotImportError",
    "RobotNameTakenError",
    "one_line",
]


class RobotFolderError(UserError, ValueError):
    """A robot folder cannot be made or written; the message is one line for the user."""


class RobotNameTakenError(RobotFolderError):
    """The robot name is a built-in robot's, or a robot of the user's library has it."""


class RobotImportError(RobotFolderError):
    """A URDF (or xacro) that Trotter cannot import; the message names the element."""


class RobotBuildError(RobotFolderError):
    """Robot dimensions, limits or masses that do not make a robot; names the value."""
