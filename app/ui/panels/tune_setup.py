"""What the designer's Tune panel starts, applies and saves, without the GUI.

A tuning starts through ``Session.tuning`` as ``POST /api/tune/start`` does (``make_spec`` from
the session's robot and gait, then ``TuningManager.start``), from the targets (speed, yaw rate,
lateral speed), free parameters and bounds in friendly units and a budget. "Apply" makes the
best gait the session's, as ``POST /api/tune/apply`` does. "Save as preset" writes the best gait
through ``app.planning.presets`` with its figures and source (``app.tuning.preset``, as ``trotter
tune`` does), and never replaces a preset that exists.

The tunable parameters are the tuner's own (``app.tuning.space.tunables``: every scalar gait
field but the command, which the targets set, plus the knee branch and the speed gain); each
is shown in the unit of its gait slider (cm, s, %, °/s), with the tuner's default bounds as the
start of its range slider; the knee branch has a tick per choice instead (the choices it may
try, passed as ``--bounds knees=…`` would be). Left as shown, the setup is exactly
``trotter tune``'s default (the same spec, so the same study): the targets default to the start
gait's own command, taken at full precision. Bad values raise ``TuningError`` with one line
naming the control.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from app.model.geometry import Robot
from app.planning.gait import GaitParams
from app.planning.presets import PresetError, list_presets, save_preset
from app.tuning.space import (
    MAX_TARGET_LATERAL_SPEED_MPS,
    MAX_TARGET_SPEED_MPS,
    MAX_TARGET_YAW_RATE_RAD_S,
    Bounds,
    TuningError,
    default_bounds,
    default_free,
    encode_value,
    short_name,
    tunables,
)
from app.ui.controls import GAIT_FIELDS

if TYPE_CHECKING:
    from app.runtime.session import Session
    from app.tuning.spec import TuningSpec
    from app.tuning.study import TrialRecord
    from app.tuning.tuner import TuningRun

PRESET_TOOL = "trotter designer (Tune panel)"

DEFAULT_TRIALS = 100
DEFAULT_WORLDS = 8  # app.tuning.spec's defaults, without importing it (it loads the physics)
DEFAULT_CYCLES = 4
MAX_TARGET_SPEED_CM_S = 100.0 * MAX_TARGET_SPEED_MPS
# The turning and sideways targets' display units.
YAW_RATE_SCALE = 180.0 / math.pi  # °/s per rad/s, as the gait's yaw rate slider
LATERAL_SPEED_SCALE = 100.0  # cm/s per m/s


def available_cores() -> int:
    """The cores this process may run on: the default number of workers."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class TuneParam:
    """One tunable gait field as the panel shows it: label, unit scale and range slider."""

    field: str  # GaitParams field
    label: str  # with the unit: "Swing height (cm)"
    scale: float  # display value = SI value × scale
    step: float  # display units
    minimum: float  # the range slider's ends, display units
    maximum: float
    default_low: float  # the tuner's default bounds, display units
    default_high: float
    integer: bool
    free_by_default: bool
    choices: tuple[str, ...] = ()  # a choice (the knee branch): a tick per choice, no range

    @property
    def is_choice(self) -> bool:
        return bool(self.choices)

    @property
    def name(self) -> str:
        """The label without its unit: "Swing height"."""
        return self.label.split(" (")[0]

    @property
    def free_label(self) -> str:
        return f"Free: {self.name}"

    @property
    def bounds_label(self) -> str:
        """ "Swing height bounds (cm)"; a label without a unit gets none."""
        unit = self.label[len(self.name) :].strip()
        return f"{self.name} bounds {unit}".rstrip()

    def choice_label(self, choice: str) -> str:
        """ "Try knees: front flipped": the tick that lets the tuner try ``choice``."""
        return f"Try {self.name.lower()}: {choice.replace('_', ' ')}"

    def to_si(self, shown: float) -> float:
        value = shown / self.scale
        return float(round(value)) if self.integer else value

    def to_display(self, value_si: float) -> float:
        return round(value_si * self.scale, 6)


