"""What a servo controller commands between keyframes, the way the paper's robot is driven.

Section 5 of Li, Li, Rong and Meng (2011), step 5: the keyframes are sent to the servos one after
another, T / N apart. Two ways a controller plays them:

- ``linear``: an SSC-32 group move ``... T<T/N>`` to each keyframe: every servo moves in a
  straight line from one keyframe to the next over T / N, so the command passes keyframe k at
  t = k·T/N (the controller is sent keyframe k + 1 at that moment).
- ``step``: each keyframe is commanded at once at t = k·T/N and held until the next.

The body-frame plan is periodic, so keyframe N - 1 moves on to keyframe 0 of the next cycle.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from app.planning.gait import GaitPlan

Interpolation = Literal["linear", "step"]
INTERPOLATIONS: tuple[str, ...] = ("linear", "step")


def commanded_angles(
    plan: GaitPlan, times_s: np.ndarray, interpolation: Interpolation
) -> np.ndarray:
    """Servo targets (times, 4, 3) in rad at ``times_s`` (>= 0, from the first keyframe)."""
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, not {interpolation!r}")
    keyframes = plan.joint_angles_rad
    count = keyframes.shape[0]
    u = np.maximum(np.asarray(times_s, dtype=float), 0.0) / plan.keyframe_interval_s
    # Round off float noise so a time that is a keyframe's time picks that keyframe.
    u = np.where(np.abs(u - np.round(u)) < 1e-9, np.round(u), u)
    index = np.floor(u)
    current = keyframes[index.astype(int) % count]
    if interpolation == "step":
        return current
    following = keyframes[(index.astype(int) + 1) % count]
    fraction = (u - index)[:, None, None]
    return current + fraction * (following - current)
