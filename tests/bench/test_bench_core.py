"""Core benchmark (issues 2, 12): vectorised IK throughput, plan() time, a numerical IK baseline.

Not part of the default test run (pyproject's addopts ignores tests/bench); naming the folder
on the command line collects it all the same:

    uv run pytest tests/bench -s

Targets: >= 10 M leg solutions per second on one core, for the paper's fast path and for the
general leg (issue 12), measured in the same run on the paper robot's targets and on a synthetic
robot with every offset (tests/support/urdf_factory.py, ANYmal-like); plan() of 100 keyframes under
1 ms median; >= 1000x faster per target than scipy.optimize.least_squares on the same targets.
The figures are printed as a table and written to tests/bench/results/core.json.
"""

from __future__ import annotations

import os

# One core: numpy's elementwise ufuncs are single-threaded anyway, but BLAS-backed calls in scipy
# would otherwise spread over every core. Only effective if numpy is not imported yet.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import dataclasses  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

from app.model.kinematics import (  # noqa: E402
    forward_kinematics,
    inverse_kinematics,
    leg_plane_height_m,
)
from app.model.robot import LEG_SIGN_Y, Robot, default_robot, load_robot  # noqa: E402
from app.planning.gait import GaitParams, plan  # noqa: E402
from tests.support.urdf_factory import SYNTHETIC_ROBOTS, knee_bend_rad, write_robot  # noqa: E402

IK_LEG_TARGETS = 1_000_000
IK_RUNS = 7
PLAN_KEYFRAMES = 100
PLAN_RUNS = 300
BASELINE_SAMPLE = 1000

TARGET_LEGS_PER_S = 10e6
TARGET_PLAN_S = 1e-3
TARGET_SPEEDUP = 1000.0

RESULTS = Path(__file__).parent / "results" / "core.json"


def _one_core() -> str:
    """Pin this process to one CPU for the measurements; returns a note for the table."""
    if not hasattr(os, "sched_setaffinity"):
        return "not pinned (no sched_setaffinity)"
    cpus = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpus[-1]})
    return f"pinned to CPU {cpus[-1]} of {len(cpus)}"


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _leg_fk(q, hip, sign_y, robot: Robot):
    """One leg's FK and Jacobian in plain floats, for the per-target numerical solver."""
    t1, t2, t3 = q
    s1, c1 = math.sin(t1), math.cos(t1)
    s2, c2 = math.sin(t2), math.cos(t2)
    s23, c23 = math.sin(t2 + t3), math.cos(t2 + t3)
    l1, l2, l3 = robot.l1_m, robot.l2_m, robot.l3_m
    reach = l1 + l2 * c2 + l3 * c23
    foot = (hip[0] + l2 * s2 + l3 * s23, hip[1] + sign_y * s1 * reach, hip[2] - c1 * reach)
    d_reach_2, d_reach_3 = -(l2 * s2 + l3 * s23), -l3 * s23
    jacobian = (
        (0.0, l2 * c2 + l3 * c23, l3 * c23),
        (sign_y * c1 * reach, sign_y * s1 * d_reach_2, sign_y * s1 * d_reach_3),
        (s1 * reach, -c1 * d_reach_2, -c1 * d_reach_3),
    )
    return foot, jacobian


def _numerical_ik(targets, legs, robot: Robot):
    """scipy.optimize.least_squares for each leg target, with the analytic Jacobian and the
    joint limits as bounds, from a bent-knee standing pose."""
    hip = robot.hip_positions_m
    solutions = np.empty((len(targets), 3))
    for n, (target, leg) in enumerate(zip(targets, legs, strict=True)):
        leg_hip, sign = hip[leg], LEG_SIGN_Y[leg]
        lower, upper = robot.joint_lower_rad[leg], robot.joint_upper_rad[leg]

        def residual(q, target=target, leg_hip=leg_hip, sign=sign):
            foot, _ = _leg_fk(q, leg_hip, sign, robot)
            return np.array(foot) - target

        def jacobian(q, leg_hip=leg_hip, sign=sign):
            return np.array(_leg_fk(q, leg_hip, sign, robot)[1])

        fit = least_squares(
            residual,
            x0=np.array([0.0, -0.6, 1.2]),
            jac=jacobian,
            bounds=(lower, upper),
            xtol=1e-12,
            ftol=1e-12,
            gtol=1e-12,
        )
        solutions[n] = fit.x
    return solutions


