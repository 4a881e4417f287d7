"""What the tuner may change: the scalar fields of ``GaitParams``, read from the model itself,
and the knee branch as a choice.

Every ``float`` or ``int`` field of ``GaitParams`` is tunable, so a field added to the gait (the
balance-aware ``sway``, say) can be tuned as soon as it exists. Its search bounds are, in order:
the user's, a default below (some depend on the robot's legs), or the field's own validation
limits when both are finite. The command is not free: at a target speed v the stride is v · T
(section 4.2 of the paper: v = a / T), so it follows the period; the lateral stride is the
target lateral speed × T and the yaw rate is the target yaw rate.

One tunable is the tuner's, not a gait field: ``speed_gain``, the planned speed over the target
speed (stride = gain × target speed × T). Feet slip a little in every step, so a gait planned
at exactly the target walks a few per cent slower; the gain lets the search plan a little
faster so that the robot walks at the target, which is what the score measures. The start gait
has a gain of 1, and so does a study that leaves it fixed.

``knee_sign`` (the knee branch per leg, LF, RF, RH, LH) is a categorical parameter: its choices
are ``as_built`` (+1 on every leg, the paper's for the built-in robot), ``flipped`` (-1 on
every leg), ``front_flipped`` and ``hind_flipped``; a user may narrow them, or name any other
sign pattern as ``1,-1,1,-1``. In a trial's values it is the choice's name (Optuna's
categorical distributions take strings); ``gait_values`` turns it back into the field's tuple.

Names may be given as the field (``swing_height_m``), without its unit suffix
(``swing_height``), or as the command-line flag (``swing-height``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import annotated_types
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from app.core.errors import UserError
from app.model.geometry import Robot
from app.planning.default_gait import DefaultGaitError, robot_default_gait
from app.planning.gait import GaitParams

Kind = Literal["float", "int", "categorical"]
KneeSigns = tuple[int, int, int, int]

# Set by the targets (speed, lateral speed, yaw rate), never free.
DERIVED: dict[str, str] = {
    "stride_m": "the stride is not free, it is target speed × period",
    "lateral_stride_m": "the lateral stride is not free, it is target lateral speed × period",
    "yaw_rate_rad_s": "the yaw rate is not free, it is the target yaw rate",
}
# Free unless the user says otherwise (those GaitParams has).
DEFAULT_FREE: tuple[str, ...] = (
    "swing_height_m",
    "duty",
    "period_s",
    "body_height_m",
    "sway",
    "knee_sign",
    "speed_gain",
)
# The tuner's own parameters (not GaitParams fields): name -> (limits, description, start value).
TUNER_PARAMS: dict[str, tuple[tuple[float, float], str, float]] = {
    "speed_gain": (
        (0.5, 2.0),
        "Planned speed over the target speed: stride = gain × target speed × period",
        1.0,
    ),
}
# The knee branch's named choices (LF, RF, RH, LH); see the module docstring.
KNEE_CHOICES: dict[str, KneeSigns] = {
    "as_built": (1, 1, 1, 1),
    "flipped": (-1, -1, -1, -1),
    "front_flipped": (-1, -1, 1, 1),
    "hind_flipped": (1, 1, -1, -1),
}
# Categorical fields: name -> their default choices.
CATEGORICAL: dict[str, tuple[str, ...]] = {"knee_sign": tuple(KNEE_CHOICES)}
# Other names users may write for a field.
ALIASES: dict[str, str] = {"knee_branch": "knee_sign", "knees": "knee_sign"}
# The targets a tuning may be given (magnitudes; the speed above 0, the others either sign).
MAX_TARGET_SPEED_MPS = 2.0
MAX_TARGET_LATERAL_SPEED_MPS = 1.0
MAX_TARGET_YAW_RATE_RAD_S = 6.0
# Default search bounds where the field's own limits are far wider than a useful search.
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "duty": (0.5, 0.7),  # below 0.5 a trot has instants with no foot down
    # Short periods with a long duty walk straightest in the perturbed worlds (docs/tuning.md).
    "period_s": (0.4, 1.4),
    "keyframes": (10, 50),
    "speed_gain": (0.9, 1.2),
}
_UNIT_SUFFIXES = ("_rad_s", "_mps", "_m", "_s", "_rad", "_deg", "_kg", "_hz")


class TuningError(UserError, ValueError):
    """A tuning cannot be set up as asked; the message is one line for the user."""


@dataclass(frozen=True)
class Tunable:
    """One tunable field of ``GaitParams`` and its validation limits."""

    name: str
    kind: Kind
    lower: float | None  # the field's limit, or None
    upper: float | None
    lower_open: bool  # the limit itself is not allowed (gt / lt)
    upper_open: bool
    description: str
    choices: tuple[str, ...] = ()  # a categorical field's default choices

    @property
    def short_name(self) -> str:
        return short_name(self.name)

    def allows(self, value: float) -> bool:
        if self.lower is not None and (
            value < self.lower or (self.lower_open and value == self.lower)
        ):
            return False
        return not (
            self.upper is not None
            and (value > self.upper or (self.upper_open and value == self.upper))
        )

    def limits_text(self) -> str:
        low = "-inf" if self.lower is None else f"{self.lower:g}"
        high = "inf" if self.upper is None else f"{self.upper:g}"
        return f"{'(' if self.lower_open else '['}{low}, {high}{')' if self.upper_open else ']'}"


def short_name(name: str) -> str:
    """``swing_height_m`` -> ``swing_height``."""
    for suffix in _UNIT_SUFFIXES:
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return name


def tunables() -> dict[str, Tunable]:
    """Every tunable field of ``GaitParams`` by name, in the model's field order."""
    found: dict[str, Tunable] = {}
    for name, info in GaitParams.model_fields.items():
        if name in CATEGORICAL:
            found[name] = Tunable(
                name, "categorical", None, None, False, False, info.description or name,
                CATEGORICAL[name],
            )  # fmt: skip
            continue
        if name in DERIVED or info.annotation not in (float, int):
            continue
        lower = upper = None
        lower_open = upper_open = False
        for rule in info.metadata:
            if isinstance(rule, annotated_types.Ge):
                lower = float(rule.ge)  # type: ignore[arg-type]  # GaitParams' limits are numbers
            elif isinstance(rule, annotated_types.Gt):
                lower, lower_open = float(rule.gt), True  # type: ignore[arg-type]  # as above
            elif isinstance(rule, annotated_types.Le):
                upper = float(rule.le)  # type: ignore[arg-type]  # as above
            elif isinstance(rule, annotated_types.Lt):
                upper, upper_open = float(rule.lt), True  # type: ignore[arg-type]  # as above
        kind: Kind = "int" if info.annotation is int else "float"
        found[name] = Tunable(
            name, kind, lower, upper, lower_open, upper_open, info.description or name
        )
    for name, ((lower, upper), description, _start) in TUNER_PARAMS.items():
        found[name] = Tunable(name, "float", lower, upper, False, False, description)
    return found


