"""Cheap synthetic objectives for the tuner's tests: module level, so a worker process can
import them (the tuner pickles the evaluation function by name)."""

from __future__ import annotations

import math
import os
import signal
import time

from app.tuning.evaluate import Candidate, Evaluation, ProgressFn

# The bowl's optimum: swing height 12 mm, duty 0.62 (inside the default bounds, off-centre).
OPTIMUM = {"swing_height_m": 0.012, "duty": 0.62}
_SCALE = {"swing_height_m": 0.04, "duty": 0.2}


def _figures(score: float) -> dict[str, float]:
    return {
        "speed_mps": 0.1 / (1 + score),
        "speed_ratio": 1 / (1 + score),
        "roll_rms_deg": score,
        "pitch_rms_deg": score / 2,
        "drift_cm_per_m": score,
        "yaw_deg_per_m": 0.0,
        "slip_mm": 0.0,
        "torque_ratio": 0.5,
    }


def bowl_score(values: dict[str, float]) -> float:
    return sum(((values[n] - OPTIMUM[n]) / _SCALE[n]) ** 2 for n in OPTIMUM if n in values)


def bowl(candidate: Candidate, progress: ProgressFn) -> Evaluation:
    """A quadratic bowl in the free values with its minimum 0 at ``OPTIMUM``."""
    progress(0.5)
    score = bowl_score(candidate.values)
    return Evaluation("complete", score, figures=_figures(score), simulations=1)


def bowl_with_accidents(candidate: Candidate, progress: ProgressFn) -> Evaluation:
    """The bowl, but trial 2 kills its own worker, trial 3 is NaN, trial 4 raises, trial 5
    falls and trial 6 is infeasible."""
    number = candidate.trial_number
    if number == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    if number == 3:
        return Evaluation("complete", math.nan)
    if number == 4:
        raise RuntimeError("the objective broke")
    if number == 5:
        return Evaluation(
            "fell", math.nan, failure="fell in world 0", survived_share=0.5, simulations=1
        )
    if number == 6:
        return Evaluation("infeasible", math.nan, failure="infeasible gait: made up")
    return bowl(candidate, progress)


def slow_bowl(candidate: Candidate, progress: ProgressFn) -> Evaluation:
    """The bowl, taking 1.5 s: long enough to kill or stop it mid-trial."""
    for k in range(15):
        time.sleep(0.1)
        progress(k / 15)
    return bowl(candidate, progress)


def bowl_in_worlds(candidate: Candidate, progress: ProgressFn) -> Evaluation:
    """The bowl in each of the candidate's worlds, the later worlds harder (world k costs
    1 + k/10 times as much), plus 1 for knees that are not flipped; run in the tuner's world
    order and cut short, as ``evaluate_gait`` does, once a world scores above ``prune_above``."""
    from app.tuning.score import world_score

    knees = 0.0 if candidate.values.get("knee_sign", "flipped") == "flipped" else 1.0
    order = candidate.order or tuple(range(len(candidate.worlds)))
    per_world, run = [], []
    for k in order:
        figures = _figures((bowl_score(candidate.values) + knees) * (1 + k / 10))
        per_world.append(figures)
        run.append(k)
        worst = max(world_score(f, candidate.score) for f in per_world)
        limit = candidate.prune_above
        if limit is not None and worst > limit and len(run) < len(order):
            return Evaluation("pruned", worst, figures=figures, world_figures=tuple(per_world),
                              simulations=len(run), worlds_run=tuple(run))  # fmt: skip
    return Evaluation("complete", worst, figures=per_world[-1], world_figures=tuple(per_world),
                      simulations=len(run), worlds_run=tuple(run))  # fmt: skip