def _median_time(function, runs: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times), times


@pytest.fixture(scope="module")
def figures(tmp_path_factory) -> dict:
    general = load_robot(write_robot(tmp_path_factory.mktemp("robot"), SYNTHETIC_ROBOTS["anymal"]))
    affinity_before = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    pinning = _one_core()
    try:
        return _measure(pinning, general)
    finally:
        if affinity_before is not None:
            os.sched_setaffinity(0, affinity_before)


def _general_targets(robot: Robot, rng: np.random.Generator, rows: int) -> np.ndarray:
    """Reachable targets of a general robot: FK of random angles within its limits, each knee on
    its default branch away from straight and folded, each foot below its hip roll axis."""
    chosen: list[np.ndarray] = []
    while sum(len(c) for c in chosen) < rows:
        q = rng.uniform(robot.joint_lower_rad, robot.joint_upper_rad, size=(rows, 4, 3))
        bend = knee_bend_rad(q, robot) * robot.knee_branch
        keep = (leg_plane_height_m(q, robot) < -0.005) & (bend > 0.05) & (bend < np.pi - 0.05)
        chosen.append(q[np.all(keep, axis=-1)])
    return forward_kinematics(np.ascontiguousarray(np.concatenate(chosen)[:rows]), robot)


def _interleaved_median_s(functions: dict, runs: int) -> dict[str, tuple[float, list[float]]]:
    """Median wall time of each function, run in turns so that load on the machine hits all
    alike; also the median CPU time of this thread (``name + "_cpu"``), which a busy neighbour
    on the same core inflates less."""
    times: dict[str, list[float]] = {name: [] for name in functions}
    cpu: dict[str, list[float]] = {name: [] for name in functions}
    for _ in range(runs):
        for name, function in functions.items():
            start, start_cpu = time.perf_counter(), time.thread_time()
            function()
            times[name].append(time.perf_counter() - start)
            cpu[name].append(time.thread_time() - start_cpu)
    medians = {name: (statistics.median(t), t) for name, t in times.items()}
    medians.update({f"{name}_cpu": (statistics.median(t), t) for name, t in cpu.items()})
    return medians


