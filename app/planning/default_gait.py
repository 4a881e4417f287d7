"""Every robot's default gait: the trot it starts from, feasible by construction.

The built-in robot's default is the paper's experiment exactly (``GaitParams()``; its
``robot.json`` holds ``"default_gait": {}``, every field left at the model's default). Any other
robot's is derived from its legs and servo when it is imported or built (``derive_default_gait``)
and kept in its folder's ``robot.json`` as a ``default_gait`` object of ``GaitParams`` fields.
The derivation searches, deterministically:

- the knee branch and body height: each branch (as built, flipped) at body heights from half to
  95 % of the way from the leg's shortest to its longest reach; the height nearest
  ``STANCE_EXTENSION`` (where ``app.model.robot`` chose the knee branch the joint limits allow), as
  built first, at which the longest feasible stride is at least ``MIN_STRIDE_SHARE`` of the leg;
  failing that, the height and branch with the longest stride;
- the stride: ``MARGIN`` of the longest one ``plan()`` finds feasible at that height (bisection,
  the swing height a ``SWING_SHARE`` of the stride), rounded down to the millimetre;
- the swing height: ``SWING_SHARE`` of the stride (the paper's 3 cm for 10 cm), at most
  ``MARGIN`` of the highest feasible one;
- the period: the quickest trot whose peak joint speed is at most ``SPEED_SHARE`` of the servo's
  top speed, never quicker than ``MIN_PERIOD_S``, rounded up to 0.05 s; ``KEYFRAMES`` keyframes
  per cycle, so they are at least ``MIN_INTERVAL_S`` apart (50 Hz PWM).

The result is checked with ``plan()``. A robot with no feasible trot has no default gait
(``DefaultGaitError``, one line): its import still succeeds, with a warning, and whatever
needs its default refuses in one line. ``robot_default_gait`` is what every front end starts
from: the folder's stored default, or for an older folder without one derived on the fly.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable

import numpy as np
from pydantic import ValidationError

from app.model.errors import RobotModelError
from app.model.geometry import STANCE_EXTENSION, Robot
from app.planning.gait import GaitParams, plan

MARGIN = 0.7  # of the feasible maximum stride and swing height
SWING_SHARE = 0.3  # swing height over stride: the paper's 3 cm for a 10 cm stride
SPEED_SHARE = 0.7  # peak joint speed over the servo's top speed
MIN_PERIOD_S = 0.5
PERIOD_STEP_S = 0.05
KEYFRAMES = 20
MIN_INTERVAL_S = 0.02  # 50 Hz: the hobby servo's PWM frame
EXTENSIONS: tuple[float, ...] = tuple(round(0.5 + 0.05 * k, 2) for k in range(10))  # 0.5..0.95
KNEES: tuple[tuple[int, int, int, int], ...] = ((1, 1, 1, 1), (-1, -1, -1, -1))
_BISECTIONS = 14
assert MIN_PERIOD_S / KEYFRAMES >= MIN_INTERVAL_S
# The geometry is searched at a slow period so that the servo's speed plays no part in it.
_SLOW_PERIOD_S = 10.0
_MIN_STRIDE_M = 0.002
MIN_STRIDE_SHARE = 0.25  # of the leg: the least longest stride a preferred height must allow


class DefaultGaitError(RobotModelError):
    """The robot has no (valid or feasible) default gait; the message is one line."""


def body_height_at(robot: Robot, extension: float) -> float:
    """The body height (m) at which every foot, below its stance anchor, is ``extension`` of
    the way from its leg's shortest to its longest reach (the lowest leg decides)."""
    g = robot.legs
    inner = np.abs(g.thigh_length_m - g.shank_length_m)
    outer = g.thigh_length_m + g.shank_length_m
    depth = -g.shoulder_plane[:, 1] + inner + extension * (outer - inner)
    return float(np.min(depth - g.hip_m[:, 2]))


def leg_length_m(robot: Robot) -> float:
    """The shortest leg's straight reach, thigh plus shank (m)."""
    return float(np.min(robot.legs.thigh_length_m + robot.legs.shank_length_m))


def _feasible(params: GaitParams, robot: Robot) -> bool:
    return plan(params, robot).feasible


def _largest(fits: Callable[[float], bool], high: float) -> float:
    """The largest x in [0, high] with ``fits(x)`` by bisection (0 if none is found)."""
    if fits(high):
        return high
    low = 0.0
    for _ in range(_BISECTIONS):
        middle = 0.5 * (low + high)
        if fits(middle):
            low = middle
        else:
            high = middle
    return low


def _geometry(
    robot: Robot, height_m: float, knee: tuple[int, int, int, int]
) -> tuple[float, GaitParams]:
    """The longest feasible stride (m) at this height and knee branch, and the slow gait used."""
    base = GaitParams(
        stride_m=0.0,
        swing_height_m=0.0,
        body_height_m=height_m,
        period_s=_SLOW_PERIOD_S,
        keyframes=KEYFRAMES,
        knee_sign=knee,
    )
    top = min(0.5, 2.0 * leg_length_m(robot))

    def fits(stride: float) -> bool:
        swing = min(SWING_SHARE * stride, 0.12)
        return _feasible(base.updated(stride_m=stride, swing_height_m=swing), robot)

    if not fits(_MIN_STRIDE_M):
        return 0.0, base
    return _largest(fits, top), base


def _floor_mm(value: float) -> float:
    return math.floor(value * 1000.0 + 1e-9) / 1000.0


def _first_problem(params: GaitParams, robot: Robot) -> str:
    found = plan(params, robot)
    return found.problems[0].message if found.problems else "no problem found"


