"""Tuner benchmarks: physics evaluations per minute with two workers against one, and a full
tuning of the paper's robot at 0.1 m/s against the paper's gait and the 10 mm swing.

Run with ``uv run pytest tests/bench --bench -s -k tune``. Figures are printed and saved to
tests/bench/results/tune.json, each next to its baseline from the same run, with the load
average (the machine is shared: other work takes cores from the workers).
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import optuna

from app.gait import GaitParams
from app.robot import default_robot
from app.tuning.evaluate import Candidate, evaluate_gait
from app.tuning.score import target_misses
from app.tuning.spec import make_spec
from app.tuning.tuner import TuningRun

RESULTS = Path(__file__).parent / "results"
ROBOT = default_robot()
TARGET_SPEEDUP = 1.8
TUNING_BUDGET_S = 600.0


def _save(name: str, data: dict) -> None:
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / "tune.json"
    saved = json.loads(path.read_text()) if path.exists() else {}
    saved[name] = data
    path.write_text(json.dumps(saved, indent=1) + "\n")


def _throughput_candidates(spec) -> list[dict]:
    """24 feasible candidates of about the same cost (the paper's period): an even load."""
    start = spec.start_values()
    return [
        start | {"swing_height_m": swing, "duty": duty, "knee_sign": knees}
        for swing in (0.01, 0.015, 0.02, 0.025)
        for duty in (0.5, 0.55, 0.6)
        for knees in ("as_built", "flipped")
    ]


def _evaluations_per_minute(tmp_path: Path, workers: int) -> tuple[float, float, list, float]:
    """Physics evaluations (one world's simulation) per minute over the same 24 candidates."""
    spec = make_spec(ROBOT, GaitParams())  # the defaults: 8 worlds of 4 cycles
    url = f"sqlite:///{tmp_path / f'throughput-{workers}.db'}"
    candidates = _throughput_candidates(spec)
    # Without the cut, both runs simulate every world of the same candidates: the same work.
    run = TuningRun(
        spec, ROBOT, storage=url, trials=len(candidates), workers=workers, seed=0, prune=False
    )
    for values in candidates:  # queued before the run's own start: these are evaluated
        run.study.enqueue_trial(values)
    started = time.perf_counter()
    status = run.run()
    elapsed = time.perf_counter() - started
    trials = optuna.load_study(study_name=run.study_name, storage=url).get_trials()
    done = [t for t in trials if t.state.is_finished()]
    assert len(done) == len(candidates) and all(t.state.name == "COMPLETE" for t in done)
    simulations = sum(t.user_attrs.get("result", {}).get("simulations", 0) for t in done)
    driver_ms = 1e3 * status.driver_s / len(done)
    return 60.0 * simulations / elapsed, elapsed, [t.params for t in done], driver_ms


def test_tune_throughput_two_workers_against_one(tmp_path):
    (tmp_path / "warm-up").mkdir()
    _evaluations_per_minute(tmp_path / "warm-up", 1)  # the fork server starts once, not timed
    load_before = os.getloadavg()[0]
    one, one_s, one_params, one_driver = _evaluations_per_minute(tmp_path, 1)
    two, two_s, two_params, two_driver = _evaluations_per_minute(tmp_path, 2)
    speedup = two / one
    assert one_params == two_params  # the same candidates in both runs
    print(f"\n== tune throughput (load average {load_before:.1f} -> {os.getloadavg()[0]:.1f}) ==")
    print(f"  1 worker:  {one:8.1f} physics evaluations/min ({one_s:.1f} s)")
    print(f"  2 workers: {two:8.1f} physics evaluations/min ({two_s:.1f} s)")
    print(f"  speed-up:  {speedup:8.2f}× (aim ≥ {TARGET_SPEEDUP}×)")
    print(f"  ask + tell in the driving process per trial: {one_driver:.1f} / {two_driver:.1f} ms")
    _save(
        "throughput",
        {
            "evaluations_per_min_1_worker": one,
            "evaluations_per_min_2_workers": two,
            "speedup": speedup,
            "driver_ms_per_trial": [one_driver, two_driver],
            "target_speedup": TARGET_SPEEDUP,
            "load_average": [load_before, os.getloadavg()[0]],
            "cores": os.cpu_count(),
        },
    )
    assert speedup > 1.0


def _baseline(spec, params: GaitParams) -> tuple[float, dict]:
    candidate = Candidate(
        -1, {}, params, None, ROBOT, spec.worlds, spec.simulation, spec.score,
        spec.target_speed_mps,
    )  # fmt: skip
    evaluation = evaluate_gait(candidate, lambda fraction: None)
    return evaluation.score, {**evaluation.figures, "outcome": evaluation.outcome}


def test_tune_the_paper_robot_at_0_1_mps_within_ten_minutes(tmp_path):
    import mujoco

    mujoco.set_mju_user_warning(lambda message: None)
    spec = make_spec(ROBOT, GaitParams())  # the defaults: 8 worlds, 4 cycles, worst world
    load_before = os.getloadavg()[0]
    started = time.perf_counter()
    run = TuningRun(spec, ROBOT, storage=f"sqlite:///{tmp_path / 'paper.db'}", workers=2,
                    timeout_s=TUNING_BUDGET_S - 60.0, seed=0)  # fmt: skip
    status = run.run()
    wall_s = time.perf_counter() - started
    best = run.best()
    assert best is not None and best.params is not None
    paper_score, paper = _baseline(spec, GaitParams())
    low_score, low = _baseline(spec, GaitParams(swing_height_m=0.01))
    print(f"\n== tuning the paper's robot at 0.1 m/s (load average {load_before:.1f}) ==")
    counts = (
        f"{status.complete} complete, {status.fell} fell, {status.infeasible} infeasible, "
        f"{status.failed} failed"
    )
    print(f"  {status.finished} trials in {wall_s:.0f} s ({counts})")
    print(f"  tuned: trial {best.number}, {best.params.model_dump()}")
    rows = ("score", *best.figures)
    print(f"  {'worst world':<16} {'tuned':>10} {'paper 30 mm':>12} {'10 mm swing':>12}")
    for name in rows:
        tuned_value = best.score if name == "score" else best.figures[name]
        values = (paper_score, low_score) if name == "score" else (paper[name], low[name])
        print(f"  {name:<16} {tuned_value:>10.4g} {values[0]:>12.4g} {values[1]:>12.4g}")
    misses = target_misses(best.figures)
    print(f"  targets missed by the tuned gait: {misses or 'none'}")
    _save(
        "paper_robot",
        {
            "wall_s": wall_s,
            "trials": status.finished,
            "complete": status.complete,
            "fell": status.fell,
            "infeasible": status.infeasible,
            "failed": status.failed,
            "tuned": {"score": best.score, "figures": best.figures,
                      "params": best.params.model_dump(mode="json")},
            "paper_gait": {"score": paper_score, "figures": paper},
            "swing_10mm": {"score": low_score, "figures": low},
            "targets_missed": misses,
            "load_average": load_before,
        },
    )  # fmt: skip
    assert wall_s <= TUNING_BUDGET_S
    assert best.score < min(paper_score, low_score) or math.isnan(low_score)
