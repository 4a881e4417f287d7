"""Fixed poses for calibration: all joints at zero, and standing at a body height.

The stand pose puts every foot straight below the point it steps about (``stance_anchor_m``; for
the paper's robot its hip) at the body height and solves the inverse kinematics (the paper's
eq. 5-7 for the built-in robot), so it is the pose of a plan's mid-support.
"""

from __future__ import annotations

import numpy as np

from app.model.geometry import Robot
from app.model.kinematics import inverse_kinematics
from app.model.robot import default_robot
from app.planning.default_gait import DefaultGaitError, robot_default_gait


def zero_pose() -> np.ndarray:
    """(4, 3) zeros: the URDF's zero pose (for the paper's robot every leg hanging straight
    down), every servo at its neutral pulse."""
    return np.zeros((4, 3))


def stand_pose(
    robot: Robot | None = None,
    body_height_m: float | None = None,
    knee_sign: tuple[int, int, int, int] = (1, 1, 1, 1),
) -> np.ndarray:
    """(4, 3) joint angles (rad) with each foot below its stance anchor, the body at
    ``body_height_m`` (default: the robot's default gait's, ``app.planning.default_gait``; for a
    robot without one its ``default_body_height_m``). ``ValueError`` if a leg cannot reach."""
    robot = robot or default_robot()
    if body_height_m is not None:
        height = body_height_m
    else:
        try:
            height = robot_default_gait(robot).body_height_m
        except DefaultGaitError:
            height = robot.default_body_height_m
    feet = robot.stance_anchor_m.copy()
    feet[:, 2] = -height
    result = inverse_kinematics(feet, robot, np.asarray(knee_sign, dtype=float))
    if not result.ok.all():
        raise ValueError(f"cannot stand at body height {height:.3f} m: a leg is out of reach")
    return result.angles_rad
