"""``trotter export --format arduino``: the Arduino + PCA9685 sketch with the plan baked in.

The sketch folder ``<--output>/trotter_pca9685/`` gets the two files of the sketch, each
written atomically. A folder that holds anything else is refused rather than mixed into.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.cli import common
from app.core.files import write_atomic
from app.planning.gait import GaitPlan
from app.servo.arduino_export import (
    MAX_STAND_HOLD_MS,
    SKETCH_NAME,
    SketchOptions,
    arduino_sketch,
)
from app.servo.calibration import PlanRefusedError, PulseFrames

_REFUSED_BEFORE_SENDING = "refused before sending: "


def _hold_ms(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number of ms") from None
    if not 0 <= value <= MAX_STAND_HOLD_MS:
        raise argparse.ArgumentTypeError(f"{text} must be 0-{MAX_STAND_HOLD_MS} ms")
    return value


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text} must be positive")
    return value


def add_arduino_export_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("--format arduino")
    group.add_argument(
        "--pwm-frequency",
        type=_positive,
        default=SketchOptions.frequency_hz,
        help="PCA9685 PWM frequency (Hz, default 50)",
    )
    group.add_argument(
        "--oscillator",
        type=_positive,
        default=SketchOptions.oscillator_hz,
        help="the PCA9685's measured oscillator (Hz, default 25e6, the datasheet's)",
    )
    group.add_argument(
        "--play-on",
        choices=("power-up", "command"),
        default="power-up",
        help="power-up: play from power-up; command: wait for a 'P' byte or pin D3",
    )
    group.add_argument(
        "--stand-hold",
        type=_hold_ms,
        help="ms between the stand pose and relaxing on stop (default: half a keyframe)",
    )


def _sketch_dir(output: Path | None) -> Path:
    if output is None:
        raise common.UserError("--output DIR is required for --format arduino")
    folder = output / SKETCH_NAME
    if output.exists() and not output.is_dir():
        raise common.UserError(f"--output {output}: not a folder")
    return folder


def run_arduino_export(args: argparse.Namespace, plan: GaitPlan, frames: PulseFrames) -> int:
    folder = _sketch_dir(args.output)
    options = SketchOptions(
        frequency_hz=args.pwm_frequency,
        oscillator_hz=args.oscillator,
        play_on_power_up=args.play_on == "power-up",
        stand_hold_ms=args.stand_hold,
    )
    try:
        sketch = arduino_sketch(frames, plan, options)
    except PlanRefusedError as exc:
        message = str(exc)
        if message.startswith(_REFUSED_BEFORE_SENDING):
            message = "not exported: " + message.removeprefix(_REFUSED_BEFORE_SENDING)
        raise common.UserError(message) from None
    except ValueError as exc:
        raise common.UserError(f"not exported: {exc}") from None
    ours = {Path(name).name for name in sketch.files}
    if folder.is_dir():
        others = sorted(p.name for p in folder.iterdir() if p.name not in ours)
        if others:
            raise common.UserError(
                f"--output {args.output}: {folder} already holds {others[0]}, not a Trotter "
                "sketch: pick another folder"
            )
    try:
        for name, text in sketch.files.items():
            write_atomic(args.output / name, text)
    except OSError as exc:
        raise common.UserError(f"--output {args.output}: {exc.strerror or exc}") from None
    print(
        f"wrote {folder}: {frames.frames} keyframes every {sketch.interval_us / 1e3:g} ms, "
        f"PCA9685 at {sketch.timing.summary()}",
        file=sys.stderr,
    )
    return 0
