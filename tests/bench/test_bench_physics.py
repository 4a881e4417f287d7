"""Physics check benchmarks: real-time factor, ``trotter simulate`` wall time, the paper's gait.

Run with ``uv run pytest tests/bench --override-ini addopts= -s``. Figures are printed and saved
to tests/bench/results/physics.json; timings are the best of a few repeats, each next to a
baseline measured in the same run (MuJoCo stepping the same model with no Python in the loop).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from app.model.robot import default_robot
from app.physics import SimulationSettings, build_model, commanded_angles, simulate
from app.physics.run import _initial_pose
from app.planning.gait import GaitParams, plan

RESULTS = Path(__file__).parent / "results"
TARGET_REAL_TIME_FACTOR = 20.0
REPEATS = 3
CYCLES = 10


def _save(name: str, data: dict) -> None:
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / "physics.json"
    saved = json.loads(path.read_text()) if path.exists() else {}
    saved[name] = data
    path.write_text(json.dumps(saved, indent=1) + "\n")


def _baseline_real_time_factor(paper, seconds: float = 10.0) -> float:
    """MuJoCo alone: the same model walking on precomputed 20 ms commands, no Python per step."""
    quadruped = build_model(paper.robot)
    model, data = quadruped.model, mujoco.MjData(quadruped.model)
    _initial_pose(quadruped, data, paper.joint_angles_rad[0].reshape(12))
    frames = commanded_angles(paper, np.arange(0.0, seconds, 0.02), "linear").reshape(-1, 12)
    frames = frames[:, np.argsort(quadruped.actuator_index)]
    started = time.perf_counter()
    for frame in frames:
        data.ctrl[:] = frame
        mujoco.mj_step(model, data, nstep=20)
    return seconds / (time.perf_counter() - started)


def _per_step_loop_real_time_factor(paper, seconds: float = 10.0) -> float:
    """The strictest Python loop: the command recomputed and set before every 1 ms step."""
    quadruped = build_model(paper.robot)
    model, data = quadruped.model, mujoco.MjData(quadruped.model)
    _initial_pose(quadruped, data, paper.joint_angles_rad[0].reshape(12))
    steps = round(seconds / model.opt.timestep)
    times = np.arange(steps) * model.opt.timestep
    commands = commanded_angles(paper, times, "linear").reshape(steps, 12)
    commands = commands[:, np.argsort(quadruped.actuator_index)]
    peak = np.zeros(12)
    started = time.perf_counter()
    for k in range(steps):
        data.ctrl[:] = commands[k]
        mujoco.mj_step(model, data)
        np.maximum(peak, np.abs(data.actuator_force), out=peak)
    return seconds / (time.perf_counter() - started)


def test_real_time_factor_at_1_ms():
    paper = plan(GaitParams())
    settings = SimulationSettings(cycles=CYCLES)
    assert settings.timestep_s == 0.001
    baseline = max(_baseline_real_time_factor(paper) for _ in range(REPEATS))
    simulate_rtf, simulate_cpu_rtf = 0.0, 0.0
    for _ in range(REPEATS):
        cpu_started = time.thread_time()
        result = simulate(paper, settings)
        cpu_s = time.thread_time() - cpu_started
        simulate_rtf = max(simulate_rtf, result.real_time_factor)
        simulated_s = result.physics_steps * settings.timestep_s
        simulate_cpu_rtf = max(simulate_cpu_rtf, simulated_s / cpu_s)
    per_step = max(_per_step_loop_real_time_factor(paper) for _ in range(REPEATS))
    met = simulate_rtf >= TARGET_REAL_TIME_FACTOR
    load = os.getloadavg()[0]
    print(
        f"\nreal-time factor, 12 joints, 1 ms step, paper's trot ({REPEATS} repeats, best; "
        f"{os.cpu_count()} cores, load average {load:.1f}):"
        f"\n  baseline (MuJoCo only, commands every 20 ms) {baseline:6.1f}x"
        f"\n  simulate() (Python control loop + recording) {simulate_rtf:6.1f}x"
        f"  target >= {TARGET_REAL_TIME_FACTOR:.0f}x: {'met' if met else 'NOT met'}"
        f"\n  simulate() per CPU second (incl. model build) {simulate_cpu_rtf:6.1f}x"
        f"\n  Python loop setting the command every 1 ms  {per_step:6.1f}x"
    )
    _save(
        "real_time_factor",
        {
            "baseline": baseline,
            "simulate": simulate_rtf,
            "simulate_cpu": simulate_cpu_rtf,
            "per_step_loop": per_step,
            "load_average": load,
        },
    )
    assert met


def test_simulate_wall_time_for_10_cycles():
    paper = plan(GaitParams())
    settings = SimulationSettings(cycles=CYCLES)
    in_process = []
    for _ in range(REPEATS):
        started = time.perf_counter()
        simulate(paper, settings)  # includes building the model from the URDF
        in_process.append(time.perf_counter() - started)
    command = [sys.executable, "-m", "app", "simulate", "--cycles", str(CYCLES)]
    baseline_command = [sys.executable, "-m", "app", "plan"]
    cli, cli_plan = [], []
    for _ in range(REPEATS):
        started = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True)
        cli.append(time.perf_counter() - started)
        started = time.perf_counter()
        subprocess.run(baseline_command, check=True, capture_output=True)
        cli_plan.append(time.perf_counter() - started)
    simulated_s = settings.settle_s + CYCLES * paper.params.period_s
    print(
        f"\nsimulate wall time, {CYCLES} cycles of 1 s + {settings.settle_s:g} s settling "
        f"({simulated_s:g} s simulated), best of {REPEATS}:"
        f"\n  simulate() in process         {min(in_process):6.3f} s"
        f"\n  trotter simulate --cycles {CYCLES}  {min(cli):6.3f} s"
        f"   (baseline: trotter plan {min(cli_plan):.3f} s, the start-up cost)"
    )
    _save(
        "simulate_wall_time_s",
        {"in_process": min(in_process), "cli": min(cli), "cli_plan_baseline": min(cli_plan)},
    )


def test_a_physics_check_in_its_child_process_start_to_result():
    """What the designer's "Run physics check" waits for: a run in a child of the warm fork
    server (``app.physics.job``), from start to the result, against the same ``simulate()`` in
    this process (the work itself). The child must not import anything heavy first: its fork
    server has MuJoCo and yourdfpy loaded."""
    import threading

    from app.physics import job

    paper = plan(GaitParams())
    settings = SimulationSettings()  # the check's defaults
    job.warm_up()
    simulate(paper, settings)  # this process warm too
    in_child, in_process = [], []
    for _ in range(REPEATS + 2):
        done = threading.Event()
        started = time.perf_counter()
        run = job.start_simulation(paper, settings, on_done=lambda *_, done=done: done.set())
        assert done.wait(120) and run.error is None, run.error
        in_child.append(time.perf_counter() - started)
        started = time.perf_counter()
        simulate(paper, settings)
        in_process.append(time.perf_counter() - started)
    print(
        f"\nphysics check ({settings.cycles} cycles), start to result, median of {len(in_child)}:"
        f"\n  in a child of the fork server  {1e3 * float(np.median(in_child)):7.1f} ms"
        f"   (first {1e3 * in_child[0]:.1f} ms)"
        f"\n  simulate() in this process     {1e3 * float(np.median(in_process)):7.1f} ms"
        "  (baseline)"
    )
    _save(
        "physics_check_start_to_result_s",
        {"child": float(np.median(in_child)), "first": in_child[0],
         "in_process": float(np.median(in_process))},
    )  # fmt: skip


def _variant(label: str, params: GaitParams | None = None, servo: dict | None = None, **settings):
    robot = default_robot()
    if servo:
        robot = dataclasses.replace(robot, servo=dataclasses.replace(robot.servo, **servo))
    gait = plan(params or GaitParams(), robot)
    if not gait.feasible:
        return label, None, gait.problems[0].message
    return label, simulate(gait, SimulationSettings(cycles=CYCLES, **settings)), None


def test_physics_of_the_papers_experiment_and_what_changes_it():
    """a = 0.1 m, T = 1 s, β = 0.5 (planned 0.1 m/s), then one change at a time."""
    variants = [
        _variant("paper: a 0.1 m, T 1 s, β 0.5, h 30 mm (linear)"),
        _variant("  step playback instead of linear", interpolation="step"),
        _variant("  swing height 20 mm", GaitParams(swing_height_m=0.02)),
        _variant("  swing height 15 mm", GaitParams(swing_height_m=0.015)),
        _variant("  swing height 10 mm", GaitParams(swing_height_m=0.01)),
        _variant("  duty 0.6", GaitParams(duty=0.6)),
        _variant("  duty 0.7", GaitParams(duty=0.7)),
        _variant("  T 0.8 s, a 0.08 m (same 0.1 m/s)", GaitParams(period_s=0.8, stride_m=0.08)),
        _variant("  40 keyframes", GaitParams(keyframes=40)),
        _variant("  body height 0.12 m", GaitParams(body_height_m=0.12)),
        _variant("  friction 0.5", friction=0.5),
        _variant("  friction 1.2", friction=1.2),
        _variant(
            "  servo at 6.8 V (0.14 s/60°, 21.5 kgf·cm)",
            servo={"seconds_per_60deg": 0.14, "stall_torque_nm": 21.5 * 0.0980665},
        ),
        _variant("  servo full torque at 2° error", servo={"full_torque_error_deg": 2.0}),
        _variant("  servo full torque at 10° error", servo={"full_torque_error_deg": 10.0}),
        _variant("  no rotor inertia (armature 0)", servo={"armature_kg_m2": 0.0}),
        _variant(
            "  swing 10 mm + T 0.8 s, a 0.08 m",
            GaitParams(swing_height_m=0.01, period_s=0.8, stride_m=0.08),
        ),
    ]
    header = (
        f"{'variant':48s} {'speed m/s':>16s} {'drift cm':>8s} {'yaw °':>6s} "
        f"{'roll rms/max °':>14s} {'pitch rms/max °':>15s} {'h min mm':>8s} "
        f"{'slip mean/max mm':>16s} {'torque/stall':>12s} {'fell':>4s}"
    )
    lines = [f"\nphysics of the paper's experiment, {CYCLES} cycles:", header]
    saved = {}
    for label, result, problem in variants:
        if result is None:
            lines.append(f"{label:48s} infeasible: {problem}")
            saved[label.strip()] = {"infeasible": problem}
            continue
        m = result.metrics
        speed = f"{m.mean_forward_speed_mps:.3f} ({100 * m.speed_ratio:3.0f}%)"
        lines.append(
            f"{label:48s} {speed:>16s} {100 * m.lateral_drift_m:8.1f} "
            f"{math.degrees(m.yaw_change_rad):6.1f} "
            f"{math.degrees(m.roll_rms_rad):6.1f}/{math.degrees(m.roll_max_rad):<7.1f} "
            f"{math.degrees(m.pitch_rms_rad):7.1f}/{math.degrees(m.pitch_max_rad):<7.1f} "
            f"{1e3 * m.min_body_height_m:8.1f} "
            f"{1e3 * m.foot_slip_mean_m:8.1f}/{1e3 * m.foot_slip_max_m:<7.1f} "
            f"{m.torque_ratio:12.2f} {'yes' if m.fell else 'no':>4s}"
        )
        saved[label.strip()] = m.to_dict()
    print("\n".join(lines))
    _save("paper_experiment", saved)
    paper = variants[0][1]
    assert paper is not None and paper.metrics.planned_speed_mps == 0.1
