"""The online planner of live driving: the next keyframe from the current command and the feet.

The offline planner (``app.planning.gait.plan``) samples one cycle of a constant command. Driving
needs the command to change at any moment, so this planner keeps the feet's state and produces one
keyframe at a time (one keyframe interval T / N later), from the same pieces:

- Support (section 4.2 of Li, Li, Rong and Meng 2011, generalised to an arc by
  ``app.planning.body_path``): a foot on the ground stays where it is in the world, the body moves
  at constant height under the commanded twist (forward, lateral, yaw rate) over each interval.
- Swing (section 4.1, equation (8)): from its lift-off point the foot follows the composite
  cycloid along the straight ground line to its touch-down point, the vertical profile
  unchanged. The touch-down point is where the body, carried on by the current twist, puts the
  foot's stance anchor at the middle of the coming support, as
  ``app.planning.body_path.stance_point`` does for a constant command. Each keyframe re-aims it at
  the current twist, so under a constant command every keyframe is the offline plan's (to rounding),
  and a change of command moves the foot by no more than the ramped change allows.
- Phases: each leg's phase is k / N + its gait offset, computed exactly as ``plan()`` does.

Changes of command are ramped by acceleration limits (``DriveLimits``). From a stand the feet
start under their anchors; a zero command ramps the body to rest, each leg steps once more
under its anchor (a leg already there stays down), and the planner stands with four feet down.
A gait change happens only at that stand: the planner comes to rest, switches and walks on.

Every keyframe is checked before it is returned, as ``plan()`` checks an upload: reach, joint
limits, the servo's speed from the previous keyframe, a foot on the ground, and an optional
``accept`` check (the session's calibration). A command whose steady walk (``plan()`` of that
command) is infeasible is clipped to the largest feasible fraction of it; a next keyframe that
is infeasible anyway is clipped to the nearest feasible ramp, then toward rest. Either way
``DriveFrame.clipped`` says why; when no command gives a feasible keyframe, ``step`` raises
``DriveRefusedError`` naming the frame, leg and joint, and nothing is produced.

The body sway of ``app.planning.sway`` is not applied while driving (``sway`` is taken as 0).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Literal, NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from app.core.errors import UserError
from app.model.geometry import JOINTS, LEGS, Robot
from app.model.kinematics import IKStatus, ik_status_text, inverse_kinematics
from app.planning import body_path
from app.planning.gait import GaitParams, Problem, ProblemKind, _located, plan, support_gaps

DriveGait = Literal["trot", "walk", "pace", "bound", "pronk"]
MAX_FORWARD_MPS = 0.5
MAX_LATERAL_MPS = 0.3
MAX_YAW_RATE_RAD_S = 3.0
CLIP_BISECTIONS = 8
STEADY_CACHE_SIZE = 256

# A frame check beyond the planner's own: (frames, 4, 3) joint angles -> None, or the joint
# that may not be sent (its full name, or None) and why, in one line.
AcceptCheck = Callable[[np.ndarray], "tuple[str | None, str] | None"]


def _joint_indices(joint_name: str | None) -> tuple[int | None, int | None]:
    if joint_name is None:
        return None, None
    leg, _, joint = joint_name.partition("_")
    return LEGS.index(leg), JOINTS.index(joint)


def undrivable_gait(name: str) -> str | None:
    """Why the library gait ``name`` cannot be driven (a phase with no foot down), or None."""
    if support_gaps(GaitParams(gait=name)):  # type: ignore[arg-type]  # a GaitName
        return f"the {name} gait has a phase with no foot on the ground: it cannot be driven"
    return None


class DriveCommand(BaseModel):
    """A body velocity command and the gait to walk it with (SI units). Strict: a number is a
    number (no "0.1", no true)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False, strict=True)

    forward_mps: float = Field(
        0.0,
        ge=-MAX_FORWARD_MPS,
        le=MAX_FORWARD_MPS,
        description="Forward body speed (m/s), < 0 backward",
    )
    lateral_mps: float = Field(
        0.0,
        ge=-MAX_LATERAL_MPS,
        le=MAX_LATERAL_MPS,
        description="Lateral body speed (m/s), > 0 to the left",
    )
    yaw_rate_rad_s: float = Field(
        0.0,
        ge=-MAX_YAW_RATE_RAD_S,
        le=MAX_YAW_RATE_RAD_S,
        description="Turn rate (rad/s), > 0 to the left",
    )
    gait: DriveGait = Field("trot", description="Gait of app.planning.gait_library")

    @field_validator("gait")
    @classmethod
    def _drivable(cls, value: str) -> str:
        refusal = undrivable_gait(value)
        if refusal:
            raise ValueError(refusal)
        return value

    @property
    def velocity(self) -> np.ndarray:
        """(3,) forward m/s, lateral m/s, yaw rad/s."""
        return np.array([self.forward_mps, self.lateral_mps, self.yaw_rate_rad_s])

    @property
    def moving(self) -> bool:
        return bool(np.any(self.velocity))

    def with_velocity(self, velocity: np.ndarray, gait: str | None = None) -> DriveCommand:
        forward, lateral, yaw = (float(v) for v in velocity)
        return DriveCommand.model_construct(
            forward_mps=forward,
            lateral_mps=lateral,
            yaw_rate_rad_s=yaw,
            gait=self.gait if gait is None else gait,  # type: ignore[arg-type]  # a DriveGait
        )