def start_fields(params: GaitParams) -> dict[str, object]:
    """``params``' fields plus the tuner's own parameters at their start values."""
    return params.model_dump() | {name: start for name, (_, _, start) in TUNER_PARAMS.items()}


def resolve_name(name: str) -> str:
    """The tunable a user's name means; ``TuningError`` naming the choices if none."""
    wanted = name.strip().replace("-", "_")
    wanted = ALIASES.get(wanted, wanted)
    for derived, why in DERIVED.items():
        if wanted in (derived, short_name(derived)):
            raise TuningError(f"{name}: {why}")
    for field, tunable in tunables().items():
        if wanted in (field, tunable.short_name):
            return field
    choices = ", ".join(t.short_name for t in tunables().values())
    raise TuningError(f"{name}: not a tunable gait parameter (choose from {choices})")


def default_free() -> tuple[str, ...]:
    """The default free set: those of ``DEFAULT_FREE`` that ``GaitParams`` has."""
    names = tunables()
    return tuple(name for name in DEFAULT_FREE if name in names)


def default_bounds(name: str, robot: Robot) -> tuple[float, float] | None:
    """The default search bounds of field ``name``, or None if it has none.

    They scale to the robot: the body and swing heights to its legs, and for a robot whose
    default gait is its own (``app.planning.default_gait``; not the paper's experiment) the period
    and the heights round that default, so its first trial, the default, lies inside them."""
    tunable = tunables()[name]
    if robot.paper is not None:
        legs = robot.l2_m + robot.l3_m
        # From a crouch to nearly straight legs: foot h + L1 + (0.5 .. 0.85)(L2 + L3) below.
        body_height = (
            round(robot.h_m + robot.l1_m + 0.5 * legs, 4),
            round(robot.h_m + robot.l1_m + 0.85 * legs, 4),
        )
    else:  # any other leg: about the height it stands at comfortably
        legs = float(np.min(robot.legs.thigh_length_m + robot.legs.shank_length_m))
        stand = robot.default_body_height_m
        body_height = (round(stand - 0.2 * legs, 4), round(stand + 0.15 * legs, 4))
    robot_bounds = {
        "body_height_m": body_height,
        "swing_height_m": (0.005, round(0.3 * legs, 4)),
    }
    robot_bounds.update(_round_the_default(robot, legs))
    if name in robot_bounds:
        return robot_bounds[name]
    if name in DEFAULT_BOUNDS:
        return DEFAULT_BOUNDS[name]
    if tunable.kind == "categorical" or tunable.lower is None or tunable.upper is None:
        return None
    low, high = tunable.lower, tunable.upper
    # An open limit is not a value: step just inside it.
    if tunable.lower_open:
        low = math.nextafter(low, high) if tunable.kind == "float" else math.floor(low) + 1
    if tunable.upper_open:
        high = math.nextafter(high, low) if tunable.kind == "float" else math.ceil(high) - 1
    return low, high


