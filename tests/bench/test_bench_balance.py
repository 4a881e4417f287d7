"""Balance benchmark (issue 10): does the body sway make the paper's trot walk as planned, and
what else does? Plus what the sway costs plan().

    uv run pytest tests/bench --bench -s -k balance

The paper's experiment (a = 0.1 m, T = 1 s, β = 0.5, 10 cycles, linear playback, planned
0.1 m/s) in the physics check at swing heights 30, 15 and 10 mm, each variant next to the
sway-0 baseline of the same swing height from this run: the sway (cart-table ZMP on the support
line, the default, and the static CoM on it), the unsmoothed prototype of the issue (the body
centre moved onto the stance diagonal), a short four-foot overlap (β = 0.55), the knee branch,
swing-foot touchdown and lift-off timing, a body pitch bias, and combinations. Each run is
repeated at foot friction 0.6 and 1.0 too, and the slowest of the three is reported beside the
default one, so a lucky run does not pass for a better gait.

The table is printed and written to tests/bench/results/balance.json.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

import app.planning.gait as gait_module
from app.model.kinematics import inverse_kinematics
from app.model.robot import default_robot
from app.physics import ContactSettings, SimulationSettings, build_model, simulate
from app.physics.metrics import PhysicsMetrics
from app.planning.gait import GaitParams, GaitPlan, plan

RESULTS = Path(__file__).parent / "results" / "balance.json"
CYCLES = 10
FRICTIONS = (0.8, 0.6, 1.0)  # the default first
SWINGS_M = (0.03, 0.015, 0.01)
PLAN_KEYFRAMES = 100
PLAN_RUNS = 200

Transform = Callable[[GaitPlan], GaitPlan]


def _replanned(result: GaitPlan, body: np.ndarray, feet_world: np.ndarray) -> GaitPlan:
    """``result`` with another body path or world feet: body-frame feet, IK and speeds again."""
    feet_body = feet_world - body[:, None, :]
    ik = inverse_kinematics(feet_body, result.robot, np.asarray(result.params.knee_sign, float))
    assert ik.ok.all(), "a benchmark variant left the legs' reach"
    speed = np.abs(np.roll(ik.angles_rad, -1, axis=0) - ik.angles_rad)
    speed /= result.params.keyframe_interval_s
    return dataclasses.replace(
        result,
        body_world_m=body,
        feet_world_m=feet_world,
        feet_body_m=feet_body,
        joint_angles_rad=ik.angles_rad,
        joint_speed_rad_s=speed,
    )


def prototype(result: GaitPlan) -> GaitPlan:
    """The issue's prototype: the body centre itself moved sideways onto the stance diagonal at
    every keyframe (the legs' masses ignored, no blend: a corner at each switch)."""
    body = result.body_world_m.copy()
    for k in range(result.frames):
        down = np.flatnonzero(result.contact[k])
        if down.size != 2:
            continue
        a, b = result.feet_world_m[k, down, :2]
        body[k, 1] = a[1] + (body[k, 0] - a[0]) * (b[1] - a[1]) / (b[0] - a[0])
    return _replanned(result, body, result.feet_world_m)


def swing_timing(early: float, late: float) -> Transform:
    """The swing's lift (equation (8)'s Z) squeezed into [late, 1 - early] of the swing time:
    the foot leaves the ground ``late`` of the swing later and lands ``early`` sooner, X as
    planned (it is within a millimetre of the support point there)."""

    def transform(result: GaitPlan) -> GaitPlan:
        params = result.params
        phase = np.mod(result.times_s[:, None] / params.period_s + params.phase_offsets, 1.0)
        s = np.where(phase < params.duty, 0.0, (phase - params.duty) / (1.0 - params.duty))
        squeezed = np.clip((s - late) / (1.0 - early - late), 0.0, 1.0)
        feet = result.feet_world_m.copy()
        feet[..., 2] = gait_module.swing_position(squeezed, 0.0, params.swing_height_m)[..., 1]
        return _replanned(result, result.body_world_m, feet)

    return transform


def pitched(degrees: float) -> Transform:
    """The body pitched nose-down by ``degrees`` (negative: nose up) about its centre."""

    def transform(result: GaitPlan) -> GaitPlan:
        angle = math.radians(degrees)
        turn = np.array(
            [
                [math.cos(angle), 0, -math.sin(angle)],
                [0, 1, 0],
                [math.sin(angle), 0, math.cos(angle)],
            ]
        )
        # World feet seen from the pitched body: R^T (p - B), written for row vectors.
        feet_body = (result.feet_world_m - result.body_world_m[:, None, :]) @ turn
        ik = inverse_kinematics(feet_body, result.robot, np.asarray(result.params.knee_sign, float))
        assert ik.ok.all()
        return dataclasses.replace(result, feet_body_m=feet_body, joint_angles_rad=ik.angles_rad)

    return transform


KNEES_FORWARD = (-1, -1, -1, -1)
# (label, GaitParams changes, plan transform); swing height is added per group.
VARIANTS: list[tuple[str, dict, Transform | None]] = [
    ("paper, sway 0 (baseline)", {}, None),
    ("sway 1 (ZMP on the diagonal, default)", {"sway": 1.0}, None),
    ("sway 1, static: CoM on the diagonal", {"sway": 1.0, "sway_zmp": 0.0}, None),
    ("sway 0.5 (ZMP)", {"sway": 0.5}, None),
    ("issue's prototype: body centre on the diagonal", {}, prototype),
    ("duty 0.55 (four-foot overlap)", {"duty": 0.55}, None),
    ("duty 0.55 + sway 1", {"duty": 0.55, "sway": 1.0}, None),
    ("knees forward", {"knee_sign": KNEES_FORWARD}, None),
    ("knees forward + sway 1", {"knee_sign": KNEES_FORWARD, "sway": 1.0}, None),
    ("knees forward + duty 0.55", {"knee_sign": KNEES_FORWARD, "duty": 0.55}, None),
    ("front knees back, hind forward", {"knee_sign": (1, 1, -1, -1)}, None),
    ("front knees forward, hind back", {"knee_sign": (-1, -1, 1, 1)}, None),
    ("lift-off 10 % of the swing later", {}, swing_timing(0.0, 0.1)),
    ("touch-down 10 % of the swing sooner", {}, swing_timing(0.1, 0.0)),
    ("body pitched 2° nose down", {}, pitched(2.0)),
    ("body pitched 2° nose up", {}, pitched(-2.0)),
    ("40 keyframes + sway 1", {"keyframes": 40, "sway": 1.0}, None),
]


def _row(metrics: list[PhysicsMetrics]) -> dict:
    first = metrics[0]
    return {
        "speed_mps": first.mean_forward_speed_mps,
        "speed_ratio": first.speed_ratio,
        "slowest_speed_mps_over_friction": min(m.mean_forward_speed_mps for m in metrics),
        "roll_rms_deg": math.degrees(first.roll_rms_rad),
        "roll_max_deg": math.degrees(first.roll_max_rad),
        "pitch_rms_deg": math.degrees(first.pitch_rms_rad),
        "pitch_max_deg": math.degrees(first.pitch_max_rad),
        "lateral_drift_m": first.lateral_drift_m,
        "worst_lateral_drift_m_over_friction": max(abs(m.lateral_drift_m) for m in metrics),
        "yaw_deg": math.degrees(first.yaw_change_rad),
        "fell": first.fell,
        "fell_over_friction": any(m.fell for m in metrics),
        "torque_ratio": first.torque_ratio,
        "worst_torque_ratio_over_friction": max(m.torque_ratio for m in metrics),
        "saturated_share": first.saturated_share,
        "swing_touch_share": first.swing_touch_share,
    }


def _physics() -> dict:
    robot = default_robot()
    models = {f: build_model(robot, ContactSettings(friction=f), 0.001) for f in FRICTIONS}
    mujoco.set_mju_user_warning(lambda message: None)
    table: dict[str, dict] = {}
    for swing in SWINGS_M:
        group = f"swing {swing * 1e3:.0f} mm"
        for label, update, transform in VARIANTS:
            params = GaitParams(swing_height_m=swing, **update)
            result = plan(params, robot)
            if transform is not None and result.feasible:
                result = transform(result)
            key = f"{group}: {label}"
            if not result.feasible:
                table[key] = {"infeasible": result.problems[0].message}
                continue
            runs = [
                simulate(
                    result, SimulationSettings(cycles=CYCLES, friction=f), quadruped=models[f]
                ).metrics
                for f in FRICTIONS
            ]
            table[key] = {"group": group, "params": params.model_dump(mode="json"), **_row(runs)}
            table[key]["baseline"] = f"{group}: {VARIANTS[0][0]}"
    return table


def _plan_cost() -> dict:
    """plan() of 100 keyframes, median wall time on one core: sway 0, sway 1 with its profile
    cached (the designer's preview frames, a re-plan of the same gait) and solved afresh (a
    slider move)."""
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    if affinity is not None:
        os.sched_setaffinity(0, {sorted(affinity)[-1]})
    try:
        robot = default_robot()
        cases = {
            "sway 0 (baseline)": (GaitParams(keyframes=PLAN_KEYFRAMES), False),
            "sway 1, profile cached": (GaitParams(keyframes=PLAN_KEYFRAMES, sway=1.0), False),
            "sway 1, solved afresh": (GaitParams(keyframes=PLAN_KEYFRAMES, sway=1.0), True),
            "sway 1 static, solved afresh": (
                GaitParams(keyframes=PLAN_KEYFRAMES, sway=1.0, sway_zmp=0.0),
                True,
            ),
        }
        for params, _ in cases.values():
            for _ in range(20):
                plan(params, robot)
        # Round-robin, so a machine that speeds up or slows down mid-run touches every case alike.
        times: dict[str, list[float]] = {name: [] for name in cases}
        cpu_times: dict[str, list[float]] = {name: [] for name in cases}
        for _ in range(PLAN_RUNS):
            for name, (params, fresh) in cases.items():
                if fresh:
                    gait_module._SWAY_CACHE.clear()
                else:
                    plan(params, robot)  # solved, should a fresh case have cleared it
                started, cpu_started = time.perf_counter(), time.thread_time()
                plan(params, robot)
                cpu_times[name].append(time.thread_time() - cpu_started)
                times[name].append(time.perf_counter() - started)
        medians = {name: statistics.median(values) for name, values in times.items()}
        cpu = {name: statistics.median(values) for name, values in cpu_times.items()}
        return {
            "keyframes": PLAN_KEYFRAMES,
            "runs": PLAN_RUNS,
            "median_s": medians,
            "median_cpu_s": cpu,
            "load_average_1min": os.getloadavg()[0],
        }
    finally:
        if affinity is not None:
            os.sched_setaffinity(0, affinity)


def _print(table: dict, cost: dict) -> None:
    print(
        f"\nphysics of the paper's experiment with balance changes, {CYCLES} cycles, "
        "planned 0.1 m/s"
    )
    print("(speed at friction 0.8, the slowest of 0.6/0.8/1.0 in brackets; Δ against the baseline)")
    header = (
        f"{'variant':52s} {'speed m/s':>9s} {'(slowest)':>9s} {'Δ':>7s} {'roll rms/max °':>14s} "
        f"{'pitch rms/max °':>15s} {'drift cm':>8s} {'torque':>6s} {'fell':>4s}"
    )
    for key, row in table.items():
        if key.endswith(VARIANTS[0][0]):
            print(f"\n{row.get('group', key)}\n{header}")
        label = key.split(": ", 1)[1]
        if "infeasible" in row:
            print(f"{label:52s} infeasible: {row['infeasible']}")
            continue
        base = table[row["baseline"]]
        delta = row["speed_mps"] - base["speed_mps"]
        print(
            f"{label:52s} {row['speed_mps']:9.4f} {row['slowest_speed_mps_over_friction']:9.4f} "
            f"{delta:+7.4f} {row['roll_rms_deg']:6.2f}/{row['roll_max_deg']:<7.2f} "
            f"{row['pitch_rms_deg']:7.2f}/{row['pitch_max_deg']:<7.2f} "
            f"{100 * row['lateral_drift_m']:8.1f} {row['torque_ratio']:6.2f} "
            f"{'yes' if row['fell_over_friction'] else 'no':>4s}"
        )
    print(
        f"\nplan(), {cost['keyframes']} keyframes, median of {cost['runs']} (one core, load "
        f"average {cost['load_average_1min']:.1f}): wall clock, thread CPU time"
    )
    base, base_cpu = (
        cost["median_s"]["sway 0 (baseline)"],
        cost["median_cpu_s"]["sway 0 (baseline)"],
    )
    for name, value in cost["median_s"].items():
        used = cost["median_cpu_s"][name]
        print(
            f"  {name:32s} {value * 1e3:7.3f} ms ({value / base:4.1f}x)  "
            f"{used * 1e3:7.3f} ms CPU ({used / base_cpu:4.1f}x)"
        )


def test_balance_in_physics_and_the_sways_cost():
    table = _physics()
    cost = _plan_cost()
    _print(table, cost)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(
        json.dumps(
            {"load_average_1min": os.getloadavg()[0], "physics": table, "plan": cost}, indent=1
        )
        + "\n"
    )
    baseline = table[f"swing 30 mm: {VARIANTS[0][0]}"]
    swayed = table["swing 30 mm: sway 1 (ZMP on the diagonal, default)"]
    # The paper's gait rocks and stalls (docs/physics_and_balance.md).
    assert baseline["speed_ratio"] < 0.5
    # The sway walks the 30 mm gait faster in every friction, and no run falls.
    assert swayed["slowest_speed_mps_over_friction"] > baseline["speed_mps"] + 0.02
    assert not any(row.get("fell_over_friction") for row in table.values())
    cpu = cost["median_cpu_s"]
    assert cpu["sway 1, profile cached"] < 2 * cpu["sway 0 (baseline)"]  # playback and re-plans
    assert cpu["sway 1, solved afresh"] < 10e-3  # a slider move, well inside the designer's 20 ms
