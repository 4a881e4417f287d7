"""Gait planning: the composite-cycloid swing, the constant-velocity support, and the IK.

Follows section 4 of Li, Li, Rong and Meng (2011), generalised from a straight trot to a body
velocity command (forward and lateral stride, yaw rate) and the gaits of
``app.planning.gait_library``:

- Trot (section 3): the diagonal pairs LF+RH and RF+LH move in unison as Raibert's virtual
  legs; the phase offsets (0, ½, 0, ½) for (LF, RF, RH, LH) encode it.
- Swing (4.1, equation (8)): over t0 = (1 - β)·T the foot follows, in the ground frame from
  lift-off to touch-down, X(t) = a·(t/t0 - sin(2πt/t0)/(2π)) and, for the rising half,
  Z(t) = 2H·(t/t0 - sin(4πt/t0)/(4π)); the falling half mirrors it so Z(t0) = 0. Velocity and
  acceleration are zero at lift-off and touch-down.
- Support (4.2): the foot stays fixed on the ground while the body moves at constant height
  and constant velocity v = a / T; with a lateral stride b and a yaw rate ω the body follows
  an arc and the feet are placed by ``app.planning.body_path`` (straight ahead it is exactly 4.2).
- Joint angles: the IK of equations (5)-(7) (``app.model.kinematics``; for a robot without
  the paper's layout its general closed form), in the URDF's own zero and sign.
- Keyframes (section 5): one cycle sampled at N keyframes, sent every T / N seconds.
- Body sway (``app.planning.sway``, off by default): ``sway`` > 0 adds a horizontal body
  offset to 4.2's constant-velocity body that keeps the robot's balance point (its zero-moment
  point, or with ``sway_zmp`` = 0 its centre of mass) over the support diagonal; the feet stay where
  4.1 and 4.2 put them in the world. ``sway`` = 0 is the paper exactly.

The paper writes ``h`` for both the hip offset and the swing height; here they are ``Robot.h_m``
and ``GaitParams.swing_height_m``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

from app.model.geometry import JOINTS, LEGS, Robot
from app.model.kinematics import IKStatus, ik_status_text, inverse_kinematics
from app.model.mass import robot_mass_model
from app.model.robot import default_robot
from app.planning import body_path
from app.planning.gait_library import GAITS, GaitName, gait_of
from app.planning.sway import SupportSchedule, SwayProfile, sway_profile

TROT_PHASES: tuple[float, float, float, float] = GAITS["trot"].phase_offsets
DIAGONAL_PAIRS: tuple[tuple[str, str], ...] = (("LF", "RH"), ("RF", "LH"))


class GaitParams(BaseModel):
    """Trot parameters in SI units. Defaults are the paper's experiment where it gives one."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    stride_m: float = Field(
        0.1, ge=-0.5, le=0.5, description="Stride a: forward foot travel per step (m), < 0 back"
    )
    lateral_stride_m: float = Field(
        0.0, ge=-0.3, le=0.3, description="Lateral stride: leftward body travel per cycle (m)"
    )
    yaw_rate_rad_s: float = Field(
        0.0, ge=-6.0, le=6.0, description="Yaw rate: body turn rate, > 0 to the left (rad/s)"
    )
    swing_height_m: float = Field(
        0.03, ge=0.0, le=0.12, description="Swing height: the cycloid's peak foot lift (m)"
    )
    # A floor, not just > 0: a period of a few ulps overflows the speeds into inf and NaN.
    period_s: float = Field(1.0, ge=0.01, le=20.0, description="Cycle period T (s)")
    gait: GaitName = Field(
        "trot", description="Gait library entry that sets the phase offsets (custom: as given)"
    )
    duty: float = Field(0.5, gt=0.0, lt=1.0, description="Duty factor β: support share of T")
    body_height_m: float = Field(
        0.14, gt=0.0, le=0.5, description="Body centre height above the ground (m)"
    )
    keyframes: int = Field(20, ge=2, le=2000, description="Keyframes per cycle")
    phase_offsets: tuple[float, float, float, float] = Field(
        TROT_PHASES, description="Phase offset of LF, RF, RH, LH as a fraction of the cycle"
    )
    knee_sign: tuple[int, int, int, int] = Field(
        (1, 1, 1, 1),
        description=(
            "Knee branch per leg: +1 is the robot's default (the paper's θ3 >= 0 for the built-in "
            "robot), -1 mirrors it"
        ),
    )
    sway: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="Body sway: share of the body offset that keeps the balance point on the "
        "support diagonal (0: the paper's constant-velocity body, 1: on the line)",
    )
    sway_zmp: float = Field(
        1.0,
        ge=0.0,
        le=1.0,
        description="What the sway balances: 0 keeps the centre of mass itself on the support "
        "line, 1 the zero-moment point of the cart-table model (the CoM swings less)",
    )

    @model_validator(mode="before")
    @classmethod
    def _gait_sets_offsets(cls, data: Any) -> Any:
        """A named gait fills in its offsets and default duty; offsets alone name their gait."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        name = data.get("gait")
        if name in GAITS:
            pattern = GAITS[name]
            data.setdefault("phase_offsets", pattern.phase_offsets)
            data.setdefault("duty", pattern.default_duty)
        elif name is None and "phase_offsets" in data:
            with contextlib.suppress(TypeError):
                data["gait"] = gait_of(tuple(data["phase_offsets"]))
        return data

    @field_validator("duty")
    @classmethod
    def _duty_suits_gait(cls, value: float, info: ValidationInfo) -> float:
        pattern = GAITS.get(info.data.get("gait", ""))
        if pattern is not None and value < pattern.min_duty:
            raise ValueError(
                f"the {info.data['gait']} gait needs a duty of at least {pattern.min_duty:g} "
                "to keep three feet down"
            )
        return value

    @field_validator("phase_offsets")
    @classmethod
    def _offsets_match_gait(
        cls, value: tuple[float, ...], info: ValidationInfo
    ) -> tuple[float, ...]:
        name = info.data.get("gait", "")
        pattern = GAITS.get(name)
        if pattern is not None and tuple(value) != pattern.phase_offsets:
            raise ValueError(
                f"these are not the {name} gait's offsets {list(pattern.phase_offsets)}: "
                "leave them out or choose the gait 'custom'"
            )
        return value

    def updated(self, **changes: Any) -> GaitParams:
        """These parameters with ``changes`` applied (validated).

        A change to a library ``gait`` brings its offsets and default duty unless ``changes``
        gives them (``custom`` keeps the current ones); new ``phase_offsets`` without a
        ``gait`` name their gait (or ``custom``).
        """
        base = self.model_dump()
        if changes.get("gait", self.gait) != self.gait and changes["gait"] in GAITS:
            base.pop("phase_offsets")
            base.pop("duty")
        elif "phase_offsets" in changes and "gait" not in changes:
            base.pop("gait")
        return GaitParams.model_validate({**base, **changes})

    @field_validator("phase_offsets")
    @classmethod
    def _phases_in_cycle(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        if not all(0.0 <= p < 1.0 and np.isfinite(p) for p in value):
            raise ValueError("each phase offset must be in [0, 1)")
        return value

    @field_validator("knee_sign")
    @classmethod
    def _unit_signs(cls, value: tuple[int, ...]) -> tuple[int, ...]:
        if not all(s in (-1, 1) for s in value):
            raise ValueError("each knee sign must be +1 or -1")
        return value

    @property
    def body_speed_mps(self) -> float:
        return self.stride_m / self.period_s

    @property
    def lateral_speed_mps(self) -> float:
        return self.lateral_stride_m / self.period_s

    @property
    def straight(self) -> bool:
        """No turn: the body moves along a straight line (forward, backward or sideways)."""
        return self.yaw_rate_rad_s == 0.0

    @property
    def keyframe_interval_s(self) -> float:
        return self.period_s / self.keyframes

    @property
    def swing_time_s(self) -> float:
        return (1.0 - self.duty) * self.period_s


ProblemKind = Literal[
    "out_of_reach", "inside_inner_limit", "joint_limit", "joint_speed", "no_support"
]


@dataclass(frozen=True)
class Problem:
    """One reason a plan cannot be sent, located by frame, leg and joint (None: not one).

    ``joint`` is the full joint name (``LF_knee``), as in the URDF, the servo map and every
    refusal; ``leg`` (``LF``) is also given on its own, and is set when ``joint`` is not.
    """

    frame: int
    leg: str | None
    joint: str | None
    kind: ProblemKind
    message: str

    def to_dict(self) -> dict:
        return {
            "frame": self.frame,
            "leg": self.leg,
            "joint": self.joint,
            "kind": self.kind,
            "message": self.message,
        }


def swing_position(s: np.ndarray, stride_m: float, swing_height_m: float) -> np.ndarray:
    """Equation (8) at normalised swing time s = t / t0 in [0, 1]: (..., 2) of (X, Z) in m."""
    s = np.asarray(s, dtype=float)
    x = stride_m * (s - np.sin(2.0 * np.pi * s) / (2.0 * np.pi))
    rising = np.minimum(s, 1.0 - s)  # the falling half mirrors the rising one
    z = 2.0 * swing_height_m * (rising - np.sin(4.0 * np.pi * rising) / (4.0 * np.pi))
    return np.stack((x, z), axis=-1)


def swing_velocity(
    s: np.ndarray, stride_m: float, swing_height_m: float, t0_s: float
) -> np.ndarray:
    """Time derivative of equation (8) in m/s, (..., 2) of (dX/dt, dZ/dt)."""
    s = np.asarray(s, dtype=float)
    vx = stride_m / t0_s * (1.0 - np.cos(2.0 * np.pi * s))
    rising = np.minimum(s, 1.0 - s)
    vz = (
        2.0
        * swing_height_m
        / t0_s
        * (1.0 - np.cos(4.0 * np.pi * rising))
        * np.where(s <= 0.5, 1.0, -1.0)
    )
    return np.stack((vx, vz), axis=-1)


def foot_and_body_world(
    params: GaitParams, robot: Robot, times_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body position (frames, 3) and feet (frames, 4, 3) in the world, plus contact (frames, 4).

    The world frame starts at the body's ground projection at t = 0, x forward, z up. The body
    heading is ``body_yaw_world``; the arc and foot placement are ``app.planning.body_path``. Each
    foot steps about its ``Robot.stance_anchor_m`` (for the paper's robot, its hip). With ``sway`` >
    0 the body also moves sideways and fore-aft (``app.planning.sway``); the feet do not.
    """
    body, feet, contact = _paper_body_and_feet(params, robot, times_s)
    if params.sway > 0.0:
        t = np.asarray(times_s, dtype=float)
        offsets = _sway(params, robot).offsets_m(t)  # in the body's heading frame
        body[:, :2] += body_path.rotate(offsets, body_yaw_world(params, t))
    return body, feet, contact