def _round_the_default(robot: Robot, legs_m: float) -> dict[str, tuple[float, float]]:
    """Bounds round a robot's own default gait (none for the paper's experiment, or none).

    The default's period is the quickest its servos allow with a margin (70 % of their top
    speed) and its stride 70 % of the longest that fits; at the default speed the stride
    follows the period, so 0.7 to 1.4 times the default period spans both edges."""
    try:
        start = robot_default_gait(robot)
    except DefaultGaitError:
        return {}
    if start == GaitParams():
        return {}
    height, swing, period = start.body_height_m, start.swing_height_m, start.period_s
    return {
        "body_height_m": (round(height - 0.25 * legs_m, 4), round(height + 0.1 * legs_m, 4)),
        "swing_height_m": (
            round(min(0.005, 0.5 * swing), 4),
            round(max(0.3 * legs_m, 1.5 * swing), 4),
        ),
        "period_s": (round(max(0.7 * period, 0.2), 2), round(max(1.4 * period, 0.6), 2)),
    }


def knee_choice(signs: tuple[int, ...]) -> str:
    """The choice that names a knee sign pattern: ``flipped``, or ``1,-1,1,-1``."""
    for label, pattern in KNEE_CHOICES.items():
        if tuple(signs) == pattern:
            return label
    return ",".join(str(int(s)) for s in signs)


def knee_signs(choice: str) -> KneeSigns:
    """A knee choice's signs: a name of ``KNEE_CHOICES``, one sign for all legs, or four."""
    text = choice.strip()
    if text in KNEE_CHOICES:
        return KNEE_CHOICES[text]
    try:
        signs = [int(part) for part in text.split(",")]
    except ValueError:
        signs = []
    if len(signs) == 1:
        signs *= 4
    if len(signs) != 4 or any(s not in (-1, 1) for s in signs):
        raise TuningError(
            f"knee_sign choice {choice!r}: name one of {', '.join(KNEE_CHOICES)}, or give 1, -1 "
            "or four signs such as 1,1,-1,-1"
        )
    return (signs[0], signs[1], signs[2], signs[3])


def encode_value(name: str, value: object) -> float | str:
    """A gait field's value as a trial value: a categorical field's choice name."""
    if name == "knee_sign":
        return knee_choice(tuple(value))  # type: ignore[arg-type]  # a knee sign tuple
    return value  # type: ignore[return-value]  # a scalar field's number


def gait_values(values: dict[str, float | str]) -> dict[str, object]:
    """Trial values as ``GaitParams`` field values (a knee choice becomes its signs; the
    tuner's own parameters are left out)."""
    return {
        name: knee_signs(value) if name == "knee_sign" and isinstance(value, str) else value
        for name, value in values.items()
        if name not in TUNER_PARAMS
    }


