"""The robot model's error (a URDF or ``robot.json`` Trotter cannot plan for); one-line messages."""

from __future__ import annotations

from app.core.errors import UserError


class RobotModelError(UserError, ValueError):
    """The URDF or robot settings do not describe a robot Trotter can plan for."""


def one_line(text: object) -> str:
    """Collapse whitespace so a library's multi-line message stays one line."""
    return " ".join(str(text).split())
