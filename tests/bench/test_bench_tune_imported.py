"""Issue 20: tune a robot of your own straight away. For a Mini-Pupper-sized and a
SpotMicro-sized robot (``trotter robot new``), ``trotter tune --robot NAME`` with no other
flags (its default gait, its own bounds, 2 workers, a few minutes each), then the default gait
and the tuned one side by side in the worst of fresh perturbed worlds (another seed, never seen
by the search): speed against the target (the default gait's speed), roll and pitch RMS, drift,
whether it fell. The targets: speed within ±5 %, roll and pitch RMS under 2°.

    uv run pytest tests/bench --bench -s -k tune_imported

``TROTTER_BENCH_TUNE_S`` sets each robot's search time (default 240 s); below the default the
bench only checks that it runs and reports (a smoke run), at it the tuned gait must meet the
targets. Writes tests/bench/results/tune_imported.json.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import mujoco

from app.core.paths import user_robots_dir
from app.model.robot import Robot, load_robot
from app.planning.default_gait import robot_default_gait
from app.planning.gait import GaitParams
from app.planning.presets import load_preset_file
from app.tuning.evaluate import Candidate, Evaluation, evaluate_gait
from app.tuning.spec import TuningSpec, make_spec
from tests.unit.cli.test_plan import run_main
from tests.unit.planning.test_default_gait import PUPPER, SPOT

RESULTS = Path(__file__).parent / "results"
FULL_BUDGET_S = 240.0
BUDGET_S = float(os.environ.get("TROTTER_BENCH_TUNE_S", FULL_BUDGET_S))
FRESH_SEED = 1000
# name: (dimensions, servo, total mass in kg): a Mini Pupper (0.56 kg, 9 g-class servos) and a
# SpotMicro (about 1.6 kg on standard-size servos).
ROBOTS = {
    "pupper": (PUPPER, "MG92B", 0.6),
    "spotmicro": (SPOT, "DS3218MG", 1.6),
}
ROWS = ("speed_mps", "roll_rms_deg", "pitch_rms_deg", "drift_cm_per_m", "torque_ratio")


def _evaluate(spec: TuningSpec, robot: Robot, params: GaitParams) -> Evaluation:
    """``params`` in every world of ``spec``, no world skipped."""
    candidate = Candidate(
        -1, {}, params, None, robot, spec.worlds, spec.simulation, spec.score,
        spec.target_speed_mps,
    )  # fmt: skip
    return evaluate_gait(candidate, lambda fraction: None)


def _meets(evaluation: Evaluation, target_mps: float) -> bool:
    f = evaluation.figures
    return (
        evaluation.outcome == "complete"
        and abs(f["speed_mps"] / target_mps - 1.0) <= 0.05
        and f["roll_rms_deg"] < 2.0
        and f["pitch_rms_deg"] < 2.0
    )


def _tune(capsys, tmp_path: Path, name: str) -> dict:
    dims, servo, mass = ROBOTS[name]
    code, _, err = run_main(capsys, "robot", "new", name, *dims, "--servo", servo,
                            "--mass", str(mass))  # fmt: skip
    assert code == 0, err
    robot = load_robot(user_robots_dir() / name)
    default = robot_default_gait(robot)
    output = tmp_path / f"{name}.json"
    started = time.perf_counter()
    code, out, err = run_main(
        capsys, "tune", "--robot", name, "--workers", "2", "--timeout", f"{BUDGET_S:g}",
        "--storage", f"sqlite:///{tmp_path / f'{name}.db'}", "--output", str(output), "-q",
    )  # fmt: skip
    wall_s = time.perf_counter() - started
    assert code == 0, err
    fresh = make_spec(robot, default, world_seed=FRESH_SEED)
    gaits = {"default": default}
    if output.exists():  # else no trial completed (every one fell): nothing was written
        gaits["tuned"] = load_preset_file(output, robot.name)
    results = {label: _evaluate(fresh, robot, gait) for label, gait in gaits.items()}
    trials = next(line for line in out.splitlines() if "this run:" in line).strip()
    return {
        "robot": name,
        "servo": servo,
        "mass_kg": mass,
        "wall_s": wall_s,
        "search": trials,
        "target_mps": fresh.target_speed_mps,
        "worlds": len(fresh.worlds),
        "gaits": gaits,
        "results": results,
    }


def _print(report: dict) -> None:
    target = report["target_mps"]
    print(
        f"\n== {report['robot']} ({report['servo']}, {report['mass_kg']:g} kg): tuned "
        f"{report['wall_s']:.0f} s; {report['search']} =="
    )
    if "tuned" not in report["gaits"]:
        print("  tuned    none: no trial completed in the search's worlds")
    for label, gait in report["gaits"].items():
        print(
            f"  {label:<8} stride {gait.stride_m:.3f} m, swing {gait.swing_height_m:.3f} m, "
            f"body {gait.body_height_m:.3f} m, period {gait.period_s:.3g} s, duty "
            f"{gait.duty:.3g}, sway {gait.sway:.2g}, knees {gait.knee_sign}"
        )
    results = report["results"]
    print(
        f"  worst of {report['worlds']} fresh worlds (seed {FRESH_SEED}), target {target:.3g} m/s"
    )
    print(f"  {'figure':<16}" + "".join(f"{name:>12}" for name in results))
    for row in ROWS:
        cells = [f"{e.figures.get(row, float('nan')):>12.4g}" for e in results.values()]
        print(f"  {row:<16}" + "".join(cells))
    print("  fell            " + "".join(f"{e.outcome == 'fell'!s:>12}" for e in results.values()))
    print("  meets targets   " + "".join(f"{_meets(e, target)!s:>12}" for e in results.values()))


def test_tune_a_pupper_and_a_spotmicro_from_their_default_gaits(capsys, tmp_path):
    mujoco.set_mju_user_warning(lambda message: None)
    load_before = os.getloadavg()
    reports = [_tune(capsys, tmp_path, name) for name in ROBOTS]
    load_after = os.getloadavg()
    with capsys.disabled():
        print(f"\nload average {load_before[0]:.1f} before, {load_after[0]:.1f} after")
        for report in reports:
            _print(report)
    RESULTS.mkdir(exist_ok=True)
    saved = {
        report["robot"]: {
            "budget_s": BUDGET_S,
            "wall_s": report["wall_s"],
            "search": report["search"],
            "target_mps": report["target_mps"],
            **{
                label: {
                    "params": report["gaits"][label].model_dump(mode="json"),
                    "outcome": e.outcome,
                    "figures": e.figures,
                    "meets_targets": _meets(e, report["target_mps"]),
                }
                for label, e in report["results"].items()
            },
        }
        for report in reports
    }
    saved["load_average"] = {"before": load_before, "after": load_after}
    (RESULTS / "tune_imported.json").write_text(json.dumps(saved, indent=1) + "\n")
    for report in reports:
        assert report["results"]["default"].outcome in ("complete", "fell")
        if BUDGET_S >= FULL_BUDGET_S:
            tuned = report["results"].get("tuned")
            assert tuned is not None and _meets(tuned, report["target_mps"]), report["robot"]
