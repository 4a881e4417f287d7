"""What the designer's Tune panel shows, as pure functions of the tuner's status and trials.

- ``progress_text`` / ``progress_percent``: trials done against the budget, the outcomes, the
  time, the best score so far and each running trial's progress.
- ``figures_markdown``: the best gait's figures (the worst of the study's perturbed worlds, or its
  quantile; ``app.tuning.score``) beside the current gait's and the targets.
- ``values_markdown``: the best gait's free parameters beside the current gait's, in the units of
  the gait sliders.
- ``history_chart_data``: uPlot columns of the score of every complete trial and the best so far.
- ``tradeoff_chart_data``: worst-world speed against roll RMS of every complete trial, with the
  front of the trials no other beats on both (faster and steadier). The tuner optimises one
  scalar score, so this is the trade-off of the trials it ran, not the Pareto front of a
  multi-objective study.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from app.planning.gait import GaitParams
from app.tuning.score import TARGETS, world_figures
from app.tuning.space import knee_choice
from app.ui.panels.tune_setup import TuneParam

if TYPE_CHECKING:  # Optuna's modules: loaded with the first tuning, not with the designer
    from app.physics.result import PhysicsResult
    from app.tuning.study import TrialRecord
    from app.tuning.tuner import TuningStatus

NO_VALUE = "—"
# Figure -> (label with its unit, display scale, decimals).
FIGURE_ROWS: tuple[tuple[str, str, float, int], ...] = (
    ("speed_mps", "Speed (cm/s)", 100.0, 1),
    ("roll_rms_deg", "Roll RMS (°)", 1.0, 2),
    ("pitch_rms_deg", "Pitch RMS (°)", 1.0, 2),
    ("drift_cm_per_m", "Lateral drift (cm per m walked)", 1.0, 2),
    ("yaw_deg_per_m", "Yaw (° per m walked)", 1.0, 1),
    ("slip_mm", "Foot slip (mm per step)", 1.0, 1),
    ("torque_ratio", "Peak torque (% of stall)", 100.0, 0),
)


@dataclass(frozen=True)
class GaitFigures:
    """One gait's figures for the table, and where they come from."""

    where: str  # the column's heading
    figures: dict[str, float] = field(default_factory=dict)  # app.tuning.score's figures
    score: float | None = None
    note: str | None = None  # a fall or an infeasible plan, instead of figures


def worlds_text(worlds: int, quantile: float) -> str:
    if quantile >= 1.0:
        return f"worst of {worlds} world{'s' if worlds != 1 else ''}"
    return f"quantile {quantile:g} of {worlds} worlds"


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.1f} min"


def finished_how(status: TuningStatus) -> str:
    """How a run that is no longer running ended."""
    if status.error:
        return f"**Ended early:** {status.error}"
    if status.trials_budget and status.started >= status.trials_budget:
        return f"**Done:** the budget of {status.trials_budget} trials is used."
    if status.timeout_s and status.elapsed_s >= status.timeout_s:
        return f"**Done:** the time limit of {_duration(status.timeout_s)} is reached."
    return "**Stopped:** every finished trial is kept (Start with the same setup continues it)."


def progress_percent(status: TuningStatus) -> float:
    """The progress bar: the share of the budget used (trials or time), 0-100."""
    fraction = status.fraction
    if fraction is None:  # no budget: runs until stopped
        return 0.0 if status.running else 100.0
    return round(100.0 * fraction, 1)


def progress_text(status: TuningStatus) -> str:
    """The lines under the progress bar (see the module docstring)."""
    if status.stopping:
        head = "**Stopping:** the running trials end; finished ones are kept."
    elif status.running:
        head = f"**Tuning** study `{status.study_name}` on {status.workers} worker(s)."
    else:
        head = finished_how(status)
    budget = f" of {status.trials_budget}" if status.trials_budget else ""
    limit = f" of {_duration(status.timeout_s)}" if status.timeout_s else ""
    lines = [
        head,
        f"Trials: **{status.finished}{budget}** done ({status.complete} complete, "
        f"{status.pruned} cut short, {status.fell} fell, {status.infeasible} infeasible, "
        f"{status.failed} failed) in "
        f"{_duration(status.elapsed_s)}{limit}; the study has {status.study_trials}.",
    ]
    best = status.best
    if best is None or best.score is None:
        lines.append("Best score so far: none yet (no complete trial).")
    else:
        lines.append(
            f"Best score so far: **{best.score:.3g}** (trial {best.number}; lower is better)."
        )
    if status.running and status.active:
        running = ", ".join(
            f"trial {number} ({100 * share:.0f} %)"
            for number, share in sorted(status.active.items())
        )
        lines.append(f"Running: {running}.")
    return "  \n".join(lines)


def best_figures(best: TrialRecord | None) -> GaitFigures | None:
    if best is None or best.score is None:
        return None
    return GaitFigures(f"Best: trial {best.number}", best.figures, best.score)


def current_figures(
    params: GaitParams,
    trials_by_params: dict[GaitParams, TrialRecord],
    physics: PhysicsResult | None,
    target_speed_mps: float,
) -> GaitFigures | None:
    """The current gait's figures: from the study if it was a trial (the same worlds as the
    best), else from the physics check's run of it (one world, as modelled), else None.
    ``physics`` must be a run of the current plan."""
    record = trials_by_params.get(params)
    if record is not None:
        if record.state == "complete":
            return GaitFigures(f"Current: trial {record.number}", record.figures, record.score)
        if record.state in ("fell", "infeasible", "pruned"):
            return GaitFigures(
                f"Current: trial {record.number}", note=f"{record.state}: {record.failure}"
            )
    if physics is not None:
        m = physics.metrics
        figures = world_figures(m, target_speed_mps)
        note = f"fell at {m.fell_at_s:.2f} s" if m.fell else None
        return GaitFigures("Current: physics check (1 world, as modelled)", figures, None, note)
    return None