def _measure(pinning: str, general: Robot) -> dict:
    robot = default_robot()
    rng = np.random.default_rng(2011)
    rows = IK_LEG_TARGETS // 4
    # Reachable targets: FK of random angles within the joint limits, knee on the paper's branch,
    # foot below the hip roll axis (R > 0, where the IK's hip solution is the in-limit one).
    lower = robot.joint_lower_rad.copy()
    lower[:, 2] = 0.05
    angles = rng.uniform(lower, robot.joint_upper_rad, size=(2 * rows, 4, 3))
    t2, t23 = angles[..., 1], angles[..., 1] + angles[..., 2]
    reach = robot.l1_m + robot.l2_m * np.cos(t2) + robot.l3_m * np.cos(t23)
    angles = np.ascontiguousarray(angles[np.all(reach > 0.005, axis=-1)][:rows])
    assert len(angles) == rows
    targets = forward_kinematics(angles, robot)

    # The general closed form on the same robot and targets, and on a robot with every offset.
    paper_as_general = dataclasses.replace(robot, paper=None)
    general_targets = _general_targets(general, rng, rows)
    cases = {
        "paper": (robot, targets),
        "general_same_targets": (paper_as_general, targets),
        "general_offset_robot": (general, general_targets),
    }
    for case_robot, case_targets in cases.values():
        inverse_kinematics(case_targets[:1000], case_robot)  # warm-up
    timed = _interleaved_median_s(
        {name: (lambda r=r, t=t: inverse_kinematics(t, r)) for name, (r, t) in cases.items()},
        IK_RUNS,
    )
    ik_median_s, ik_times = timed["paper"]
    ik_cpu_s = timed["paper_cpu"][0]
    result = inverse_kinematics(targets, robot)
    ok_share = float(result.ok.mean())
    legs_per_s = IK_LEG_TARGETS / ik_median_s
    general_ik = {}
    for name in ("general_same_targets", "general_offset_robot"):
        case_robot, case_targets = cases[name]
        case = inverse_kinematics(case_targets, case_robot)
        general_ik[name] = {
            "robot": case_robot.name if name != "general_same_targets" else "little_quadruped",
            "runs_s": timed[name][1],
            "median_s": timed[name][0],
            "legs_per_s": IK_LEG_TARGETS / timed[name][0],
            "cpu_legs_per_s": IK_LEG_TARGETS / timed[f"{name}_cpu"][0],
            "ok_share": float(case.ok.mean()),
            "max_error_m": float(
                np.abs(forward_kinematics(case.angles_rad, case_robot) - case_targets).max()
            ),
        }
    same = inverse_kinematics(targets, paper_as_general)
    general_ik["general_same_targets"]["max_angle_difference_rad"] = float(
        np.abs(same.angles_rad - result.angles_rad).max()
    )

    params = GaitParams(keyframes=PLAN_KEYFRAMES)
    for _ in range(20):
        plan(params, robot)  # warm-up
    plan_median_s, _ = _median_time(lambda: plan(params, robot), PLAN_RUNS)
    assert plan(params, robot).feasible

    # The baseline solves a sample of the same targets, one leg at a time.
    picks = rng.choice(IK_LEG_TARGETS, size=BASELINE_SAMPLE, replace=False)
    sample_rows, sample_legs = np.divmod(picks, 4)
    sample = targets[sample_rows, sample_legs]
    start = time.perf_counter()
    numeric = _numerical_ik(sample, sample_legs, robot)
    baseline_s = (time.perf_counter() - start) / BASELINE_SAMPLE
    reached = np.array(
        [
            _leg_fk(q, robot.hip_positions_m[leg], LEG_SIGN_Y[leg], robot)[0]
            for q, leg in zip(numeric, sample_legs, strict=True)
        ]
    )
    baseline_error = np.linalg.norm(reached - sample, axis=-1)
    analytic_error = np.linalg.norm(
        forward_kinematics(result.angles_rad, robot)[sample_rows, sample_legs] - sample, axis=-1
    )
    vector_per_target_s = ik_median_s / IK_LEG_TARGETS
    speedup = baseline_s / vector_per_target_s

    figures = {
        "machine": {
            "cpu": _cpu_name(),
            "cores": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0],
            "pinning": pinning,
            "python": platform.python_version(),
            "numpy": np.__version__,
            "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
        },
        "ik": {
            "leg_targets": IK_LEG_TARGETS,
            "runs_s": ik_times,
            "median_s": ik_median_s,
            "legs_per_s": legs_per_s,
            "cpu_legs_per_s": IK_LEG_TARGETS / ik_cpu_s,
            "ok_share": ok_share,
        },
        "general_ik": general_ik,
        "plan": {"keyframes": PLAN_KEYFRAMES, "runs": PLAN_RUNS, "median_s": plan_median_s},
        "baseline": {
            "method": "scipy.optimize.least_squares (trf, analytic Jacobian, joint-limit bounds)",
            "sample": BASELINE_SAMPLE,
            "per_target_s": baseline_s,
            "converged_share_1e-9m": float(np.mean(baseline_error < 1e-9)),
            "analytic_max_error_m": float(analytic_error.max()),
        },
        "vectorised_per_target_s": vector_per_target_s,
        "speedup": speedup,
    }
    _print_table(figures)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(figures, indent=1) + "\n")
    return figures


