"""The body's path under a constant velocity command, and where the feet stand and swing on it.

A generalisation of section 4.2 of Li, Li, Rong and Meng (2011) from a straight line to an arc:
the body moves at constant height with a constant twist in its own frame, forward speed
vx = a / T, lateral speed vy = b / T (b the lateral stride) and yaw rate ω. In the world frame
(origin at the body's ground projection at t = 0, x along its heading then) the heading is
ψ(t) = ω·t and the position, the integral of R(ψ)·(vx, vy), is

    x(t) = (vx·sin ωt + vy·(cos ωt - 1)) / ω,   y(t) = (vx·(1 - cos ωt) + vy·sin ωt) / ω,

which tends to (vx·t, vy·t) as ω -> 0.

A foot on the ground stays put in the world (no slip by construction). Its stance point is the
hip's ground projection carried by the body to the middle of the support phase, so the stance
sweep is centred on the hip in x, y and yaw; straight ahead this is the paper's touch-down
a·β/2 ahead of the hip. The swing goes from one stance point to the next along the straight
ground line between them, with equation (8)'s horizontal profile along that line and its
vertical profile unchanged.

Each piece works on arrays of any leading shape, so an online planner can call them one
keyframe at a time with its own body pose and footholds.
"""

from __future__ import annotations

import numpy as np


def body_pose(
    forward_mps: float, lateral_mps: float, yaw_rate_rad_s: float, times_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Body ground position (..., 2) in m and heading (...) in rad at ``times_s`` (s)."""
    t = np.asarray(times_s, dtype=float)
    w = yaw_rate_rad_s
    if w == 0.0:
        return np.stack((forward_mps * t, lateral_mps * t), axis=-1), np.zeros_like(t)
    yaw = w * t
    sin = np.sin(yaw)
    # 1 - cos ψ without cancellation for small ψ: 2·sin²(ψ/2).
    one_minus_cos = 2.0 * np.sin(0.5 * yaw) ** 2
    x = (forward_mps * sin - lateral_mps * one_minus_cos) / w
    y = (forward_mps * one_minus_cos + lateral_mps * sin) / w
    return np.stack((x, y), axis=-1), yaw


def rotate(vectors_xy: np.ndarray, yaw_rad: np.ndarray) -> np.ndarray:
    """(..., 2) vectors turned by ``yaw_rad`` (broadcast against their leading shape)."""
    v = np.asarray(vectors_xy, dtype=float)
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.stack((c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]), axis=-1)


def to_world(body_xy: np.ndarray, body_yaw_rad: np.ndarray, local_xy: np.ndarray) -> np.ndarray:
    """Points given in the body's ground frame, (..., 2), carried into the world."""
    return np.asarray(body_xy) + rotate(local_xy, body_yaw_rad)


def to_body(body_xy: np.ndarray, body_yaw_rad: np.ndarray, world_xy: np.ndarray) -> np.ndarray:
    """World points (..., 2) seen from the body's ground frame."""
    return rotate(np.asarray(world_xy) - np.asarray(body_xy), -np.asarray(body_yaw_rad))


def cycloid_progress(s: np.ndarray) -> np.ndarray:
    """Equation (8)'s horizontal profile normalised to the stride: 0 at s = 0, 1 at s = 1."""
    s = np.asarray(s, dtype=float)
    return s - np.sin(2.0 * np.pi * s) / (2.0 * np.pi)


def swing_lift(s: np.ndarray, swing_height_m: float) -> np.ndarray:
    """Equation (8)'s vertical profile: the rising half, mirrored so the foot lands at s = 1."""
    s = np.asarray(s, dtype=float)
    rising = np.minimum(s, 1.0 - s)
    return 2.0 * swing_height_m * (rising - np.sin(4.0 * np.pi * rising) / (4.0 * np.pi))


def swing_ground_point(
    lift_off_xy: np.ndarray, touch_down_xy: np.ndarray, s: np.ndarray
) -> np.ndarray:
    """Swing foot ground position (..., 2) at normalised swing time s: along the straight line."""
    progress = cycloid_progress(s)[..., None]
    start = np.asarray(lift_off_xy, dtype=float)
    return start + progress * (np.asarray(touch_down_xy, dtype=float) - start)


def stance_point(
    forward_mps: float,
    lateral_mps: float,
    yaw_rate_rad_s: float,
    hip_xy: np.ndarray,
    mid_stance_s: np.ndarray,
) -> np.ndarray:
    """World ground point (..., 2) of a foot whose support phase is centred at ``mid_stance_s``.

    ``hip_xy`` (legs, 2) in the body frame broadcasts against ``mid_stance_s`` (..., legs).
    """
    body_xy, yaw = body_pose(forward_mps, lateral_mps, yaw_rate_rad_s, mid_stance_s)
    return to_world(body_xy, yaw, np.broadcast_to(hip_xy, body_xy.shape))