@dataclass(frozen=True)
class DriveLimits:
    """How fast a command may change, and when feet count as under their anchors."""

    linear_accel_mps2: float = 0.5  # forward and lateral, each
    yaw_accel_rad_s2: float = 2.0
    stand_tolerance_m: float = 1e-3

    def max_change(self, interval_s: float) -> np.ndarray:
        """(3,) the largest change of (forward, lateral, yaw) in one keyframe interval."""
        linear = self.linear_accel_mps2 * interval_s
        return np.array([linear, linear, self.yaw_accel_rad_s2 * interval_s])


class BodyPose(NamedTuple):
    x_m: float
    y_m: float
    yaw_rad: float
    height_m: float


@dataclass(frozen=True)
class DriveFrame:
    """One driven keyframe. Arrays are (legs, 3) in ``LEGS`` order; angles in the URDF's own
    zero and sign, as ``plan()``'s."""

    index: int  # keyframes since the planner started (the first is 1)
    time_s: float
    joint_angles_rad: np.ndarray
    feet_body_m: np.ndarray
    feet_world_m: np.ndarray
    contact: np.ndarray  # (legs,) bool
    body_pose: BodyPose
    commanded: DriveCommand  # the ramped (and clipped) command this keyframe walked
    clipped: str | None  # why the command was cut back, or None
    standing: bool
    gait: str
    phase_index: int  # k of the leg phases k / N + offset
    pending_gait: str | None = None  # a gait to switch to at the next stand

    def to_dict(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "time_s": self.time_s,
            "joints_rad": dict(zip(LEGS, self.joint_angles_rad.tolist(), strict=True)),
            "feet_body_m": dict(zip(LEGS, self.feet_body_m.tolist(), strict=True)),
            "feet_world_m": dict(zip(LEGS, self.feet_world_m.tolist(), strict=True)),
            "contact": dict(zip(LEGS, self.contact.tolist(), strict=True)),
            "body_pose": self.body_pose._asdict(),
            "commanded": self.commanded.model_dump(),
            "clipped": self.clipped,
            "standing": self.standing,
            "gait": self.gait,
            "pending_gait": self.pending_gait,
        }


class DriveRefusedError(UserError, ValueError):
    """No command gives a feasible next keyframe (or the robot cannot stand or walk the gait);
    names the frame, leg and joint where there is one."""

    def __init__(self, problem: Problem | str):
        message = problem if isinstance(problem, str) else problem.message
        super().__init__(f"refused before sending: {message}")
        self.frame: int | None = None
        self.joint: str | None = None
        self.leg: str | None = None
        if isinstance(problem, Problem):
            self.frame, self.joint, self.leg = problem.frame, problem.joint, problem.leg


@dataclass(frozen=True)
class _State:
    index: int
    phase_index: int
    time_s: float
    body_xy: np.ndarray  # (2,)
    yaw_rad: float
    velocity: np.ndarray  # (3,) the command walked over the last interval
    feet_world: np.ndarray  # (4, 3)
    lift_off_xy: np.ndarray  # (4, 2) where each swinging foot left the ground
    swinging: np.ndarray  # (4,) in a swing with the foot in the air (or lifting)
    skipping: np.ndarray  # (4,) in its swing phase, but staying down
    contact: np.ndarray  # (4,)
    standing: bool
    angles: np.ndarray  # (4, 3)
    feet_body: np.ndarray  # (4, 3)
    ik_status: np.ndarray  # (4,) IKStatus of each leg
    beyond_limit: np.ndarray  # (4, 3)


