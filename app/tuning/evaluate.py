"""One candidate gait, run in every perturbed world and scored (the tuner's objective).

``evaluate_gait`` is the default evaluation; the tuner takes any function of the same shape
(``EvaluateFn``), which is how the tests use a cheap synthetic objective. It runs in a worker
process (``app.tuning.workers``), so it must be a module-level function and its candidate and
result must pickle.

Outcomes: ``complete`` (every world ran and stood: a score), ``fell`` (the robot fell in a world:
the run stops there), ``infeasible`` (the plan has problems or the parameters are invalid:
nothing is simulated) or ``pruned`` (scored by the worst world, the worlds run so far already
score above ``Candidate.prune_above``, the study's best when the trial began: the candidate
cannot become the best, so the other worlds are not run). The tuner runs the worlds that were
most often the worst first (``Candidate.order``), so a hopeless candidate is found early. The
tuner records the last three as pruned trials, ranked below every complete one. Anything that
goes wrong in the evaluation itself (MuJoCo unstable, the worker killed, a NaN) is an error: a
failed trial that costs that trial only.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

from pydantic import ValidationError

from app.model.geometry import Robot
from app.physics.run import simulate
from app.physics.settings import SimulationSettings
from app.planning.gait import GaitParams, plan
from app.tuning.score import (
    ScoreSettings,
    aggregate,
    combined_score,
    world_figures,
)
from app.tuning.space import TuningError, gait_values
from app.tuning.worlds import World

Outcome = Literal["complete", "fell", "infeasible", "pruned"]
ProgressFn = Callable[[float], None]


@dataclass(frozen=True)
class Candidate:
    """What one trial evaluates: a gait, the robot, the worlds and how to score."""

    trial_number: int
    values: dict[str, float | str]  # the free parameters' values, by GaitParams field
    params: GaitParams | None  # None: the values do not make valid parameters
    invalid_reason: str | None
    robot: Robot
    worlds: tuple[World, ...]
    simulation: SimulationSettings
    score: ScoreSettings
    target_speed_mps: float
    target_yaw_rate_rad_s: float = 0.0
    # Stop once the worlds run score above this (scored by the worst world only); None: never.
    prune_above: float | None = None
    # The order to run the worlds in (indices into ``worlds``); None: as given.
    order: tuple[int, ...] | None = None


@dataclass(frozen=True)
class Evaluation:
    """What a trial found; ``figures`` are aggregated over the worlds that ran."""

    outcome: Outcome
    score: float  # lower is better; nan unless complete
    figures: dict[str, float] = field(default_factory=dict)
    world_figures: tuple[dict[str, float], ...] = ()
    failure: str | None = None  # why it fell or is infeasible
    survived_share: float = 1.0  # share of the falling world's run before the fall
    simulations: int = 0  # worlds simulated
    worlds_run: tuple[int, ...] = ()  # which worlds ``world_figures`` are, in the order run
    cpu_s: float = 0.0  # CPU time the evaluation took in its process (s)


EvaluateFn = Callable[[Candidate, ProgressFn], Evaluation]


def candidate_params(
    start: GaitParams,
    values: dict[str, float | str],
    target_speed_mps: float,
    target_lateral_speed_mps: float = 0.0,
    target_yaw_rate_rad_s: float = 0.0,
) -> tuple[GaitParams | None, str | None]:
    """``start`` with ``values`` and the command the targets set (stride = speed gain × target
    speed × period, lateral stride = target lateral speed × period, the yaw rate the
    target's); or None and why not."""
    period = float(values.get("period_s", start.period_s))
    gain = float(values.get("speed_gain", 1.0))
    command = {
        "stride_m": gain * target_speed_mps * period,
        "lateral_stride_m": target_lateral_speed_mps * period,
        "yaw_rate_rad_s": target_yaw_rate_rad_s,
    }
    try:
        return start.updated(**gait_values(values), **command), None
    except TuningError as exc:
        return None, str(exc)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(part) for part in first["loc"])
        return None, f"{where}: {first['msg']}"


def evaluate_gait(candidate: Candidate, progress: ProgressFn) -> Evaluation:
    """Plan the candidate, then simulate it in each world in turn; see the module docstring."""
    started = time.process_time()
    evaluation = _evaluate(candidate, progress)
    return dataclasses.replace(evaluation, cpu_s=time.process_time() - started)


def _evaluate(candidate: Candidate, progress: ProgressFn) -> Evaluation:
    if candidate.params is None:
        return Evaluation("infeasible", math.nan, failure=candidate.invalid_reason)
    planned = plan(candidate.params, candidate.robot)
    if not planned.feasible:
        first = planned.problems[0]
        more = len(planned.problems) - 1
        reason = f"infeasible gait: {first.message}" + (f" (and {more} more)" if more else "")
        return Evaluation("infeasible", math.nan, failure=reason)
    count = len(candidate.worlds)
    order = candidate.order or tuple(range(count))
    per_world: list[dict[str, float]] = []
    for done, k in enumerate(order):
        world = candidate.worlds[k]

        def report(fraction: float, done: int = done) -> None:
            progress((done + fraction) / count)

        result = simulate(planned, world.settings(candidate.simulation), progress=report)
        metrics = result.metrics
        per_world.append(
            world_figures(metrics, candidate.target_speed_mps, candidate.target_yaw_rate_rad_s)
        )
        if metrics.fell:
            survived = (metrics.fell_at_s or 0.0) / metrics.duration_s
            return Evaluation(
                "fell",
                math.nan,
                figures=aggregate(per_world, candidate.score.quantile),
                world_figures=tuple(per_world),
                failure=f"fell in world {k} at {metrics.fell_at_s:.2f} s ({metrics.fall_reason})",
                survived_share=survived,
                simulations=done + 1,
                worlds_run=order[: done + 1],
            )
        if _hopeless(candidate, per_world) and done + 1 < count:
            return Evaluation(
                "pruned",
                combined_score(per_world, candidate.score),
                figures=aggregate(per_world, candidate.score.quantile),
                world_figures=tuple(per_world),
                failure=f"worse than the best after {done + 1} of {count} worlds",
                simulations=done + 1,
                worlds_run=order[: done + 1],
            )
    return Evaluation(
        "complete",
        combined_score(per_world, candidate.score),
        figures=aggregate(per_world, candidate.score.quantile),
        world_figures=tuple(per_world),
        simulations=count,
        worlds_run=order,
    )


def _hopeless(candidate: Candidate, per_world: list[dict[str, float]]) -> bool:
    """Scored by the worst world, a candidate whose worlds so far score above the best so far
    cannot become the best: its final score is at least that (``prune_above``)."""
    limit = candidate.prune_above
    if limit is None or candidate.score.quantile != 1.0:
        return False
    return combined_score(per_world, candidate.score) > limit
