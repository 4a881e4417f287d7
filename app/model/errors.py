"""The one error of the robot model: a URDF or ``robot.json`` that Trotter cannot plan for."""

from __future__ import annotations


class RobotModelError(ValueError):
    """The URDF or robot settings do not describe a robot Trotter can plan for."""
