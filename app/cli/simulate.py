"""``trotter simulate``: run the planned trot in MuJoCo and print the physics check's metrics."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from pydantic import ValidationError

from app.cli.common import (
    Command,
    UserError,
    add_gait_arguments,
    add_quiet_argument,
    emit,
    feasible_plan_from_args,
    held_warnings,
    progress_bar,
    raise_if_interrupted,
    validation_message,
)
from app.physics.mujoco_log import LOGGER as MUJOCO_LOGGER
from app.physics.playback import INTERPOLATIONS
from app.physics.settings import SimulationSettings

if TYPE_CHECKING:
    from app.physics.result import PhysicsResult

SETTINGS_FLAGS = {"cycles": "--cycles", "friction": "--friction"}
RECORD_FORMATS = (".csv", ".json")
BAR_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s simulated [{remaining} left]"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_gait_arguments(parser)
    defaults = SimulationSettings()
    group = parser.add_argument_group("physics check")
    group.add_argument(
        "--cycles", type=int, default=defaults.cycles, help="gait cycles to run after settling"
    )
    group.add_argument(
        "--interpolation",
        choices=INTERPOLATIONS,
        default=defaults.interpolation,
        help="linear: the SSC-32 moves over T/N to each keyframe; step: jump at each keyframe",
    )
    group.add_argument(
        "--friction",
        type=float,
        default=defaults.friction,
        help="foot-ground friction coefficient",
    )
    parser.add_argument(
        "--format",
        choices=("json", "table"),
        default="table",
        help="table: the metrics beside the plan's values; json: the metrics and settings",
    )
    parser.add_argument(
        "--record",
        type=Path,
        metavar="FILE",
        help="also write the body and joint trajectories to FILE (.csv or .json)",
    )
    add_quiet_argument(parser)


def _settings_from_args(args: argparse.Namespace) -> SimulationSettings:
    try:
        return SimulationSettings(
            cycles=args.cycles, interpolation=args.interpolation, friction=args.friction
        )
    except ValidationError as exc:
        raise UserError(validation_message(exc, SETTINGS_FLAGS)) from None


def _deg(rad: float) -> str:
    return f"{math.degrees(rad):.2f}"


def metrics_table(result: PhysicsResult) -> str:
    """A short text table: metric, simulated value, planned value or limit, unit."""
    m = result.metrics
    ratio = "" if m.speed_ratio is None else f" ({100 * m.speed_ratio:.0f}%)"
    fell = f"yes, at {m.fell_at_s:.2f} s: {m.fall_reason}" if m.fell else "no"
    speed = f"{m.mean_forward_speed_mps:.4f}{ratio}"
    height = f"{m.start_body_height_m:.4f} / {m.min_body_height_m:.4f}"
    slip = f"{1e3 * m.foot_slip_mean_m:.1f} / {1e3 * m.foot_slip_max_m:.1f}"
    torque = f"{m.peak_torque_max_nm:.3f} ({m.peak_torque_joint})"
    rows = [
        ("mean forward speed", speed, f"{m.planned_speed_mps:.4f}", "m/s"),
        ("distance", f"{m.distance_m:.4f}", f"{m.planned_speed_mps * m.duration_s:.4f}", "m"),
        (
            "lateral speed",
            f"{m.lateral_speed_mps:.4f}",
            f"{m.planned_lateral_speed_mps:.4f}",
            "m/s",
        ),
        ("lateral drift from the planned path", f"{m.lateral_drift_m:.4f}", "0", "m"),
        ("yaw rate", _deg(m.yaw_rate_rad_s), _deg(m.planned_yaw_rate_rad_s), "°/s"),
        ("yaw change", _deg(m.yaw_change_rad), _deg(m.planned_yaw_rate_rad_s * m.duration_s), "°"),
        ("roll RMS / max", f"{_deg(m.roll_rms_rad)} / {_deg(m.roll_max_rad)}", "0", "°"),
        ("pitch RMS / max", f"{_deg(m.pitch_rms_rad)} / {_deg(m.pitch_max_rad)}", "0", "°"),
        ("body height start / min", height, f"{m.planned_body_height_m:.4f}", "m"),
        ("fell", fell, "no", ""),
        ("foot slip per step mean / max", slip, "0", "mm"),
        ("swing time with the foot down", f"{100 * m.swing_touch_share:.1f}", "0", "%"),
        ("steps (planned support phases)", str(m.steps), "", ""),
        ("peak joint torque", torque, f"stall {m.stall_torque_nm:.3f}", "N·m"),
        ("servo drive saturated", f"{100 * m.saturated_share:.1f}", "0", "% of samples"),
    ]
    header = ("metric", "simulated", "planned", "unit")
    widths = [max(len(row[k]) for row in (header, *rows)) for k in range(4)]
    lines = [
        "  ".join(cell.ljust(widths[k]) for k, cell in enumerate(row)).rstrip()
        for row in (header, *rows)
    ]
    title = (
        f"trotter simulate: {result.robot_name}, {result.settings.cycles} cycles of "
        f"{result.params.period_s:g} s, {result.settings.interpolation} interpolation"
    )
    return "\n".join([title, *lines]) + "\n"


def _write_record(result: PhysicsResult, path: Path) -> None:
    suffix = path.suffix.lower()
    if suffix not in RECORD_FORMATS:
        raise UserError(f"--record {path}: use a .csv or .json file name")
    text = result.to_csv() if suffix == ".csv" else json.dumps(result.to_dict(series=True)) + "\n"
    emit(text, path, "--record")


def run(args: argparse.Namespace) -> int:
    settings = _settings_from_args(args)
    if args.record is not None and args.record.suffix.lower() not in RECORD_FORMATS:
        raise UserError(f"--record {args.record}: use a .csv or .json file name")
    plan = feasible_plan_from_args(args)
    from app.model.errors import RobotModelError
    from app.physics.run import PhysicsUnstableError, simulate

    simulated_s = settings.settle_s + settings.cycles * plan.params.period_s
    # MuJoCo's warnings are held: printed after a good run, dropped when the run fails and
    # one error line says why.
    with (
        held_warnings(MUJOCO_LOGGER.name) as warnings,
        progress_bar(args, simulated_s, "s", BAR_FORMAT) as bar,
    ):

        def advance(done: float) -> None:  # done: the share of the run, 0..1
            raise_if_interrupted()  # a SIGTERM stops the run between samples
            bar.update(done * simulated_s - bar.n)

        try:
            result = simulate(plan, settings, progress=advance)
        except (RobotModelError, PhysicsUnstableError) as exc:
            raise UserError(str(exc)) from None
    for warning in warnings:
        print(f"trotter simulate: warning: {warning}", file=sys.stderr)
    if args.format == "json":
        emit(json.dumps(result.to_dict(), indent=1) + "\n", None)
    else:
        emit(metrics_table(result), None)
    if args.record is not None:
        _write_record(result, args.record)
        print(f"wrote {args.record}: {result.times_s.size} samples", file=sys.stderr)
    return 0


COMMANDS = (
    Command(
        "simulate",
        "run the planned trot in MuJoCo and report how it really walks",
        add_arguments,
        run,
    ),
)