def _print_table(f: dict) -> None:
    m = f["machine"]
    mark = {True: "pass", False: "FAIL"}
    general = f["general_ik"]
    rows = [
        (
            f"IK throughput, paper fast path, {f['ik']['leg_targets']:.0e} targets (median of "
            f"{IK_RUNS})",
            f"{f['ik']['legs_per_s'] / 1e6:.2f} M legs/s",
            f">= {TARGET_LEGS_PER_S / 1e6:.0f} M legs/s",
            mark[f["ik"]["legs_per_s"] >= TARGET_LEGS_PER_S],
        ),
        (
            "IK throughput, general leg, the same robot and targets",
            f"{general['general_same_targets']['legs_per_s'] / 1e6:.2f} M legs/s",
            f">= {TARGET_LEGS_PER_S / 1e6:.0f} M legs/s",
            mark[general["general_same_targets"]["legs_per_s"] >= TARGET_LEGS_PER_S],
        ),
        (
            f"IK throughput, general leg, {general['general_offset_robot']['robot']}",
            f"{general['general_offset_robot']['legs_per_s'] / 1e6:.2f} M legs/s",
            f">= {TARGET_LEGS_PER_S / 1e6:.0f} M legs/s",
            mark[general["general_offset_robot"]["legs_per_s"] >= TARGET_LEGS_PER_S],
        ),
        (
            f"plan(), {PLAN_KEYFRAMES} keyframes (median of {PLAN_RUNS})",
            f"{f['plan']['median_s'] * 1e3:.3f} ms",
            f"< {TARGET_PLAN_S * 1e3:.0f} ms",
            mark[f["plan"]["median_s"] < TARGET_PLAN_S],
        ),
        (
            "vectorised IK, per leg target",
            f"{f['vectorised_per_target_s'] * 1e9:.1f} ns",
            "",
            "",
        ),
        (
            f"baseline: least_squares, per target ({BASELINE_SAMPLE} targets)",
            f"{f['baseline']['per_target_s'] * 1e6:.0f} µs",
            "",
            "",
        ),
        (
            "speed-up over the numerical baseline",
            f"{f['speedup']:,.0f}x",
            f">= {TARGET_SPEEDUP:,.0f}x",
            mark[f["speedup"] >= TARGET_SPEEDUP],
        ),
    ]
    print()
    print(f"Core benchmark on {m['cpu']} ({m['cores']} CPUs, {m['pinning']}),")
    print(
        f"Python {m['python']}, numpy {m['numpy']}, 1-min load average {m['load_average_1min']:.2f}"
        f"; OPENBLAS_CORETYPE={m['OPENBLAS_CORETYPE']} (no effect on elementwise numpy)"
    )
    width = max(len(r[0]) for r in rows)
    print(f"{'measure':<{width}}  {'figure':>16}  {'target':>16}  result")
    for name, figure, target, result in rows:
        print(f"{name:<{width}}  {figure:>16}  {target:>16}  {result}")
    print(
        "IK by CPU time of the thread (less sensitive to load): paper "
        f"{f['ik']['cpu_legs_per_s'] / 1e6:.2f}, general on the same targets "
        f"{general['general_same_targets']['cpu_legs_per_s'] / 1e6:.2f}, general on "
        f"{general['general_offset_robot']['robot']} "
        f"{general['general_offset_robot']['cpu_legs_per_s'] / 1e6:.2f} M legs/s"
    )
    print(
        f"general leg: ok share {general['general_offset_robot']['ok_share']:.4f}, max FK error "
        f"{general['general_offset_robot']['max_error_m']:.1e} m; on the paper's targets it "
        f"differs from the fast path by at most "
        f"{general['general_same_targets']['max_angle_difference_rad']:.1e} rad"
    )
    print(
        f"IK ok share {f['ik']['ok_share']:.4f}; baseline converged to 1e-9 m for "
        f"{f['baseline']['converged_share_1e-9m']:.3f} of its targets; analytic IK max error "
        f"{f['baseline']['analytic_max_error_m']:.1e} m on the same targets"
    )


def test_ik_throughput_on_one_core(figures):
    assert figures["ik"]["ok_share"] > 0.99  # the targets are reachable: real solutions
    assert figures["ik"]["legs_per_s"] >= TARGET_LEGS_PER_S


def test_general_leg_ik_throughput_on_one_core(figures):
    for case in figures["general_ik"].values():
        assert case["ok_share"] > 0.99  # reachable targets: real solutions
        assert case["max_error_m"] < 1e-9
        assert case["legs_per_s"] >= TARGET_LEGS_PER_S
    assert figures["general_ik"]["general_same_targets"]["max_angle_difference_rad"] < 1e-8


def test_plan_of_100_keyframes_under_1_ms(figures):
    assert figures["plan"]["median_s"] < TARGET_PLAN_S


def test_vectorised_ik_beats_the_numerical_baseline_1000x(figures):
    assert figures["baseline"]["converged_share_1e-9m"] > 0.9  # a working baseline
    assert figures["baseline"]["analytic_max_error_m"] < 1e-9
    assert figures["speedup"] >= TARGET_SPEEDUP