def derive_default_gait(robot: Robot) -> GaitParams:
    """The robot's default trot (see the module docstring); ``DefaultGaitError`` if none."""
    if robot.max_joint_speed_rad_s <= 0.0:
        raise DefaultGaitError(f"robot {robot.name}: its servo has no speed")
    found: list[tuple[float, int, float, float, GaitParams]] = []
    for k, knee in enumerate(KNEES):
        for extension in EXTENSIONS:
            height = round(body_height_at(robot, extension), 3)
            if not 0.0 < height <= 0.5:
                continue
            stride, base = _geometry(robot, height, knee)
            if stride > 0.0:
                found.append((abs(extension - STANCE_EXTENSION), k, extension, stride, base))
    if not found:
        height = round(body_height_at(robot, STANCE_EXTENSION), 3)
        standing = GaitParams(
            stride_m=_MIN_STRIDE_M,
            swing_height_m=0.0,
            body_height_m=min(max(height, 0.001), 0.5),
            period_s=_SLOW_PERIOD_S,
        )
        raise DefaultGaitError(
            f"robot {robot.name}: no feasible default trot: {_first_problem(standing, robot)}"
        )
    # The height nearest the stance's (as built first) where a real stride fits, else the
    # height and branch with the longest stride.
    roomy = [item for item in found if item[3] >= MIN_STRIDE_SHARE * leg_length_m(robot)]
    best = min(roomy) if roomy else max(found, key=lambda item: (item[3], -item[1], -item[0]))
    max_stride, base = best[3], best[4]
    stride = max(_floor_mm(MARGIN * max_stride), 0.001)
    at_stride = base.updated(stride_m=stride)
    max_swing = _largest(
        lambda swing: _feasible(at_stride.updated(swing_height_m=swing), robot),
        min(0.12, stride),
    )
    swing = _floor_mm(min(SWING_SHARE * stride, MARGIN * max_swing))
    geometry = at_stride.updated(swing_height_m=swing)
    gait = _timed(geometry, robot)
    for _ in range(20):  # rounding could, in principle, tip a plan over an edge: step back
        if _feasible(gait, robot):
            return gait
        gait = gait.updated(
            stride_m=_floor_mm(0.9 * gait.stride_m),
            swing_height_m=_floor_mm(0.9 * gait.swing_height_m),
        )
    raise DefaultGaitError(
        f"robot {robot.name}: no feasible default trot: {_first_problem(gait, robot)}"
    )


def _timed(geometry: GaitParams, robot: Robot) -> GaitParams:
    """``geometry`` at the quickest period its peak joint speed allows (module docstring)."""
    top = SPEED_SHARE * robot.max_joint_speed_rad_s
    # At a fixed keyframe count the angles repeat at every period: speeds scale as 1 / T.
    needed = plan(geometry, robot).peak_joint_speed_rad_s * geometry.period_s / top
    period = round(math.ceil(max(needed, MIN_PERIOD_S) / PERIOD_STEP_S - 1e-9) * PERIOD_STEP_S, 2)
    if period > 20.0:
        raise DefaultGaitError(
            f"robot {robot.name}: no feasible default trot: its servo "
            f"({robot.max_joint_speed_rad_s:.2f} rad/s) is too slow even for a 20 s cycle"
        )
    return geometry.updated(period_s=period)


def stored_default_gait(robot: Robot) -> GaitParams | None:
    """The ``default_gait`` of the robot's ``robot.json`` (None: it has none); a stored one
    that is not valid ``GaitParams`` is a ``DefaultGaitError`` naming the field."""
    if robot.default_gait is None:
        return None
    try:
        return GaitParams.model_validate(dict(robot.default_gait))
    except ValidationError as exc:
        first = exc.errors()[0]
        field = ".".join(str(p) for p in first["loc"]) or "default_gait"
        raise DefaultGaitError(
            f"robot {robot.name}: robot.json default_gait.{field}: {first['msg']}"
        ) from None


_DERIVED: weakref.WeakKeyDictionary[Robot, GaitParams | DefaultGaitError] = (
    weakref.WeakKeyDictionary()
)


def robot_default_gait(robot: Robot) -> GaitParams:
    """What a robot's gait starts from: its folder's default, else (an older folder) derived
    now and remembered for this robot. ``DefaultGaitError`` if it has none."""
    stored = stored_default_gait(robot)
    if stored is not None:
        return stored
    found = _DERIVED.get(robot)
    if found is None:
        try:
            found = derive_default_gait(robot)
        except DefaultGaitError as exc:
            found = exc
        _DERIVED[robot] = found
    if isinstance(found, DefaultGaitError):
        raise DefaultGaitError(str(found))
    return found


def default_gait_fields(params: GaitParams) -> dict[str, object]:
    """``params`` as ``robot.json``'s ``default_gait`` object (JSON values)."""
    return params.model_dump(mode="json")


def default_gait_line(robot: Robot) -> str:
    """The robot's default gait in one line, as ``trotter robot show`` prints it."""
    try:
        gait = robot_default_gait(robot)
    except DefaultGaitError as exc:
        return f"  default gait: none ({exc}); give the gait flags"
    knees = "as built" if gait.knee_sign == (1, 1, 1, 1) else ",".join(map(str, gait.knee_sign))
    return (
        f"  default gait: stride {100 * gait.stride_m:.1f} cm, swing height "
        f"{100 * gait.swing_height_m:.1f} cm, body height {100 * gait.body_height_m:.1f} cm, "
        f"period {gait.period_s:g} s, duty {gait.duty:g}, {gait.keyframes} keyframes, knees "
        f"{knees}: {100 * gait.body_speed_mps:.1f} cm/s"
    )