def _cell(figures: GaitFigures | None, name: str, scale: float, decimals: int) -> str:
    if figures is None or name not in figures.figures:
        return NO_VALUE
    value = figures.figures[name]
    if not math.isfinite(value):
        return NO_VALUE
    text = f"{scale * value:.{decimals}f}"
    if name == "speed_mps" and "speed_ratio" in figures.figures:
        text += f" ({100 * figures.figures['speed_ratio']:.0f} %)"
    return text


def _target_cell(name: str, target_speed_mps: float) -> str:
    if name == "speed_mps":
        comparison, share = TARGETS["speed_ratio"]
        return f"≥ {100 * share * target_speed_mps:.1f}"
    if name not in TARGETS:
        return ""
    comparison, threshold = TARGETS[name]
    shown = 100 * threshold if name == "torque_ratio" else threshold
    return f"{comparison} {shown:g}"


def figures_markdown(
    best: GaitFigures | None,
    current: GaitFigures | None,
    target_speed_mps: float,
    worlds: str,
    misses: Sequence[str] | None = None,
) -> str:
    """The figures table: best beside current, with the targets (``worlds`` says over what)."""
    head_best = best.where if best is not None else "Best: none yet"
    head_current = current.where if current is not None else "Current gait"
    lines = [
        f"Trial figures: the {worlds}. Target speed {100 * target_speed_mps:.1f} cm/s.",
        "",
        f"| Figure | {head_best} | {head_current} | Target |",
        "| --- | --- | --- | --- |",
    ]
    for name, label, scale, decimals in FIGURE_ROWS:
        lines.append(
            f"| {label} | {_cell(best, name, scale, decimals)} | "
            f"{_cell(current, name, scale, decimals)} | {_target_cell(name, target_speed_mps)} |"
        )

    def score(figures: GaitFigures | None) -> str:
        return NO_VALUE if figures is None or figures.score is None else f"{figures.score:.3g}"

    lines.append(f"| Score (lower is better) | {score(best)} | {score(current)} | |")
    notes = []
    if current is None:
        notes.append("Run the physics check, or Apply, to fill in the current gait's column.")
    elif current.note:
        notes.append(f"Current gait: {current.note}.")
    if best is not None and misses is not None:
        notes.append(
            "The best meets every target."
            if not misses
            else f"The best misses: {', '.join(misses)}."
        )
    if notes:
        lines += ["", "  \n".join(notes)]
    return "\n".join(lines)


def values_markdown(
    params: Sequence[TuneParam],
    best: GaitParams | None,
    current: GaitParams,
    target_speed_mps: float | None = None,
) -> str:
    """The free parameters (and the stride that follows them), best beside current; the speed
    gain is each gait's planned speed over ``target_speed_mps`` (its own speed if None)."""
    if best is None:
        return ""
    lines = ["| Parameter | Best | Current |", "| --- | --- | --- |"]
    for p in params:
        decimals = 0 if p.integer else min(3, _decimals(p.step) + 1)
        shown = [_shown(p, gait, decimals, target_speed_mps) for gait in (best, current)]
        lines.append(f"| {p.label} | {shown[0]} | {shown[1]} |")
    lines.append(
        f"| Stride (cm), speed gain × target speed × period | {100 * best.stride_m:.2f} | "
        f"{100 * current.stride_m:.2f} |"
    )
    return "\n".join(lines)


def _shown(p: TuneParam, gait: GaitParams, decimals: int, target_mps: float | None) -> str:
    if p.field == "knee_sign":
        return knee_choice(gait.knee_sign).replace("_", " ")
    if p.field == "speed_gain":
        target = target_mps or gait.body_speed_mps
        return f"{gait.body_speed_mps / target:.3f}" if target else "—"
    return f"{p.to_display(getattr(gait, p.field)):.{decimals}f}"


def _decimals(step: float) -> int:
    """The decimals a slider step shows: 1 → 0, 0.5 → 1, 0.05 → 2."""
    return max(0, -math.floor(math.log10(step) + 1e-9)) if step > 0 else 0


def history_chart_data(records: Sequence[TrialRecord]) -> tuple[np.ndarray, ...]:
    """uPlot columns: trial number, its score, and the best score up to it (complete trials)."""
    scored = sorted(
        (r.number, r.score) for r in records if r.state == "complete" and r.score is not None
    )
    numbers = np.array([n for n, _ in scored], dtype=float)
    scores = np.array([s for _, s in scored], dtype=float)
    best = np.minimum.accumulate(scores) if scores.size else scores
    return numbers, scores, best


def tradeoff_chart_data(records: Sequence[TrialRecord]) -> tuple[np.ndarray, ...]:
    """uPlot columns: worst-world speed (cm/s, ascending) and roll RMS (°) of every complete
    trial, and the trade-off front: the least roll of any trial at that speed or faster. The
    front touches the trials no other beats on both (faster and steadier); it is a value at
    every speed, as uPlot's aligned data wants one in every column."""
    complete = [
        r
        for r in records
        if r.state == "complete" and {"speed_mps", "roll_rms_deg"} <= set(r.figures)
    ]
    complete.sort(key=lambda r: (r.figures["speed_mps"], r.number))
    speed = np.array([100 * r.figures["speed_mps"] for r in complete], dtype=float)
    roll = np.array([r.figures["roll_rms_deg"] for r in complete], dtype=float)
    front = np.minimum.accumulate(roll[::-1])[::-1] if roll.size else roll
    return speed, roll, front
