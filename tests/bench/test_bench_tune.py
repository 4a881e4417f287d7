"""Tuner benchmark: physics evaluations per minute with two workers against one. (The full
tuning of the paper's robot, with its baselines, is ``test_bench_tuning_targets.py``.)

Run with ``uv run pytest tests/bench --bench -s -k tune``. Figures are printed and saved to
tests/bench/results/tune.json, each next to its baseline from the same run, with the load
average (the machine is shared: other work takes cores from the workers).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import optuna

from app.model.robot import default_robot
from app.planning.gait import GaitParams
from app.tuning.spec import make_spec
from app.tuning.tuner import TuningRun

RESULTS = Path(__file__).parent / "results"
ROBOT = default_robot()
TARGET_SPEEDUP = 1.8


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
