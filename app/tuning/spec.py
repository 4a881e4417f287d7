"""What a study optimises (``TuningSpec``) and how one is set up from a start gait and options.

The spec is stored with the study (``app.tuning.study``) so every process that joins it
evaluates the same thing. ``make_spec`` checks every option and raises ``TuningError`` with one
line naming it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from app.model.geometry import Robot
from app.physics.playback import Interpolation
from app.physics.settings import SimulationSettings
from app.planning.gait import GaitParams
from app.tuning.score import ScoreSettings
from app.tuning.space import (
    MAX_TARGET_LATERAL_SPEED_MPS,
    MAX_TARGET_SPEED_MPS,
    MAX_TARGET_YAW_RATE_RAD_S,
    Bounds,
    ParamRange,
    TuningError,
    encode_value,
    gait_values,
    search_space,
    short_name,
    start_fields,
)
from app.tuning.worlds import PerturbationRanges, World, draw_worlds

SPEC_FORMAT: Literal["trotter-tuning/1"] = "trotter-tuning/1"
DEFAULT_WORLDS = 8
DEFAULT_CYCLES = 4
# Trials a new study evaluates right after the start, where their parameters are free: the
# balance aids the balance benchmark (docs/physics_and_balance.md) measured to walk (knees
# flipped forward, a short four-foot overlap, a low swing), and the quick long-duty trot that a
# grid over period, duty and swing height found to yaw least in the perturbed worlds. Each
# changes only what is free, within its bounds.
SUGGESTED_STARTS: tuple[dict[str, float | str], ...] = (
    {"knee_sign": "flipped", "duty": 0.55, "swing_height_m": 0.01, "sway": 0.0},
    {"knee_sign": "flipped", "duty": 0.55, "swing_height_m": 0.015, "sway": 0.0},
    {"knee_sign": "flipped", "duty": 0.68, "period_s": 0.5, "swing_height_m": 0.01, "sway": 0.0},
)


def robot_digest(robot: Robot) -> str:
    """A short hash of the robot's URDF and servo: studies are only shared by the same robot."""
    text = robot.urdf_path.read_bytes() + repr(robot.servo).encode()
    return hashlib.sha256(text).hexdigest()[:16]


class TuningSpec(BaseModel):
    """Everything that defines what a study optimises (see the module docstring)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    format: Literal["trotter-tuning/1"] = SPEC_FORMAT
    robot: str = Field(description="Robot name")
    robot_digest: str = Field(description="Hash of the robot's URDF and servo")
    target_speed_mps: float = Field(
        gt=0.0, le=MAX_TARGET_SPEED_MPS, description="Target body speed (m/s)"
    )
    target_lateral_speed_mps: float = Field(
        0.0,
        ge=-MAX_TARGET_LATERAL_SPEED_MPS,
        le=MAX_TARGET_LATERAL_SPEED_MPS,
        description="Target lateral speed, > 0 to the left (m/s)",
    )
    target_yaw_rate_rad_s: float = Field(
        0.0,
        ge=-MAX_TARGET_YAW_RATE_RAD_S,
        le=MAX_TARGET_YAW_RATE_RAD_S,
        description="Target yaw rate, > 0 turning left (rad/s)",
    )
    start: GaitParams = Field(description="Start gait: the fixed parameters' values")
    free: tuple[ParamRange, ...] = Field(min_length=1, description="Free parameters, bounds")
    worlds: tuple[World, ...] = Field(min_length=1, description="The perturbed worlds")
    world_seed: int = Field(description="Seed the worlds were drawn with")
    simulation: SimulationSettings = Field(description="How each world is simulated")
    score: ScoreSettings = Field(description="How a candidate is scored")
    suggested: tuple[dict[str, float | str], ...] = Field(
        (), description="Trials evaluated after the start (free values), see SUGGESTED_STARTS"
    )

    def key(self) -> str:
        text = json.dumps(self.model_dump(mode="json"), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:8]

    def default_study_name(self) -> str:
        return f"{self.robot}-{self.target_speed_mps:g}mps-{self.key()}"

    def start_values(self) -> dict[str, float | str]:
        """The start gait's values of the free parameters (the first trial of a study)."""
        return free_values(self.start, self.free)


def free_values(start: GaitParams, space: tuple[ParamRange, ...]) -> dict[str, float | str]:
    """``start``'s values of the parameters in ``space``, as trial values (a knee choice's
    name; the tuner's own parameters at their start values)."""
    data = start_fields(start)
    return {p.name: encode_value(p.name, data[p.name]) for p in space}


def _first_error(exc: ValidationError) -> str:
    first = exc.errors()[0]
    return f"{'.'.join(str(p) for p in first['loc'])}: {first['msg']}"