def _problem_kind(status: int) -> ProblemKind:
    if status == IKStatus.INSIDE_INNER_LIMIT:
        return "inside_inner_limit"
    return "joint_limit" if status == IKStatus.JOINT_LIMIT else "out_of_reach"


def _gait_params(base: GaitParams, gait: str) -> GaitParams:
    return base.updated(gait=gait) if gait != base.gait else base


class OnlinePlanner:
    """See the module docstring. Not thread-safe: one caller steps it."""

    def __init__(
        self,
        robot: Robot,
        params: GaitParams,
        limits: DriveLimits | None = None,
        accept: AcceptCheck | None = None,
        gait: str | None = None,
    ):
        self.robot = robot
        self.limits = limits or DriveLimits()
        self.accept = accept
        self.base_params = GaitParams.model_validate(
            {**params.model_dump(), "stride_m": 0.0, "lateral_stride_m": 0.0}
            | {"yaw_rate_rad_s": 0.0, "sway": 0.0}
        )
        self._anchor_xy = robot.stance_anchor_m[:, :2].copy()
        self._knee = np.asarray(self.base_params.knee_sign, dtype=float)
        self._steady: OrderedDict[tuple[float, float, float, str], tuple[float, str | None]] = (
            OrderedDict()
        )
        self._refused_gaits: dict[str, Problem | None] = {}
        name = gait or DriveCommand().gait
        refusal = undrivable_gait(name)
        if refusal:
            raise DriveRefusedError(refusal)
        problem = self._gait_problem(name)
        if problem is not None:
            raise DriveRefusedError(problem)
        self._set_gait(name)
        self._state = self._stand_state(0, 0.0, np.zeros(2), 0.0)
        problem = self._problem(self._state, self._state.angles)
        if problem is not None:
            raise DriveRefusedError(problem)

    # --- queries ------------------------------------------------------------------------------

    @property
    def interval_s(self) -> float:
        return self.base_params.keyframe_interval_s

    @property
    def params(self) -> GaitParams:
        """The gait parameters walked now (velocity fields zero; the command gives them)."""
        return self._params

    @property
    def gait(self) -> str:
        return self._params.gait

    @property
    def standing(self) -> bool:
        return self._state.standing

    # --- stepping -----------------------------------------------------------------------------

    def step(self, command: DriveCommand) -> DriveFrame:
        """The next keyframe under ``command``; raises ``DriveRefusedError`` (and keeps its state)
        when no command gives a feasible one."""
        state = self._state
        clipped: str | None = None
        pending: str | None = None
        if command.gait != self.gait:
            refusal = self._gait_refusal(command.gait)
            if refusal:
                clipped = refusal
            elif state.standing:
                self._set_gait(command.gait)
                state = self._state = replace(state, phase_index=self._start_phase)
            else:
                pending = command.gait
        # A refused gait walks on in the current one; a pending one waits for the stand.
        target = np.zeros(3) if pending is not None else command.velocity
        if np.any(target):
            scale, reason = self._steady_scale(target)
            if reason is not None:
                target = target * scale
                clipped = reason
        step_max = self.limits.max_change(self.interval_s)
        ramped = state.velocity + np.clip(target - state.velocity, -step_max, step_max)
        settle = not np.any(target)
        if state.index == 0:  # the first keyframe is the stand, whatever the command
            ramped, settle = np.zeros(3), True

        candidate = self._advance(state, ramped, settle)
        problem = self._problem(candidate, state.angles) or self._ahead_problem(candidate)
        if problem is not None:
            candidate = self._nearest_feasible(state, ramped, settle, problem)
            clipped = f"the next keyframe was infeasible, command cut back: {problem.message}"
        self._state = candidate
        return DriveFrame(
            index=candidate.index,
            time_s=candidate.time_s,
            joint_angles_rad=candidate.angles,
            feet_body_m=candidate.feet_body,
            feet_world_m=candidate.feet_world,
            contact=candidate.contact,
            body_pose=BodyPose(
                float(candidate.body_xy[0]),
                float(candidate.body_xy[1]),
                float(candidate.yaw_rad),
                self._params.body_height_m,
            ),
            commanded=command.with_velocity(candidate.velocity, self.gait),
            clipped=clipped,
            standing=candidate.standing,
            gait=self.gait,
            phase_index=candidate.phase_index,
            pending_gait=pending,
        )

    def _nearest_feasible(
        self, state: _State, ramped: np.ndarray, settle: bool, problem: Problem
    ) -> _State:
        """The next state at the command nearest ``ramped`` that gives a feasible keyframe:
        along the ramp from the last command, else the last command scaled toward rest."""

        # Nearest with the look ahead (every foot's coming lift-off and touch-down) if one is,
        # else nearest for the next keyframe alone.
        ahead = True

        def feasible(velocity: np.ndarray) -> _State | None:
            candidate = self._advance(state, velocity, settle and not np.any(velocity))
            if self._problem(candidate, state.angles):
                return None
            return None if ahead and self._ahead_problem(candidate) else candidate

        previous = state.velocity
        best = feasible(previous)
        if best is None and feasible(np.zeros(3)) is None:
            ahead = False
            best = feasible(previous)
        if best is not None:
            lo, hi = 0.0, 1.0
            for _ in range(CLIP_BISECTIONS):
                mid = 0.5 * (lo + hi)
                found = feasible(previous + mid * (ramped - previous))
                if found is not None:
                    lo, best = mid, found
                else:
                    hi = mid
            return best
        best = feasible(np.zeros(3))
        if best is None:
            raise DriveRefusedError(problem)
        lo, hi = 0.0, 1.0
        for _ in range(CLIP_BISECTIONS):
            mid = 0.5 * (lo + hi)
            found = feasible(mid * previous)
            if found is not None:
                lo, best = mid, found
            else:
                hi = mid
        return best

    # --- the gait and its steady walks ---------------------------------------------------------

    def _set_gait(self, gait: str) -> None:
        self._params = _gait_params(self.base_params, gait)
        self._offsets = np.asarray(self._params.phase_offsets, dtype=float)
        self._start_phase = self._quiet_phase()

    def _phases(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Leg phase, stance flag and normalised swing time at phase index k, as plan()."""
        p = self._params
        t = (k % p.keyframes) * p.keyframe_interval_s
        u = t / p.period_s + self._offsets
        phase = u - np.floor(u)
        stance = phase < p.duty
        swing_s = np.where(stance, 0.0, (phase - p.duty) / (1.0 - p.duty))
        return phase, stance, swing_s

    def _quiet_phase(self) -> int:
        """The first phase index with the fewest legs part-way through a swing: where a walk
        starts from a stand (every library gait has one with none)."""
        mid_swing = [int(np.count_nonzero(self._phases(k)[2] > 0.0)) for k in range(16)]
        return int(np.argmin(mid_swing))

    def _gait_refusal(self, gait: str) -> str | None:
        """Why ``gait`` cannot walk even in place with these settings, or None."""
        problem = self._gait_problem(gait)
        return None if problem is None else problem.message

    def _gait_problem(self, gait: str) -> Problem | None:
        if gait not in self._refused_gaits:
            problem = self._steady_problem(_gait_params(self.base_params, gait))
            self._refused_gaits[gait] = (
                None
                if problem is None
                else replace(
                    problem,
                    message=f"the {gait} gait cannot walk with these settings: {problem.message}",
                )
            )
        return self._refused_gaits[gait]

    def _steady_problem(self, params: GaitParams) -> Problem | None:
        """The first problem of the steady walk ``plan(params)``, the ``accept`` check's too."""
        steady = plan(params, self.robot)
        if not steady.feasible:
            return steady.problems[0]
        if self.accept is not None:
            refusal = self.accept(steady.joint_angles_rad)
            if refusal is not None:
                joint, detail = refusal
                where = f"joint {joint}: " if joint else ""
                leg = None if joint is None else joint.split("_", 1)[0]
                return Problem(0, leg, joint, "joint_limit", f"{where}{detail}")
        return None

    def _steady_scale(self, target: np.ndarray) -> tuple[float, str | None]:
        """The largest fraction of ``target`` whose steady walk is feasible, and why it is not
        the whole (None when it is)."""
        forward, lateral, yaw = (float(v) for v in target)
        key = (forward, lateral, yaw, self.gait)
        cached = self._steady.get(key)
        if cached is not None:
            return cached
        problem = self._walk_problem(target)
        if problem is None:
            result: tuple[float, str | None] = (1.0, None)
        else:
            lo, hi = 0.0, 1.0
            for _ in range(CLIP_BISECTIONS):
                mid = 0.5 * (lo + hi)
                if self._walk_problem(mid * target) is None:
                    lo = mid
                else:
                    hi = mid
            result = (lo, f"command clipped to {lo:.0%}: {problem}")
        self._steady[key] = result
        while len(self._steady) > STEADY_CACHE_SIZE:
            self._steady.popitem(last=False)
        return result

    def _walk_problem(self, velocity: np.ndarray) -> str | None:
        period = self._params.period_s
        try:
            params = self._params.updated(
                stride_m=float(velocity[0]) * period,
                lateral_stride_m=float(velocity[1]) * period,
                yaw_rate_rad_s=float(velocity[2]),
            )
        except ValidationError as exc:
            first = exc.errors()[0]
            return f"{first['loc'][0]} beyond the planner's range: {first['msg']}"
        problem = self._steady_problem(params)
        return None if problem is None else f"the steady walk at this command: {problem.message}"

    # --- one keyframe -------------------------------------------------------------------------

    def _stand_state(self, index: int, time_s: float, body_xy: np.ndarray, yaw: float) -> _State:
        feet = np.zeros((4, 3))
        feet[:, :2] = body_path.to_world(body_xy, np.asarray(yaw), self._anchor_xy)
        none = np.zeros(4, dtype=bool)
        return self._solved(
            _State(
                index=index,
                phase_index=self._start_phase,
                time_s=time_s,
                body_xy=np.asarray(body_xy, dtype=float),
                yaw_rad=float(yaw),
                velocity=np.zeros(3),
                feet_world=feet,
                lift_off_xy=feet[:, :2].copy(),
                swinging=none,
                skipping=none,
                contact=~none,
                standing=True,
                angles=np.zeros((4, 3)),
                feet_body=np.zeros((4, 3)),
                ik_status=np.zeros(4, dtype=np.int8),
                beyond_limit=np.zeros((4, 3), dtype=bool),
            )
        )

    def _solved(self, state: _State) -> _State:
        feet_body = np.empty((4, 3))
        feet_body[:, :2] = body_path.to_body(
            state.body_xy, np.asarray(state.yaw_rad), state.feet_world[:, :2]
        )
        feet_body[:, 2] = state.feet_world[:, 2] - self._params.body_height_m
        ik = inverse_kinematics(feet_body[None], self.robot, self._knee)
        return replace(
            state,
            feet_body=feet_body,
            angles=ik.angles_rad[0],
            ik_status=ik.status[0],
            beyond_limit=ik.beyond_limit[0],
        )

    def _advance(self, state: _State, velocity: np.ndarray, settle: bool) -> _State:
        """The state one interval on, walking ``velocity`` (not checked)."""
        dt = self.interval_s
        index, time_s = state.index + 1, state.time_s + dt
        if state.standing and not np.any(velocity):
            return replace(self._solved(state), index=index, time_s=time_s)
        vx, vy, w = (float(v) for v in velocity)
        step_xy, step_yaw = body_path.body_pose(vx, vy, w, np.asarray(dt))
        body_xy = state.body_xy + body_path.rotate(step_xy, np.asarray(state.yaw_rad))
        yaw = state.yaw_rad + float(step_yaw)

        skipping = state.skipping.copy()
        if state.standing:  # a walk starts: a leg part-way through its swing phase stays down
            _, stance0, swing0 = self._phases(state.phase_index)
            skipping = ~stance0 & (swing0 > 0.0)
        k = state.phase_index + 1
        phase, stance, swing_s = self._phases(k)
        p = self._params
        # The stance anchor carried by the current twist to the middle of the coming support.
        lead_s = np.where(stance, 0.5 * p.duty - phase, 1.0 - phase + 0.5 * p.duty) * p.period_s
        ahead_xy, ahead_yaw = body_path.body_pose(vx, vy, w, lead_s)
        future_xy = body_path.to_world(body_xy, np.asarray(yaw), ahead_xy)
        target = body_path.to_world(future_xy, yaw + ahead_yaw, self._anchor_xy)

        feet = state.feet_world.copy()
        under = body_path.to_world(body_xy, np.asarray(yaw), self._anchor_xy)
        lifting = ~stance & ~state.swinging & ~skipping
        if settle:
            stays = lifting & (
                np.linalg.norm(feet[:, :2] - under, axis=1) <= self.limits.stand_tolerance_m
            )
            skipping |= stays
            lifting &= ~stays
        lift_off = np.where(lifting[:, None], feet[:, :2], state.lift_off_xy)
        swinging = ~stance & ~skipping
        touching = stance & state.swinging
        skipping &= ~stance
        feet[touching, :2] = target[touching]
        feet[touching, 2] = 0.0
        feet[swinging, :2] = body_path.swing_ground_point(
            lift_off[swinging], target[swinging], swing_s[swinging]
        )
        feet[swinging, 2] = body_path.swing_lift(swing_s[swinging], p.swing_height_m)
        contact = ~swinging

        if settle and not np.any(velocity) and contact.all():
            near = np.linalg.norm(feet[:, :2] - under, axis=1) <= self.limits.stand_tolerance_m
            if near.all():
                stood = self._stand_state(index, time_s, body_xy, yaw)
                return self._solved(replace(stood, feet_world=feet))
        return self._solved(
            _State(
                index=index,
                phase_index=k,
                time_s=time_s,
                body_xy=body_xy,
                yaw_rad=yaw,
                velocity=np.asarray(velocity, dtype=float),
                feet_world=feet,
                lift_off_xy=lift_off,
                swinging=swinging,
                skipping=skipping,
                contact=contact,
                standing=False,
                angles=state.angles,
                feet_body=state.feet_body,
                ik_status=state.ik_status,
                beyond_limit=state.beyond_limit,
            )
        )

    def _ahead_problem(self, state: _State) -> Problem | None:
        """A problem the command held from ``state`` on meets before every foot has stepped
        once more: each foot's coming (or current) swing at its keyframes from lift-off to
        touch-down, and the end of the support after it (reach, joint limits, the servo's
        speed between those keyframes, the ``accept`` check)."""
        if state.standing:
            return None
        p = self._params
        vx, vy, w = (float(v) for v in state.velocity)
        phase, stance, swing_now = self._phases(state.phase_index)
        t0 = p.swing_time_s
        down = state.contact & ~state.skipping & stance
        swinging = state.swinging
        # When each leg's swing starts (s), from where, and where the held twist lands it.
        lift_s = np.where(swinging, -swing_now * t0, (p.duty - phase) * p.period_s)
        lift_xy = np.where(swinging[:, None], state.lift_off_xy, state.feet_world[:, :2])
        mid_xy, mid_yaw = body_path.body_pose(vx, vy, w, lift_s + t0 + 0.5 * p.duty * p.period_s)
        here = np.asarray(state.yaw_rad)
        landing = body_path.to_world(
            body_path.to_world(state.body_xy, here, mid_xy),
            state.yaw_rad + mid_yaw,
            self._anchor_xy,
        )
        # Each coming swing at its keyframes (from now for a foot in the air), then the end of
        # the support after it.
        step_s = self.interval_s / t0
        count = int(np.ceil(1.0 / step_s)) + 2
        start_s = np.where(swinging, swing_now, 0.0)
        unclipped = start_s + np.arange(count)[:, None] * step_s  # (samples, legs)
        s_all = np.concatenate((np.minimum(unclipped, 1.0), np.ones((1, 4))))
        times = np.concatenate((lift_s + unclipped * t0, (lift_s + t0 + p.duty * p.period_s)[None]))
        feet_world = body_path.swing_ground_point(lift_xy, landing, s_all)
        ahead_xy, ahead_yaw = body_path.body_pose(vx, vy, w, times)
        body_xy = body_path.to_world(state.body_xy, here, ahead_xy)
        feet_body = np.empty((*times.shape, 3))
        feet_body[..., :2] = body_path.to_body(body_xy, state.yaw_rad + ahead_yaw, feet_world)
        feet_body[..., 2] = body_path.swing_lift(s_all, p.swing_height_m) - p.body_height_m
        checked = np.broadcast_to(down | swinging, s_all.shape)
        ik = inverse_kinematics(feet_body, self.robot, self._knee)
        bad = (ik.status != IKStatus.OK) & checked
        if not bad.any():
            # The servo's speed from keyframe to keyframe of each coming swing.
            speed = np.abs(np.diff(ik.angles_rad[:count], axis=0)) / self.interval_s
            fast = (speed.max(axis=-1) > self.robot.max_joint_speed_rad_s) & checked[1:count]
            if fast.any():
                row, leg = (int(v) for v in np.argwhere(fast)[0])
                fastest = int(np.argmax(speed[row, leg]))
                detail = (
                    f"held, this command needs {speed[row, leg, fastest]:.2f} rad/s "
                    f"{max(times[row + 1, leg], 0.0):.2f} s ahead, the servo tops out at "
                    f"{self.robot.max_joint_speed_rad_s:.2f} rad/s"
                )
                return _located("joint_speed", state.index, state.time_s, leg, fastest, detail)
        if bad.any():
            row, leg = (int(v) for v in np.argwhere(bad)[0])
            joint = None
            beyond = ik.beyond_limit[row, leg]
            if ik.status[row, leg] == IKStatus.JOINT_LIMIT and beyond.any():
                joint = int(np.argmax(beyond))
            detail = (
                f"held, this command takes the foot {ik_status_text(ik.status[row, leg])} "
                f"{max(times[row, leg], 0.0):.2f} s ahead"
            )
            return _located(
                _problem_kind(ik.status[row, leg]), state.index, state.time_s, leg, joint, detail
            )
        if self.accept is not None:
            angles = np.where(checked[..., None], ik.angles_rad, state.angles)  # (samples, 4, 3)
            refusal = self.accept(angles)
            if refusal is not None:
                joint_name, detail = refusal
                leg_index, joint_index = _joint_indices(joint_name)
                detail = f"held, this command reaches {detail} within a step"
                return _located(
                    "joint_limit", state.index, state.time_s, leg_index, joint_index, detail
                )
        return None

    def _problem(self, state: _State, previous_angles: np.ndarray) -> Problem | None:
        """The first reason ``state``'s keyframe may not be sent, or None."""
        frame, t = state.index, state.time_s
        status = state.ik_status
        for leg in np.flatnonzero(
            (status == IKStatus.OUT_OF_REACH) | (status == IKStatus.INSIDE_INNER_LIMIT)
        ).tolist():
            kind: ProblemKind = (
                "out_of_reach" if status[leg] == IKStatus.OUT_OF_REACH else "inside_inner_limit"
            )
            detail = f"the foot target is {ik_status_text(status[leg])}"
            return _located(kind, frame, t, leg, None, detail)
        angles = state.angles
        lower, upper = self.robot.joint_lower_rad, self.robot.joint_upper_rad
        beyond = state.beyond_limit & (status == IKStatus.JOINT_LIMIT)[:, None]
        for leg, joint in np.argwhere(beyond).tolist():
            value = angles[leg, joint]
            bound = (
                f"< {lower[leg, joint]:.3f}"
                if value < lower[leg, joint]
                else f"> {upper[leg, joint]:.3f}"
            )
            detail = f"angle {value:.3f} rad {bound} rad limit"
            return _located("joint_limit", frame, t, leg, joint, detail)
        speed = np.abs(angles - previous_angles) / self.interval_s
        top = self.robot.max_joint_speed_rad_s
        if speed.max() > top:
            leg, joint = (int(v) for v in np.unravel_index(int(np.argmax(speed)), speed.shape))
            detail = (
                f"needs {speed[leg, joint]:.2f} rad/s to reach this keyframe, the servo tops "
                f"out at {top:.2f} rad/s"
            )
            return _located("joint_speed", frame, t, leg, joint, detail)
        if not state.contact.any():
            return _located("no_support", frame, t, None, None, "no foot on the ground")
        if self.accept is not None:
            refusal = self.accept(angles[None])
            if refusal is not None:
                joint_name, detail = refusal
                leg_index, joint_index = _joint_indices(joint_name)
                return _located("joint_limit", frame, t, leg_index, joint_index, detail)
        return None