def _span(low: float, high: float, scale: float) -> tuple[float, float]:
    a, b = low * scale, high * scale
    return (a, b) if a <= b else (b, a)


def tune_params(robot: Robot) -> tuple[TuneParam, ...]:
    """Every tunable parameter of ``robot``'s gait with a finite default range, in gait order."""
    sliders = {spec.field: spec for spec in GAIT_FIELDS}
    free = set(default_free())
    found = []
    for name, tunable in tunables().items():
        if tunable.kind == "categorical":
            label = "Knees (flipped, as built, front or hind flipped)"
            found.append(
                TuneParam(name, label, 1.0, 1.0, 0.0, 1.0, 0.0, 1.0, False, name in free,
                          tunable.choices)
            )  # fmt: skip
            continue
        bounds = default_bounds(name, robot)
        if bounds is None:  # no finite range to offer: only the API and CLI can bound it
            continue
        slider = sliders.get(name)
        integer = tunable.kind == "int"
        scale = 1.0 if slider is None else slider.scale
        step = (1.0 if integer else 0.01) if slider is None else slider.step
        label = short_name(name).replace("_", " ").capitalize() if slider is None else slider.label
        if name == "speed_gain":
            label = "Speed gain (planned / target)"
        low, high = _span(*bounds, scale)
        minimum, maximum = low, high
        if slider is not None:  # the gait slider's range too, inside the field's limits
            minimum, maximum = min(low, slider.minimum), max(high, slider.maximum)
            if tunable.lower is not None:
                minimum = max(minimum, _span(tunable.lower, tunable.lower, scale)[0])
            if tunable.upper is not None:
                maximum = min(maximum, _span(tunable.upper, tunable.upper, scale)[0])
        found.append(
            TuneParam(
                field=name,
                label=label,
                scale=scale,
                step=step,
                minimum=round(minimum, 6),
                maximum=round(maximum, 6),
                default_low=round(low, 6),
                default_high=round(high, 6),
                integer=integer,
                free_by_default=name in free,
            )
        )
    # The default free set first, in the tuner's order (so the default setup is its default
    # spec, and study, exactly), then the others in gait order.
    order = {name: k for k, name in enumerate(default_free())}
    return tuple(sorted(found, key=lambda p: order.get(p.field, len(order))))


@dataclass(frozen=True)
class TuneSetup:
    """A tuning as the panel asks for it, in SI units (``None``: no limit of that kind)."""

    target_speed_mps: float
    free: tuple[str, ...]  # GaitParams fields
    # By field: (low, high) in SI units, or a choice's ticked choices.
    bounds: dict[str, Bounds] = field(default_factory=dict)
    target_yaw_rate_rad_s: float = 0.0
    target_lateral_speed_mps: float = 0.0
    trials: int | None = DEFAULT_TRIALS
    timeout_s: float | None = None
    workers: int = 1
    worlds: int = DEFAULT_WORLDS
    cycles: int = DEFAULT_CYCLES
    seed: int = 0


def _whole(value: float | None, what: str, minimum: int) -> int:
    if value is None or not math.isfinite(value) or value != round(value) or value < minimum:
        raise TuningError(f"{what}: a whole number of at least {minimum}")
    return int(value)


def speed_display(gait: GaitParams) -> float:
    """The gait's own speed (cm/s) as the target speed control shows it to begin with."""
    return round(100.0 * gait.body_speed_mps, 2)


def command_display(gait: GaitParams) -> tuple[float, float]:
    """The gait's own yaw rate (°/s) and lateral speed (cm/s): the targets' defaults, shown."""
    return (
        round(gait.yaw_rate_rad_s * YAW_RATE_SCALE, 6),
        round(gait.lateral_speed_mps * LATERAL_SPEED_SCALE, 6),
    )


def display_limit(limit_si: float, scale: float) -> float:
    """A target's limit in display units, rounded inwards to 0.01."""
    return math.floor(limit_si * scale * 100) / 100