# Sway profiles of recent (params, robot) pairs: the designer asks for the same gait at every
# playback frame. Keyed by the robot's identity; the robot is kept so the key stays its own.
_SWAY_CACHE: OrderedDict[tuple[GaitParams, int], tuple[Robot, SwayProfile]] = OrderedDict()
_SWAY_CACHE_SIZE = 16
_SWAY_CACHE_LOCK = threading.Lock()


def _sway(params: GaitParams, robot: Robot) -> SwayProfile:
    key = (params, id(robot))
    cached = _SWAY_CACHE.get(key)
    if cached is not None and cached[0] is robot:
        return cached[1]
    knee = np.asarray(params.knee_sign, dtype=float)

    def motion(times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        body, feet, _ = _paper_body_and_feet(params, robot, times)
        return body, body_yaw_world(params, times), feet

    profile = sway_profile(
        params.sway,
        SupportSchedule(params.period_s, params.duty, params.phase_offsets),
        motion,
        lambda feet_body: inverse_kinematics(feet_body, robot, knee).angles_rad,
        robot_mass_model(robot),
        zmp=params.sway_zmp,
    )
    with _SWAY_CACHE_LOCK:
        _SWAY_CACHE[key] = (robot, profile)
        while len(_SWAY_CACHE) > _SWAY_CACHE_SIZE:
            _SWAY_CACHE.popitem(last=False)
    return profile


def _paper_body_and_feet(
    params: GaitParams, robot: Robot, times_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sections 4.1 and 4.2 (on ``app.planning.body_path``'s arc): the body and the feet, no
    sway."""
    t = np.asarray(times_s, dtype=float)
    a, period, beta = params.stride_m, params.period_s, params.duty
    hip = robot.stance_anchor_m
    phases = np.asarray(params.phase_offsets)

    u = t[:, None] / period + phases  # (frames, 4) unwrapped leg phase
    cycle = np.floor(u)
    phase = u - cycle
    contact = phase < beta
    swing_s = np.where(contact, 0.0, (phase - beta) / (1.0 - beta))

    body = np.zeros((t.size, 3))
    body[:, 2] = params.body_height_m
    feet = np.empty((t.size, 4, 3))
    feet[..., 2] = body_path.swing_lift(swing_s, params.swing_height_m)
    if params.straight:
        # The straight line in closed form: touch-down of this cycle lands half the support
        # sweep (a·β/2) ahead of the hip, the same arithmetic as the paper's straight trot.
        b = params.lateral_stride_m
        body[:, 0] = params.body_speed_mps * t
        body[:, 1] = params.lateral_speed_mps * t
        progress = body_path.cycloid_progress(swing_s)
        feet[..., 0] = a * (cycle - phases) + hip[:, 0] + 0.5 * a * beta + a * progress
        feet[..., 1] = b * (cycle - phases) + hip[:, 1] + 0.5 * b * beta + b * progress
        return body, feet, contact

    command = (params.body_speed_mps, params.lateral_speed_mps, params.yaw_rate_rad_s)
    body[:, :2], _ = body_path.body_pose(*command, t)
    mid_stance_s = (cycle - phases + 0.5 * beta) * period  # this cycle's support, centred
    lift_off = body_path.stance_point(*command, hip[:, :2], mid_stance_s)
    touch_down = body_path.stance_point(*command, hip[:, :2], mid_stance_s + period)
    feet[..., :2] = body_path.swing_ground_point(lift_off, touch_down, swing_s)
    return body, feet, contact


def body_yaw_world(params: GaitParams, times_s: np.ndarray) -> np.ndarray:
    """(frames,) body heading in the world frame (rad): the yaw rate times the time."""
    return params.yaw_rate_rad_s * np.asarray(times_s, dtype=float)


def feet_in_body(
    params: GaitParams, body_m: np.ndarray, body_yaw_rad: np.ndarray, feet_world_m: np.ndarray
) -> np.ndarray:
    """(frames, 4, 3) feet in the body frame (x forward, y left, z up; no roll or pitch)."""
    relative = feet_world_m - body_m[:, None, :]
    if params.straight:
        return relative
    relative[..., :2] = body_path.rotate(relative[..., :2], -body_yaw_rad[:, None])
    return relative


def support_gaps(params: GaitParams) -> list[tuple[float, float]]:
    """Phase intervals of the cycle, as (start, end) fractions, when no foot is on the ground."""
    starts = np.mod(-np.asarray(params.phase_offsets), 1.0)  # cycle fraction of each touch-down
    events = []
    for start in starts:
        end = start + params.duty
        events.append((start, min(end, 1.0)))
        if end > 1.0:
            events.append((0.0, end - 1.0))
    events.sort()
    gaps: list[tuple[float, float]] = []
    cursor = 0.0
    for start, end in events:
        if start > cursor + 1e-12:
            gaps.append((cursor, start))
        cursor = max(cursor, end)
    if cursor < 1.0 - 1e-12:
        gaps.append((cursor, 1.0))
    return gaps


@dataclass(frozen=True)
class GaitPlan:
    """One planned gait cycle sampled at the keyframes.

    Arrays are (frames, legs, 3) in ``LEGS`` order; angles are (hip, shoulder, knee) in rad.
    """

    params: GaitParams
    robot: Robot
    times_s: np.ndarray  # (frames,)
    body_world_m: np.ndarray  # (frames, 3)
    feet_world_m: np.ndarray  # (frames, 4, 3)
    feet_body_m: np.ndarray  # (frames, 4, 3)
    contact: np.ndarray  # (frames, 4) bool
    body_yaw_rad: np.ndarray  # (frames,) heading in the world
    joint_angles_rad: np.ndarray  # (frames, 4, 3)
    joint_speed_rad_s: np.ndarray  # (frames, 4, 3): speed to reach the next keyframe on time
    problems: tuple[Problem, ...] = field(default=())

    @property
    def feasible(self) -> bool:
        return not self.problems

    @property
    def frames(self) -> int:
        return self.times_s.size

    @property
    def body_speed_mps(self) -> float:
        return self.params.body_speed_mps

    @property
    def keyframe_interval_s(self) -> float:
        return self.params.keyframe_interval_s

    @cached_property
    def peak_joint_speed_rad_s(self) -> float:
        return float(self.joint_speed_rad_s.max())

    @cached_property
    def infeasible_legs(self) -> frozenset[str]:
        return frozenset(p.leg for p in self.problems if p.leg is not None)

    def summary(self) -> str:
        status = "feasible" if self.feasible else f"INFEASIBLE ({len(self.problems)} problems)"
        return (
            f"{self.frames} keyframes every {self.keyframe_interval_s * 1e3:.1f} ms, "
            f"body speed {self.body_speed_mps:.3f} m/s, peak joint speed "
            f"{self.peak_joint_speed_rad_s:.2f} of {self.robot.max_joint_speed_rad_s:.2f} rad/s, "
            f"{status}"
        )

    def to_dict(self) -> dict:
        angles = self.joint_angles_rad.tolist()
        feet = self.feet_body_m.tolist()
        feet_world = self.feet_world_m.tolist()
        yaw = self.body_yaw_rad.tolist()
        contact = self.contact.tolist()
        frames = [
            {
                "t_s": float(t),
                "body_m": body,
                "body_yaw_rad": yaw[k],
                "feet_body_m": dict(zip(LEGS, feet[k], strict=True)),
                "feet_world_m": dict(zip(LEGS, feet_world[k], strict=True)),
                "joints_rad": dict(zip(LEGS, angles[k], strict=True)),
                "contact": dict(zip(LEGS, contact[k], strict=True)),
            }
            for k, (t, body) in enumerate(
                zip(self.times_s, self.body_world_m.tolist(), strict=True)
            )
        ]
        robot = self.robot.to_dict()
        return {
            "params": self.params.model_dump(mode="json"),
            "robot": robot,
            "legs": list(LEGS),
            "joints": list(JOINTS),
            "body_speed_mps": self.body_speed_mps,
            "lateral_speed_mps": self.params.lateral_speed_mps,
            "yaw_rate_rad_s": self.params.yaw_rate_rad_s,
            "keyframe_interval_s": self.keyframe_interval_s,
            "peak_joint_speed_rad_s": self.peak_joint_speed_rad_s,
            "feasible": self.feasible,
            "problems": [p.to_dict() for p in self.problems],
            "frames": frames,
        }

    def csv_columns(self) -> list[str]:
        return (
            ["frame", "t_s", "body_x_m", "body_y_m", "body_z_m"]
            + [f"{name}_rad" for name in self.robot.joint_names]
            + [f"{leg}_contact" for leg in LEGS]
            + ["body_yaw_rad"]
            + [f"{leg}_foot_world_{axis}_m" for leg in LEGS for axis in "xyz"]
        )

    def to_csv(self) -> str:
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(self.csv_columns())
        angles = self.joint_angles_rad.reshape(self.frames, 12) + 0.0  # no "-0.000"
        yaw = self.body_yaw_rad + 0.0
        feet = self.feet_world_m.reshape(self.frames, 12) + 0.0
        for k in range(self.frames):
            writer.writerow(
                [k, f"{self.times_s[k]:.6f}"]
                + [f"{v:.6f}" for v in self.body_world_m[k]]
                + [f"{v:.9f}" for v in angles[k]]
                + [int(c) for c in self.contact[k]]
                + [f"{yaw[k]:.9f}"]
                + [f"{v:.6f}" for v in feet[k]]
            )
        return out.getvalue()


def _distinct_decimals(larger: float, smaller: float) -> tuple[str, str]:
    """Both numbers with two decimals, or as many more as it takes for them to read apart."""
    for places in range(2, 18):
        a, b = f"{larger:.{places}f}", f"{smaller:.{places}f}"
        if a != b:
            break
    return a, b


def _located(
    kind: ProblemKind, frame: int, t_s: float, leg: int | None, joint: int | None, detail: str
) -> Problem:
    leg_name = None if leg is None else LEGS[leg]
    joint_name = None if leg is None or joint is None else f"{leg_name}_{JOINTS[joint]}"
    where = f"frame {frame} (t={t_s:.3f} s)"
    if leg_name is not None:
        where += f", leg {leg_name}"
    if joint_name is not None:
        where += f", joint {joint_name}"
    return Problem(
        frame=int(frame),
        leg=leg_name,
        joint=joint_name,
        kind=kind,
        message=f"{where}: {detail}",
    )


_REACH_KINDS: dict[int, ProblemKind] = {
    IKStatus.OUT_OF_REACH: "out_of_reach",
    IKStatus.INSIDE_INNER_LIMIT: "inside_inner_limit",
}
_REACH_PROBLEMS: dict[int, tuple[ProblemKind, str]] = {
    status: (kind, f"the foot target is {ik_status_text(status)}")
    for status, kind in _REACH_KINDS.items()
}


def _find_problems(
    params: GaitParams,
    robot: Robot,
    times: np.ndarray,
    angles: np.ndarray,
    status: np.ndarray,
    beyond: np.ndarray,
    speed: np.ndarray,
) -> list[Problem]:
    problems: list[Problem] = []
    at = times.tolist()  # Python floats and ints format far faster than numpy scalars
    unreachable = (status == IKStatus.OUT_OF_REACH) | (status == IKStatus.INSIDE_INNER_LIMIT)
    for k, i in np.argwhere(unreachable).tolist():
        kind, detail = _REACH_PROBLEMS[int(status[k, i])]
        problems.append(_located(kind, k, at[k], i, None, detail))

    lower, upper = robot.joint_lower_rad, robot.joint_upper_rad
    for k, i, j in np.argwhere(beyond & (status == IKStatus.JOINT_LIMIT)[..., None]).tolist():
        value = angles[k, i, j]
        bound = f"< {lower[i, j]:.3f}" if value < lower[i, j] else f"> {upper[i, j]:.3f}"
        detail = f"angle {value:.3f} rad {bound} rad limit"
        problems.append(_located("joint_limit", k, at[k], i, j, detail))

    top = robot.max_joint_speed_rad_s
    for k, i, j in np.argwhere((speed > top) & (status == IKStatus.OK)[..., None]).tolist():
        need, limit = _distinct_decimals(speed[k, i, j], top)
        detail = (
            f"needs {need} rad/s to reach the next keyframe, the servo tops out at {limit} rad/s"
        )
        problems.append(_located("joint_speed", k, at[k], i, j, detail))

    for start, end in support_gaps(params):
        start_s, end_s = start * params.period_s, end * params.period_s
        inside = np.nonzero((times >= start_s - 1e-12) & (times < end_s))[0]
        # A gap between two keyframes still counts: it is reported at the keyframe after it.
        frames = (
            inside.tolist() if inside.size else [int(np.searchsorted(times, start_s) % times.size)]
        )
        detail = f"no foot on the ground from t={start_s:.3f} s to {end_s:.3f} s"
        problems.extend(_located("no_support", k, at[k], None, None, detail) for k in frames)
    problems.sort(key=lambda p: p.frame)
    return problems


def plan(params: GaitParams | None = None, robot: Robot | None = None) -> GaitPlan:
    """Plan one trot cycle at ``params.keyframes`` keyframes and solve its IK."""
    params = params or GaitParams()
    robot = robot or default_robot()
    times = np.arange(params.keyframes) * params.keyframe_interval_s
    body, feet_world, contact = foot_and_body_world(params, robot, times)
    yaw = body_yaw_world(params, times)
    feet_body = feet_in_body(params, body, yaw, feet_world)
    ik = inverse_kinematics(feet_body, robot, np.asarray(params.knee_sign, dtype=float))
    angles = ik.angles_rad
    # The body-frame motion is periodic, so the move after the last keyframe is back to the first.
    speed = np.abs(np.roll(angles, -1, axis=0) - angles) / params.keyframe_interval_s
    problems: tuple[Problem, ...] = ()
    too_fast = speed.max() > robot.max_joint_speed_rad_s
    if not ik.ok.all() or too_fast or support_gaps(params):
        problems = tuple(
            _find_problems(params, robot, times, angles, ik.status, ik.beyond_limit, speed)
        )
    return GaitPlan(
        params=params,
        robot=robot,
        times_s=times,
        body_world_m=body,
        feet_world_m=feet_world,
        feet_body_m=feet_body,
        contact=contact,
        body_yaw_rad=yaw,
        joint_angles_rad=angles,
        joint_speed_rad_s=speed,
        problems=problems,
    )


@dataclass(frozen=True)
class GaitPose:
    """The gait evaluated at arbitrary times (not only keyframes): what the preview plays."""

    times_s: np.ndarray  # (samples,)
    body_world_m: np.ndarray  # (samples, 3)
    feet_world_m: np.ndarray  # (samples, 4, 3)
    contact: np.ndarray  # (samples, 4)
    joint_angles_rad: np.ndarray  # (samples, 4, 3)
    ok: np.ndarray  # (samples, 4): IK solved within limits
    body_yaw_rad: np.ndarray  # (samples,) heading in the world


def pose_at(params: GaitParams, robot: Robot, times_s: np.ndarray | float) -> GaitPose:
    """Body, feet and IK joint angles at any times, solved afresh (the live preview)."""
    times = np.atleast_1d(np.asarray(times_s, dtype=float))
    body, feet_world, contact = foot_and_body_world(params, robot, times)
    yaw = body_yaw_world(params, times)
    ik = inverse_kinematics(
        feet_in_body(params, body, yaw, feet_world),
        robot,
        np.asarray(params.knee_sign, dtype=float),
    )
    return GaitPose(times, body, feet_world, contact, ik.angles_rad, ik.ok, yaw)
