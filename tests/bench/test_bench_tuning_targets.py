"""Issue 10's tuning targets: tune the paper's robot at 0.1 m/s with the default search (fixed
seed, 2 workers, within 10 minutes), then re-run the best gait in fresh perturbed worlds (drawn
with another seed, never seen by the search) and check the targets on the worst of them:
at least 0.095 m/s, roll and pitch RMS under 2°, lateral drift under 2 cm per metre walked, no
fall, peak torque under 0.8 of stall. Baselines in the same run, in the same fresh worlds: the
paper's gait and the 10 mm swing found by hand (docs/tuning.md).

    uv run pytest tests/bench --bench -s -k tuning_targets

Prints a table with the load average and the evaluations' CPU time (the machine is shared),
writes tests/bench/results/tuning_targets.json and the tuned gait as a preset,
tests/bench/results/tuned_little_quadruped_0.1mps.json.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import mujoco

from app.model.robot import default_robot
from app.planning.gait import GaitParams
from app.planning.presets import preset_text
from app.tuning.evaluate import Candidate, Evaluation, evaluate_gait
from app.tuning.score import FIGURES, TARGETS, target_misses
from app.tuning.spec import TuningSpec, make_spec
from app.tuning.tuner import TuningRun

RESULTS = Path(__file__).parent / "results"
ROBOT = default_robot()
TARGET_SPEED_MPS = 0.1
BUDGET_S = 600.0
# Start no trial after this: the last ones still finish inside the budget.
SEARCH_S = BUDGET_S - 45.0
SEED = 0
FRESH_SEED = 1000  # the fresh worlds: another draw from the same ranges
ROWS = tuple(name for name in FIGURES if name != "speed_ratio")  # the speed is shown in m/s


def _evaluate(spec: TuningSpec, params: GaitParams) -> Evaluation:
    """``params`` in every world of ``spec``, no world skipped."""
    candidate = Candidate(
        -1, {}, params, None, ROBOT, spec.worlds, spec.simulation, spec.score,
        spec.target_speed_mps,
    )  # fmt: skip
    return evaluate_gait(candidate, lambda fraction: None)


def _cpu_s(run: TuningRun) -> float:
    return sum(
        t.user_attrs.get("result", {}).get("cpu_s", 0.0)
        for t in run.study.get_trials(deepcopy=False)
    )


def test_the_tuned_gait_meets_the_targets_in_fresh_worlds(tmp_path):
    mujoco.set_mju_user_warning(lambda message: None)
    spec = make_spec(ROBOT, GaitParams(), world_seed=SEED)  # every default: the paper's start
    load_before = os.getloadavg()
    started = time.perf_counter()
    url = f"sqlite:///{tmp_path / 'targets.db'}"
    run = TuningRun(spec, ROBOT, storage=url, workers=2, timeout_s=SEARCH_S, seed=SEED)
    status = run.run()
    wall_s = time.perf_counter() - started
    load_after = os.getloadavg()
    cpu_s = _cpu_s(run)
    best = run.best()
    assert best is not None and best.params is not None

    fresh = make_spec(ROBOT, GaitParams(), world_seed=FRESH_SEED)
    assert fresh.worlds[1:] != spec.worlds[1:]
    gaits = {
        "tuned": best.params,
        "paper (30 mm)": GaitParams(),
        "10 mm swing": GaitParams(swing_height_m=0.01),
    }
    results = {name: _evaluate(fresh, params) for name, params in gaits.items()}

    print(
        f"\n== tuning the paper's robot at {TARGET_SPEED_MPS} m/s: {status.finished} trials in "
        f"{wall_s:.0f} s on 2 workers ({status.complete} complete, {status.pruned} cut short, "
        f"{status.fell} fell, {status.infeasible} infeasible, {status.failed} failed) =="
    )
    print(
        f"  load average {load_before[0]:.1f} before, {load_after[0]:.1f} after; the "
        f"evaluations took {cpu_s:.0f} s of CPU time ({cpu_s / wall_s:.2f} cores of 2)"
    )
    print(f"  tuned: trial {best.number}, score {best.score:.3g} in the search's worlds")
    values = {k: v if isinstance(v, str) else round(v, 4) for k, v in best.values.items()}
    print(f"    {values}, stride {best.params.stride_m:.4f} m")
    print(f"  worst of {len(fresh.worlds)} fresh worlds (seed {FRESH_SEED}):")
    print(f"  {'figure':<16}" + "".join(f"{name:>15}" for name in results) + "   target")
    for row in (*ROWS, "score"):
        cells = []
        for evaluation in results.values():
            figures = evaluation.figures
            value = evaluation.score if row == "score" else figures.get(row, float("nan"))
            cells.append(f"{value:>15.4g}")
        goal = TARGETS.get("speed_ratio" if row == "speed_mps" else row)
        target = ""
        if goal is not None:
            threshold = goal[1] * TARGET_SPEED_MPS if row == "speed_mps" else goal[1]
            target = f"   {goal[0]} {threshold:g}"
        print(f"  {row:<16}" + "".join(cells) + target)
    print("  outcome         " + "".join(f"{e.outcome:>15}" for e in results.values()))
    tuned = results["tuned"]
    misses = target_misses(tuned.figures) if tuned.outcome == "complete" else [tuned.failure]
    print(f"  targets the tuned gait misses in the fresh worlds: {misses or 'none'}")

    RESULTS.mkdir(exist_ok=True)
    preset = preset_text(
        "tuned little_quadruped 0.1 mps",
        best.params,
        ROBOT.name,
        figures={"worst_world": tuned.figures, "worlds": len(fresh.worlds),
                 "world_seed": FRESH_SEED, "cycles": fresh.simulation.cycles,
                 "targets_missed": misses},
        source={"tool": "tests/bench/test_bench_tuning_targets.py", "seed": SEED,
                "trial": best.number, "target_speed_mps": TARGET_SPEED_MPS},
    )  # fmt: skip
    (RESULTS / "tuned_little_quadruped_0.1mps.json").write_text(preset)
    (RESULTS / "tuning_targets.json").write_text(
        json.dumps(
            {
                "wall_s": wall_s,
                "evaluation_cpu_s": cpu_s,
                "load_average_before": load_before,
                "load_average_after": load_after,
                "trials": status.finished,
                "complete": status.complete,
                "pruned": status.pruned,
                "fell": status.fell,
                "infeasible": status.infeasible,
                "failed": status.failed,
                "best_trial": best.number,
                "best_values": best.values,
                "best_params": best.params.model_dump(mode="json"),
                "search_score": best.score,
                "fresh_world_seed": FRESH_SEED,
                "fresh": {
                    name: {"outcome": e.outcome, "score": e.score, "figures": e.figures}
                    for name, e in results.items()
                },
                "targets_missed": misses,
            },
            indent=1,
        )
        + "\n"
    )
    assert wall_s <= BUDGET_S
    assert tuned.outcome == "complete", tuned.failure
    assert misses == []
    assert tuned.score < min(results["paper (30 mm)"].score, results["10 mm swing"].score)