# The turning and sideways targets' limits as their inputs show them.
YAW_RATE_LIMIT_DEG_S = display_limit(MAX_TARGET_YAW_RATE_RAD_S, YAW_RATE_SCALE)
LATERAL_SPEED_LIMIT_CM_S = display_limit(MAX_TARGET_LATERAL_SPEED_MPS, LATERAL_SPEED_SCALE)


def _target(
    shown: float | None, own_si: float, own_shown: float, scale: float, limit_si: float, what: str
) -> float:
    """A target in SI from its control; the start gait's own value exactly if it shows that."""
    limit = display_limit(limit_si, scale)
    if shown is None or not math.isfinite(shown):
        raise TuningError(f"{what}: a number from {-limit:g} to {limit:g}")
    value_si = own_si if shown == own_shown else shown / scale
    if not -limit_si <= value_si <= limit_si:
        raise TuningError(f"{what}: from {-limit:g} to {limit:g}")
    return value_si


def _ticked_choices(p: TuneParam, ticked: dict[str, bool], start: GaitParams) -> tuple[str, ...]:
    """The choices ticked for ``p`` (all unless unticked), which hold the start gait's."""
    chosen = tuple(choice for choice in p.choices if ticked.get(choice, True))
    if not chosen:
        raise TuningError(f"{p.name}: tick at least one choice to try")
    own = encode_value(p.field, getattr(start, p.field))
    if own in chosen:
        return chosen
    what = f"{p.name}: the current gait's choice ({str(own).replace('_', ' ')})"
    if own in p.choices:
        raise TuningError(
            f"{what} is not ticked: tick {p.choice_label(str(own))!r}, or change the gait's "
            f"{p.name.lower()}"
        )
    raise TuningError(
        f"{what} is none of the choices: change the gait's {p.name.lower()}, or untick "
        f"{p.free_label!r}"
    )


def setup_from_display(
    params: tuple[TuneParam, ...],
    *,
    start: GaitParams,
    target_speed_cm_s: float | None,
    free: dict[str, bool],
    bounds: dict[str, tuple[float, float]],
    target_yaw_rate_deg_s: float | None = None,
    target_lateral_speed_cm_s: float | None = None,
    choices: dict[str, dict[str, bool]] | None = None,
    trials: float | None,
    minutes: float | None,
    workers: float | None,
    worlds: float | None = DEFAULT_WORLDS,
    cycles: float | None = DEFAULT_CYCLES,
    seed: float | None = 0,
) -> TuneSetup:
    """The setup from the panel's values (display units; ``trials`` and ``minutes`` 0: no limit).

    ``start``: the gait the tuning starts from (the session's). The yaw rate and lateral
    speed targets default (None) to its own command; a target that shows the gait's own value
    is that value exactly; ``choices``: by field, the ticked choices
    of a choice parameter (a choice left out is ticked). Raises ``TuningError`` with one line
    naming the control that is wrong.
    """
    if (
        target_speed_cm_s is None
        or not math.isfinite(target_speed_cm_s)
        or not 0.0 < target_speed_cm_s <= MAX_TARGET_SPEED_CM_S
    ):
        raise TuningError(f"target speed (cm/s): above 0 and at most {MAX_TARGET_SPEED_CM_S:g}")
    own_yaw_deg_s, own_lateral_cm_s = command_display(start)
    yaw_rate_rad_s = _target(
        own_yaw_deg_s if target_yaw_rate_deg_s is None else target_yaw_rate_deg_s,
        start.yaw_rate_rad_s,
        own_yaw_deg_s,
        YAW_RATE_SCALE,
        MAX_TARGET_YAW_RATE_RAD_S,
        "target yaw rate (°/s)",
    )
    lateral_speed_mps = _target(
        own_lateral_cm_s if target_lateral_speed_cm_s is None else target_lateral_speed_cm_s,
        start.lateral_speed_mps,
        own_lateral_cm_s,
        LATERAL_SPEED_SCALE,
        MAX_TARGET_LATERAL_SPEED_MPS,
        "target lateral speed (cm/s)",
    )
    chosen = [p for p in params if free.get(p.field, False)]
    if not chosen:
        raise TuningError("free parameters: tick at least one")
    spans: dict[str, Bounds] = {}
    for p in chosen:
        if p.is_choice:
            spans[p.field] = _ticked_choices(p, (choices or {}).get(p.field, {}), start)
            continue
        low, high = bounds.get(p.field, (p.default_low, p.default_high))
        if not (math.isfinite(low) and math.isfinite(high)) or not low < high:
            raise TuningError(f"{p.label}: the lower bound must be below the upper")
        spans[p.field] = (p.to_si(low), p.to_si(high))
    trial_count = _whole(trials, "budget: trials", 0)
    if minutes is None or not math.isfinite(minutes) or minutes < 0:
        raise TuningError("budget: minutes must be 0 (no limit) or more")
    return TuneSetup(
        target_speed_mps=start.body_speed_mps
        if target_speed_cm_s == speed_display(start)
        else target_speed_cm_s / 100.0,
        free=tuple(p.field for p in chosen),
        bounds=spans,
        target_yaw_rate_rad_s=yaw_rate_rad_s,
        target_lateral_speed_mps=lateral_speed_mps,
        trials=trial_count or None,
        timeout_s=60.0 * minutes if minutes > 0 else None,
        workers=_whole(workers, "workers", 1),
        worlds=_whole(worlds, "worlds", 1),
        cycles=_whole(cycles, "cycles per world", 1),
        seed=_whole(seed, "seed", 0),
    )