class ParamRange(BaseModel):
    """One free parameter and its search bounds (SI units, the field's own) or its choices."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    name: str = Field(description="GaitParams field")
    kind: Kind = "float"
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = Field((), description="A categorical parameter's choices")

    @model_validator(mode="after")
    def _ordered(self) -> ParamRange:
        if self.kind == "categorical":
            if not self.choices or len(set(self.choices)) != len(self.choices):
                raise ValueError(f"{short_name(self.name)}: give distinct choices")
            return self
        if self.low is None or self.high is None or not self.low < self.high:
            raise ValueError(f"{short_name(self.name)}: the lower bound must be below the upper")
        return self

    def contains(self, value: float | str) -> bool:
        """Whether a trial value lies in the bounds, or is one of the choices."""
        if self.kind == "categorical":
            return value in self.choices
        assert self.low is not None and self.high is not None
        return isinstance(value, int | float) and self.low <= value <= self.high

    def text(self) -> str:
        """The bounds as users write them: ``0.005:0.02``, or ``flipped|as_built``."""
        if self.kind == "categorical":
            return "|".join(self.choices)
        return f"{self.low:g}:{self.high:g}"


Bounds = tuple[float, float] | tuple[str, ...]


def parse_bounds(text: str) -> tuple[str, Bounds]:
    """``swing_height=0.005:0.02`` -> (``swing_height_m``, (0.005, 0.02));
    ``knees=flipped|as_built`` -> (``knee_sign``, (``flipped``, ``as_built``))."""
    name, sep, span = text.partition("=")
    if sep and tunables()[resolve_name(name)].kind == "categorical":
        return resolve_name(name), tuple(c.strip() for c in span.split("|"))
    low_text, colon, high_text = span.partition(":")
    if not sep or not colon:
        raise TuningError(f"{text}: bounds are name=low:high, e.g. swing_height=0.005:0.02")
    field = resolve_name(name)
    try:
        low, high = float(low_text), float(high_text)
    except ValueError:
        raise TuningError(f"{text}: low and high must be numbers") from None
    if not (math.isfinite(low) and math.isfinite(high)):
        raise TuningError(f"{text}: low and high must be finite")
    return field, (low, high)


def _choices(tunable: Tunable, given: Bounds | None) -> ParamRange:
    """A categorical parameter's range: the given choices (checked, named canonically)."""
    if given is None:
        return ParamRange(name=tunable.name, kind="categorical", choices=tunable.choices)
    names = []
    for choice in given:
        if not isinstance(choice, str):
            raise TuningError(f"{tunable.short_name}: give choices, such as flipped|as_built")
        names.append(knee_choice(knee_signs(choice)))
    if not names or len(set(names)) != len(names):
        raise TuningError(f"{tunable.short_name}: give distinct choices")
    return ParamRange(name=tunable.name, kind="categorical", choices=tuple(names))


def search_space(
    robot: Robot,
    free: tuple[str, ...] | None = None,
    bounds: Mapping[str, Bounds] | None = None,
) -> tuple[ParamRange, ...]:
    """The free parameters with their bounds (or choices), checked against the fields' limits.

    ``free``: names as users write them (None: ``default_free()``); ``bounds``: by name, for
    free parameters only: (low, high), or a categorical one's choices. Raises ``TuningError``
    with one line naming the parameter.
    """
    fields = tunables()
    names = default_free() if free is None else tuple(dict.fromkeys(resolve_name(n) for n in free))
    if not names:
        raise TuningError("nothing to tune: give at least one free parameter")
    given: dict[str, Bounds] = {}
    for name, span in (bounds or {}).items():
        field = resolve_name(name)
        if field not in names:
            raise TuningError(
                f"{short_name(field)}: bounds given for a parameter that is not free "
                "(add it to the free parameters)"
            )
        given[field] = span
    ranges = []
    for name in names:
        tunable = fields[name]
        if tunable.kind == "categorical":
            ranges.append(_choices(tunable, given.get(name)))
            continue
        found = given.get(name) or default_bounds(name, robot)
        if found is None:
            raise TuningError(f"{tunable.short_name}: has no default bounds, give them")
        if len(found) != 2 or not all(isinstance(v, int | float) for v in found):
            raise TuningError(f"{tunable.short_name}: bounds are two numbers, low and high")
        low, high = float(found[0]), float(found[1])
        if tunable.kind == "int" and not (float(low).is_integer() and float(high).is_integer()):
            raise TuningError(f"{tunable.short_name}: whole-number bounds, it is an integer")
        for value in (low, high):
            if not tunable.allows(value):
                raise TuningError(
                    f"{tunable.short_name}: bound {value:g} is outside its limits "
                    f"{tunable.limits_text()}"
                )
        try:
            ranges.append(ParamRange(name=name, kind=tunable.kind, low=low, high=high))
        except ValueError as exc:  # pydantic's ValidationError is one
            raise TuningError(f"{tunable.short_name}: lower bound must be below the upper") from exc
    return tuple(ranges)