def make_spec(
    robot: Robot,
    start: GaitParams,
    *,
    target_speed_mps: float | None = None,
    free: tuple[str, ...] | None = None,
    bounds: Mapping[str, Bounds] | None = None,
    target_lateral_speed_mps: float | None = None,
    target_yaw_rate_rad_s: float | None = None,
    worlds: int = DEFAULT_WORLDS,
    world_seed: int = 0,
    cycles: int = DEFAULT_CYCLES,
    interpolation: Interpolation = "linear",
    quantile: float = 1.0,
    ranges: PerturbationRanges | None = None,
    suggest: bool = True,
) -> TuningSpec:
    """A spec from the start gait and the options (defaults: see docs/tuning.md).

    ``target_speed_mps`` defaults to the start gait's speed (stride / period: the paper's
    0.1 m/s), the lateral speed to its lateral stride / period and the yaw rate to its own.
    Every free parameter's start value must lie inside its bounds. ``suggest``: evaluate
    ``SUGGESTED_STARTS`` after the start.
    """
    from app.physics.model import robot_mass_kg

    target = start.body_speed_mps if target_speed_mps is None else target_speed_mps
    if not 0.0 < target <= MAX_TARGET_SPEED_MPS:
        raise TuningError(
            f"target speed {target:g} m/s: must be above 0 and at most {MAX_TARGET_SPEED_MPS:g}"
        )
    lateral = (
        start.lateral_speed_mps if target_lateral_speed_mps is None else target_lateral_speed_mps
    )
    if not abs(lateral) <= MAX_TARGET_LATERAL_SPEED_MPS:
        raise TuningError(
            f"target lateral speed {lateral:g} m/s: must be -{MAX_TARGET_LATERAL_SPEED_MPS:g} "
            f"to {MAX_TARGET_LATERAL_SPEED_MPS:g}"
        )
    yaw_rate = start.yaw_rate_rad_s if target_yaw_rate_rad_s is None else target_yaw_rate_rad_s
    if not abs(yaw_rate) <= MAX_TARGET_YAW_RATE_RAD_S:
        raise TuningError(
            f"target yaw rate {yaw_rate:g} rad/s: must be -{MAX_TARGET_YAW_RATE_RAD_S:g} "
            f"to {MAX_TARGET_YAW_RATE_RAD_S:g}"
        )
    if not 1 <= worlds <= 64:
        raise TuningError(f"worlds {worlds}: must be 1-64")
    space = search_space(robot, free, bounds)
    # The command always follows the targets, the start's too.
    try:
        start = start.updated(
            stride_m=target * start.period_s,
            lateral_stride_m=lateral * start.period_s,
            yaw_rate_rad_s=yaw_rate,
        )
    except ValidationError as exc:
        raise TuningError(f"start gait at the target speeds: {_first_error(exc)}") from None
    values = free_values(start, space)
    for p in space:
        value = values[p.name]
        if not p.contains(value):
            shown = value if isinstance(value, str) else f"{value:g}"
            raise TuningError(
                f"{short_name(p.name)}: the start value {shown} is outside the "
                f"{'choices' if p.kind == 'categorical' else 'bounds'} {p.text()} "
                "(change the start or the bounds)"
            )
    try:
        simulation = SimulationSettings(cycles=cycles, interpolation=interpolation)
        score = ScoreSettings(quantile=quantile)
    except ValidationError as exc:
        raise TuningError(_first_error(exc)) from None
    drawn = draw_worlds(
        worlds, world_seed, robot_mass_kg(robot), ranges, nominal_friction=simulation.friction
    )
    try:
        return TuningSpec(
            robot=robot.name,
            robot_digest=robot_digest(robot),
            target_speed_mps=target,
            target_lateral_speed_mps=lateral,
            target_yaw_rate_rad_s=yaw_rate,
            start=start,
            free=space,
            worlds=drawn,
            world_seed=world_seed,
            simulation=simulation,
            score=score,
            suggested=suggestions(start, space) if suggest else (),
        )
    except ValidationError as exc:
        raise TuningError(_first_error(exc)) from None


def suggestions(
    start: GaitParams, space: tuple[ParamRange, ...]
) -> tuple[dict[str, float | str], ...]:
    """``SUGGESTED_STARTS`` on the free parameters: the start's values with a suggestion's
    free ones, inside the bounds, valid, and each different from the start and the others."""
    first = free_values(start, space)
    found: list[dict[str, float | str]] = []
    for suggestion in SUGGESTED_STARTS:
        values = dict(first)
        values.update({n: v for n, v in suggestion.items() if n in values})
        if values == first or values in found:
            continue
        if not all(p.contains(values[p.name]) for p in space):
            continue
        try:
            start.updated(**gait_values(values))
        except (ValidationError, TuningError):
            continue
        found.append(values)
    return tuple(found)
