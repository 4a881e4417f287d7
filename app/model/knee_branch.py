"""The default knee branch: per leg, the IK branch whose default stance fits the joint limits.

The stance is each foot under ``Robot.stance_anchor_m`` with the body at
``Robot.default_body_height_m``; its joint angles on either branch come from the IK
(``app.model.kinematics``, the paper's (5)-(7) for its layout).
"""

from __future__ import annotations

import numpy as np

from app.model.geometry import Robot
from app.model.kinematics import IKStatus, inverse_kinematics

# A stance joint angle this far (rad) inside its limits counts as a comfortable fit.
_STANCE_MARGIN_RAD = 0.1


def stance_angles(robot: Robot, branch: float | np.ndarray) -> np.ndarray:
    """(4, 3) URDF joint angles of the default stance on a knee branch (±1, or (4,) per leg;
    NaN for a leg that cannot reach it): the IK of the feet straight below the shoulder axis with
    the leg plane upright, the body at ``default_body_height_m``."""
    stance = robot.stance_anchor_m.copy()
    stance[:, 2] = -robot.default_body_height_m
    # The IK's knee_sign is relative to robot.knee_branch (±1): this asks for ``branch`` itself.
    ik = inverse_kinematics(stance, robot, knee_sign=robot.knee_branch * branch)
    unreachable = (ik.status != IKStatus.OK) & (ik.status != IKStatus.JOINT_LIMIT)
    return np.where(unreachable[:, None], np.nan, ik.angles_rad)


def choose_knee_branch(robot: Robot, requested: tuple[int | None, ...]) -> np.ndarray:
    """Per leg, the requested branch, else the one whose stance (feet under ``stance_anchor_m``,
    the body at ``default_body_height_m``) fits the joint limits: +1 if it fits with a margin,
    else -1 if that does, else whichever fits at all, +1 first."""
    fits_with_margin, fits = [], []
    for branch in (1.0, -1.0):
        angles = stance_angles(robot, branch)
        margin = np.minimum(angles - robot.joint_lower_rad, robot.joint_upper_rad - angles).min(
            axis=-1
        )
        fits.append(margin >= 0.0)  # False for NaN: out of reach
        fits_with_margin.append(margin >= _STANCE_MARGIN_RAD)
    automatic = np.select(
        [fits_with_margin[0], fits_with_margin[1], fits[0], fits[1]], [1.0, -1.0, 1.0, -1.0], 1.0
    )
    return np.array([automatic[i] if b is None else float(b) for i, b in enumerate(requested)])
