"""``trotter tune``: search the gait that walks as planned, robust to model error (Optuna).

The gait flags (or ``--preset``) give the start: the values of the parameters that are not
free, and the first trial. Without them it is the robot's default gait
(``app.planning.default_gait``), and the search bounds scale to it. See docs/tuning.md and
``app.tuning``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from app.cli.common import (
    Command,
    UserError,
    add_gait_arguments,
    add_quiet_argument,
    explicit_gait_flags,
    gait_params_from_args,
    interrupt_handled,
    interrupted_exit_code,
    interruption,
    progress_bar,
    raise_if_interrupted,
    robot_from_args,
)

if TYPE_CHECKING:
    from tqdm import tqdm

    from app.tuning.space import Bounds
    from app.tuning.study import TrialRecord
    from app.tuning.tuner import TuningRun, TuningStatus

DEFAULT_TRIALS = 200


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from app.tuning.space import default_free, short_name

    add_gait_arguments(parser)
    group = parser.add_argument_group("tuning")
    group.add_argument(
        "--target-speed",
        type=float,
        metavar="MPS",
        help="body speed to tune for (m/s; default: the start gait's stride / period: the "
        "robot's default gait's, the paper's 0.1 for the built-in robot); the stride is target "
        "speed × period",
    )
    group.add_argument(
        "--target-lateral-speed",
        type=float,
        metavar="MPS",
        help="sideways speed to tune for, > 0 to the left (m/s; default: the start gait's "
        "lateral stride / period, 0); the lateral stride is it × period",
    )
    group.add_argument(
        "--target-yaw-rate",
        type=float,
        metavar="RAD_S",
        help="turn rate to tune for, > 0 to the left (rad/s; default: the start gait's, 0)",
    )
    group.add_argument(
        "--trials", type=int, default=DEFAULT_TRIALS, help="trials this run evaluates"
    )
    group.add_argument(
        "--timeout", type=float, metavar="S", help="start no trial after S seconds (default: none)"
    )
    group.add_argument("--workers", type=int, help="evaluations in parallel (default: the cores)")
    group.add_argument(
        "--free",
        metavar="NAMES",
        help="comma-separated parameters to tune (default: "
        f"{','.join(short_name(name) for name in default_free())})",
    )
    group.add_argument(
        "--bounds",
        nargs="+",
        action="extend",
        metavar="NAME=LO:HI",
        help="search bounds of free parameters, SI units (e.g. swing_height=0.005:0.02), or "
        "the knee branch's choices (knee_sign=flipped|as_built|front_flipped|hind_flipped)",
    )
    group.add_argument(
        "--no-prune",
        action="store_true",
        help="run every world of every candidate (default: stop a candidate once its first "
        "worlds score worse than the best so far)",
    )
    group.add_argument(
        "--worlds", type=int, help="perturbed worlds each candidate runs in (default: 8)"
    )
    group.add_argument(
        "--cycles", type=int, help="gait cycles simulated in each world (default: 4)"
    )
    group.add_argument(
        "--quantile",
        type=float,
        help="score by this quantile of the worlds on their bad side (default: 1, the worst)",
    )
    group.add_argument(
        "--storage",
        metavar="URL",
        help="study storage, e.g. postgresql://user:pw@host/db (default: an SQLite file in the "
        "per-user data folder)",
    )
    group.add_argument(
        "--study", metavar="NAME", help="study name: join or resume it (default: from the setup)"
    )
    group.add_argument(
        "--seed", type=int, default=0, help="seed of the worlds and the sampler (default: 0)"
    )
    group.add_argument(
        "--output",
        type=Path,
        metavar="FILE",
        help="write the best gait here as a preset (default: a saved preset named after the study)",
    )
    add_quiet_argument(parser)


def _free(args: argparse.Namespace) -> tuple[str, ...] | None:
    if args.free is None:
        return None
    names = tuple(name.strip() for name in args.free.split(",") if name.strip())
    if not names:
        raise UserError("--free: give at least one parameter name")
    return names


def _bounds(args: argparse.Namespace) -> dict[str, Bounds] | None:
    from app.tuning.space import TuningError, parse_bounds

    if not args.bounds:
        return None
    found: dict[str, Bounds] = {}
    for text in args.bounds:
        try:
            name, span = parse_bounds(text)
        except TuningError as exc:
            raise UserError(f"--bounds {exc}") from None
        found[name] = span
    return found


def _checked_fields(args: argparse.Namespace) -> tuple[str, ...]:
    """The spec fields the user set explicitly: a study joined must agree on those."""
    fields = []
    if args.preset is not None or explicit_gait_flags(args):
        fields.append("start")
    if args.target_speed is not None:
        fields.append("target_speed_mps")
    if args.target_lateral_speed is not None:
        fields.append("target_lateral_speed_mps")
    if args.target_yaw_rate is not None:
        fields.append("target_yaw_rate_rad_s")
    if args.free is not None or args.bounds:
        fields.append("free")
    if args.cycles is not None:
        fields.append("simulation")
    if args.quantile is not None:
        fields.append("score")
    return tuple(fields)


def _check_numbers(args: argparse.Namespace) -> None:
    if args.trials < 1:
        raise UserError(f"--trials {args.trials}: at least 1")
    if args.timeout is not None and not (args.timeout > 0 and math.isfinite(args.timeout)):
        raise UserError(f"--timeout {args.timeout:g}: must be above 0")
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers {args.workers}: at least 1")
    if args.worlds is not None and not 1 <= args.worlds <= 64:
        raise UserError(f"--worlds {args.worlds}: must be 1-64")
    if args.cycles is not None and not 1 <= args.cycles <= 200:
        raise UserError(f"--cycles {args.cycles}: must be 1-200")
    if args.quantile is not None and not 0.5 <= args.quantile <= 1.0:
        raise UserError(f"--quantile {args.quantile:g}: must be 0.5-1")
    if args.output is not None and args.output.suffix.lower() != ".json":
        raise UserError(f"--output {args.output}: use a .json file name")


def _run(args: argparse.Namespace) -> TuningRun:
    from app.tuning.space import TuningError
    from app.tuning.spec import DEFAULT_CYCLES, DEFAULT_WORLDS, make_spec
    from app.tuning.tuner import TuningRun

    robot = robot_from_args(args)
    start = gait_params_from_args(args)
    try:
        spec = make_spec(
            robot,
            start,
            target_speed_mps=args.target_speed,
            target_lateral_speed_mps=args.target_lateral_speed,
            target_yaw_rate_rad_s=args.target_yaw_rate,
            free=_free(args),
            bounds=_bounds(args),
            worlds=args.worlds or DEFAULT_WORLDS,
            world_seed=args.seed,
            cycles=args.cycles or DEFAULT_CYCLES,
            quantile=1.0 if args.quantile is None else args.quantile,
        )
        run = TuningRun(
            spec,
            robot,
            storage=args.storage,
            study_name=args.study,
            check=_checked_fields(args),
            workers=args.workers,
            trials=args.trials,
            timeout_s=args.timeout,
            seed=args.seed,
            prune=not args.no_prune,
        )
    except TuningError as exc:
        raise UserError(str(exc)) from None
    if not run.created and args.worlds is not None and args.worlds != len(run.spec.worlds):
        raise UserError(
            f"--worlds {args.worlds}: study {run.study_name!r} has {len(run.spec.worlds)} worlds"
        )
    return run


def _progress(args: argparse.Namespace, run: TuningRun) -> TuningStatus:
    """Wait for the run with a progress bar (on a terminal, without --quiet)."""
    with progress_bar(args, run.trials, "trial") as bar:
        while not run.wait(0.25):
            raise_if_interrupted()
            _update(bar, run.status())
        status = run.status()
        _update(bar, status)
        return status


def _update(bar: tqdm, status: TuningStatus) -> None:
    bar.n = status.finished
    best = "—" if status.best is None else f"{status.best.score:.3g} (#{status.best.number})"
    bar.set_postfix_str(
        f"best {best}, cut short {status.pruned}, fell {status.fell}, infeasible "
        f"{status.infeasible}, failed {status.failed}",
        refresh=False,
    )
    bar.refresh()


def _write_best(args: argparse.Namespace, run: TuningRun, best: TrialRecord) -> str:
    from app.core.files import write_atomic
    from app.planning.presets import PresetError, preset_text, save_preset
    from app.tuning.preset import default_preset_name, preset_figures, preset_source

    assert best.params is not None
    figures = preset_figures(run.spec, best)
    source = preset_source(run.spec, run.study_name, run.storage_url, best, "trotter tune")
    name = default_preset_name(run.study_name)
    if args.output is None:
        robot = run.spec.robot
        try:
            return str(save_preset(name, best.params, robot, figures=figures, source=source))
        except (PresetError, OSError) as exc:
            raise UserError(f"cannot save the preset {name!r}: {exc}") from None
    try:
        text = preset_text(name, best.params, run.spec.robot, figures=figures, source=source)
        write_atomic(args.output, text)
    except OSError as exc:
        raise UserError(f"--output {args.output}: {exc.strerror or exc}") from None
    return str(args.output)


def _summary(run: TuningRun, status: TuningStatus, best: TrialRecord | None) -> str:
    from app.tuning.score import TARGETS
    from app.tuning.space import encode_value, short_name

    lines = [
        f"trotter tune: study {run.study_name!r} in {run.storage_url}",
        f"  this run: {status.finished} trials in {status.elapsed_s:.0f} s on {run.workers} "
        f"workers: {status.complete} complete, {status.pruned} cut short, {status.fell} fell, "
        f"{status.infeasible} infeasible, {status.failed} failed; the study has "
        f"{status.study_trials}",
    ]
    if status.error:
        lines.append(f"  stopped early: {status.error}")
    if best is None or best.params is None:
        lines.append("  no complete trial yet: nothing to write")
        return "\n".join(lines) + "\n"
    start = run.spec.start_values()
    tuned = best.params.model_dump()
    lines.append(f"  best: trial {best.number}, score {best.score:.4g} (lower is better)")
    for p in run.spec.free:
        now = best.values.get(p.name, encode_value(p.name, tuned.get(p.name)))
        lines.append(f"    {short_name(p.name):<14} {_shown(now)}  (start {_shown(start[p.name])})")
    stride = f"{tuned['stride_m']:.4g}"
    lines.append(f"    {'stride':<14} {stride}  (speed gain × target speed × period)")
    quantile = "worst world" if run.spec.score.quantile == 1.0 else f"q{run.spec.score.quantile:g}"
    lines.append(f"  figures ({quantile} of {len(run.spec.worlds)}), target:")
    for name, value in best.figures.items():
        target = TARGETS.get(name)
        goal = "" if target is None else f"  {target[0]} {target[1]:g}"
        lines.append(f"    {name:<15} {value:.4g}{goal}")
    verdict = "meets every target" if best.meets_targets else "misses a target"
    lines.append(f"  {verdict}")
    return "\n".join(lines) + "\n"


def _shown(value: float | str) -> str:
    return value if isinstance(value, str) else f"{value:.4g}"


def run(args: argparse.Namespace) -> int:
    _check_numbers(args)
    tuning = _run(args)
    raise_if_interrupted()
    interrupted: KeyboardInterrupt | None = None
    tuning.start()
    try:
        status = _progress(args, tuning)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (common.Terminated)
        interrupted = exc
        interrupt_handled()
        tuning.stop()
        tuning.wait()
        status = tuning.status()
    best = tuning.best()
    sys.stdout.write(_summary(tuning, status, best))
    if best is not None and best.params is not None:
        where = _write_best(args, tuning, best)
        print(f"wrote the best gait (trial {best.number}) as a preset: {where}", file=sys.stderr)
    if interrupted is not None:
        print(
            f"trotter tune: stopped by {interruption(interrupted)}; every finished trial is kept "
            f"in study {tuning.study_name!r} (run the same command to continue it)",
            file=sys.stderr,
        )
        return interrupted_exit_code(interrupted)
    return 0


COMMANDS = (
    Command(
        "tune",
        "search the gait that walks as planned in the physics check (Optuna)",
        add_arguments,
        run,
    ),
)