def setup_spec(robot: Robot, start: GaitParams, setup: TuneSetup) -> TuningSpec:
    """What ``setup`` tunes from ``start`` on ``robot``: ``make_spec`` as the API calls it."""
    from app.tuning.spec import make_spec

    return make_spec(
        robot,
        start,
        target_speed_mps=setup.target_speed_mps,
        target_lateral_speed_mps=setup.target_lateral_speed_mps,
        target_yaw_rate_rad_s=setup.target_yaw_rate_rad_s,
        free=setup.free,
        bounds=setup.bounds,
        worlds=setup.worlds,
        world_seed=setup.seed,
        cycles=setup.cycles,
    )


def start_tuning(session: Session, setup: TuneSetup) -> TuningRun:
    """Start ``setup`` from the session's gait and robot on ``session.tuning`` (the same path as
    ``POST /api/tune/start``, in the server's default storage). Raises ``TuningError``, or
    ``TuningBusyError`` while a tuning runs."""
    return session.tuning.start(
        setup_spec(session.robot, session.params, setup),
        workers=setup.workers,
        trials=setup.trials,
        timeout_s=setup.timeout_s,
        seed=setup.seed,
    )


def _best_for(session: Session, run: TuningRun) -> TrialRecord:
    """The run's best trial (from the storage), if it is for the session's robot."""
    from app.tuning.spec import robot_digest

    best = run.best()
    if best is None or best.params is None:
        raise TuningError("the tuning has no complete trial yet")
    if run.spec.robot_digest != robot_digest(session.robot):
        raise TuningError(f"the tuning was for robot {run.spec.robot!r}: switch back to it")
    return best


def apply_best(session: Session, run: TuningRun) -> TrialRecord:
    """Make the run's best gait the session's (the sliders follow); returns that trial."""
    best = _best_for(session, run)
    assert best.params is not None
    session.set_params(best.params, source="tune")
    return best


def save_best_preset(session: Session, run: TuningRun, name: str, robot_key: str) -> Path:
    """Save the run's best gait as preset ``name`` of ``robot_key`` with its figures.

    Raises ``PresetError`` (a bad name, a preset of that name that exists) or ``TuningError``
    (no complete trial yet, another robot), one line each, with nothing written.
    """
    from app.tuning.preset import preset_figures, preset_source

    best = _best_for(session, run)
    assert best.params is not None
    if name.strip() in list_presets(robot_key):
        raise PresetError(f"preset {name.strip()!r} exists: choose another name")
    return save_preset(
        name,
        best.params,
        robot_key,
        figures=preset_figures(run.spec, best),
        source=preset_source(run.spec, run.study_name, run.storage_url, best, PRESET_TOOL),
    )
