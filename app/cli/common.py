"""What every ``trotter`` subcommand shares: the gait flags, ``UserError``, help that shows
each default, progress bars on a terminal, SIGTERM and Ctrl-C (docs/signals.md), and atomic
output.

Every user mistake ends in one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from pydantic import ValidationError

from app.core import errors, signals
from app.core.files import write_atomic
from app.model.errors import RobotModelError
from app.model.geometry import Robot
from app.model.robot import DEFAULT_ROBOT_DIR, load_robot
from app.model.robot_library import RobotLibraryError, resolve_robot
from app.planning.default_gait import DefaultGaitError, robot_default_gait
from app.planning.gait import GaitParams, GaitPlan, plan
from app.planning.gait_library import GAITS
from app.planning.presets import PresetError, load_preset_from

if TYPE_CHECKING:
    from tqdm import tqdm

USAGE_ERROR = 2

# CLI flag for each GaitParams field, so validation errors name the flag the user typed.
GAIT_FLAGS: dict[str, str] = {
    "stride_m": "--stride",
    "lateral_stride_m": "--lateral-stride",
    "yaw_rate_rad_s": "--yaw-rate",
    "gait": "--gait",
    "swing_height_m": "--swing-height",
    "period_s": "--period",
    "duty": "--duty",
    "body_height_m": "--body-height",
    "keyframes": "--keyframes",
    "knee_sign": "--knee-sign",
    "sway": "--sway",
    "sway_zmp": "--sway-zmp",
}


class UserError(errors.UserError):
    """A mistake in the user's input, phrased for the terminal (naming the flag): ``main``
    reports it in one line, exit code 2. Library errors are turned into it where the command
    knows which flag they came from."""


@dataclass(frozen=True)
class Command:
    """One subcommand: its name, one-line help, how it adds its flags and how it runs."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised at a command's checkpoint (``raise_if_interrupted``), never into library
    code, so a command shuts down as cleanly as on Ctrl-C."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


_swallowable: list[KeyboardInterrupt] = []  # Ctrl-Cs raised and not yet handled
_sigterm_handled = False  # the command has handled the SIGTERM that came


@contextlib.contextmanager
def handle_signals() -> Iterator[None]:
    """While inside, SIGTERM is an event (``app.core.signals``) that ``raise_if_interrupted`` turns
    into ``Terminated``, and every Ctrl-C (a KeyboardInterrupt raised where the main thread is)
    is remembered for ``raise_if_interrupted``."""
    global _sigterm_handled

    def raise_interrupt(signum: int, frame: object) -> None:
        _swallowable.append(KeyboardInterrupt())
        raise _swallowable[-1]

    watching = signals.watch()
    signals.started()
    if not watching and threading.current_thread() is not threading.main_thread():
        yield  # not the main thread: leave signals alone
        return
    previous_int = signal.getsignal(signal.SIGINT)
    if previous_int is signal.default_int_handler:  # not when ignored (a background job)
        signal.signal(signal.SIGINT, raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous_int)
        _swallowable.clear()
        _sigterm_handled = False
        if watching:
            signals.unwatch()


def raise_if_interrupted() -> None:
    """The checkpoint: raise ``Terminated`` once SIGTERM has come, or again a Ctrl-C that a
    library swallowed (trimesh's optional imports catch BaseException, a Ctrl-C landing in them
    would be lost and the command run on).

    Call it where the command would handle the interrupt: reaching it with one pending means
    nobody did."""
    signum = signals.received()
    if signum is not None and not _sigterm_handled:
        raise Terminated(signum)
    if _swallowable:
        raise _swallowable[-1]


def interrupt_handled() -> None:
    """The command has handled the interrupt it caught: ``raise_if_interrupted`` forgets it."""
    global _sigterm_handled
    _swallowable.clear()
    _sigterm_handled = signals.received() is not None


def wait_for_sigterm() -> None:
    """Block until SIGTERM, then raise ``Terminated``; a Ctrl-C raises KeyboardInterrupt."""
    while not signals.wait(1.0):
        raise_if_interrupted()
    raise_if_interrupted()


def interruption(exc: KeyboardInterrupt) -> str:
    """How the user stopped a command: ``Ctrl-C`` or ``SIGTERM``."""
    return exc.args[0] if isinstance(exc, Terminated) else "Ctrl-C"


def interrupted_exit_code(exc: KeyboardInterrupt) -> int:
    """The shell's convention, 128 + the signal: 130 for Ctrl-C, 143 for SIGTERM."""
    return 128 + (exc.signum if isinstance(exc, Terminated) else signal.SIGINT)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows every flag's default, unless its help already says it or there is none."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "default:" in text or action.default is None or action.default is False:
            return text
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:  # one line, not usage + message
        self.exit(USAGE_ERROR, f"{self.prog}: error: {message}\n")


def add_quiet_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-q", "--quiet", action="store_true", help="no progress bar (none when not a terminal)"
    )


@contextlib.contextmanager
def progress_bar(
    args: argparse.Namespace, total: float | None, unit: str, bar_format: str | None = None
) -> Iterator[tqdm]:
    """A tqdm bar on stderr when stderr is a terminal and ``--quiet`` is not given.

    Otherwise a disabled bar: its ``update`` does nothing, so callers need not check.
    """
    from tqdm import tqdm

    shown = not getattr(args, "quiet", False) and sys.stderr.isatty()
    try:
        size = os.get_terminal_size(sys.stderr.fileno())
    except OSError:
        size = os.terminal_size((0, 0))
    # tqdm draws nothing on a terminal that reports no size (a bare pseudo-terminal).
    sized = size.columns > 0 and size.lines > 0
    width: dict[str, Any] = {"dynamic_ncols": True} if sized else {"ncols": 80, "nrows": 24}
    bar = tqdm(
        total=total,
        unit=unit,
        file=sys.stderr,
        disable=not shown,
        leave=False,
        bar_format=bar_format,
        desc=f"trotter {args.command}",
        **width,
    )
    try:
        yield bar
    finally:
        bar.close()


def add_robot_argument(parser: argparse._ActionsContainer) -> None:  # a parser or a group
    parser.add_argument(
        "--robot",
        default=DEFAULT_ROBOT_DIR.name,
        metavar="NAME|PATH",
        help="a robot of the library (`trotter robot list`) or a robot folder "
        f"(default: the built-in {DEFAULT_ROBOT_DIR.name})",
    )


def add_gait_arguments(parser: argparse.ArgumentParser) -> None:
    """The gait flags shared by serve, plan, upload, export, simulate and tune (SI units).

    ``--preset`` (or else the robot's default gait) gives the start values and a flag given
    explicitly overrides it, so the flags default to None here and ``gait_params_from_args``
    fills in the rest. The defaults shown are the built-in robot's: the paper's experiment.
    """
    defaults = GaitParams()
    group = parser.add_argument_group(
        "gait (SI units; defaults are the --robot's default gait (`trotter robot show`; the "
        "built-in robot's, shown here, is the paper's experiment), or the --preset's; a "
        "negative stride walks backward)"
    )
    group.add_argument(
        "--preset",
        metavar="FILE",
        help="start from this preset file (or saved preset name); flags given override it",
    )
    group.add_argument("--stride", type=float, help=f"stride a (m; default: {defaults.stride_m:g})")
    group.add_argument(
        "--lateral-stride",
        type=float,
        help="sideways body travel per cycle (m; positive to the left; default: "
        f"{defaults.lateral_stride_m:g})",
    )
    group.add_argument(
        "--yaw-rate",
        type=float,
        help=f"turn rate (rad/s; positive turns left; default: {defaults.yaw_rate_rad_s:g})",
    )
    group.add_argument(
        "--gait",
        choices=tuple(GAITS),
        help="phase pattern from the gait library (walk: a crawl, duty >= 0.75; default: "
        f"{defaults.gait})",
    )
    group.add_argument(
        "--swing-height",
        type=float,
        help=f"swing foot lift (m; default: {defaults.swing_height_m:g})",
    )
    group.add_argument(
        "--period", type=float, help=f"cycle period T (s; default: {defaults.period_s:g})"
    )
    group.add_argument(
        "--duty",
        type=float,
        default=None,
        help="duty factor β, support share in (0, 1) (default: the gait's, "
        + ", ".join(f"{name} {pattern.default_duty:g}" for name, pattern in GAITS.items())
        + ")",
    )
    group.add_argument(
        "--body-height",
        type=float,
        help=f"body height (m; default: {defaults.body_height_m:g})",
    )
    group.add_argument(
        "--keyframes",
        type=int,
        help=f"keyframes per cycle (>= 2; default: {defaults.keyframes})",
    )
    group.add_argument(
        "--knee-sign",
        type=knee_signs_from_text,
        metavar="S[,S,S,S]",
        help="knee branch, one sign for every leg or one per leg (LF,RF,RH,LH): 1 bends the "
        "knee as the robot is built (the paper's robot: back), -1 flips it (forward); default: "
        + ",".join(str(sign) for sign in defaults.knee_sign),
    )
    group.add_argument(
        "--sway",
        type=float,
        help="body sway, 0-1: share of the sideways (and fore-aft) body offset that keeps the "
        "balance point on the support diagonal; 0 is the paper's constant-velocity body "
        f"(default: {defaults.sway:g})",
    )
    group.add_argument(
        "--sway-zmp",
        type=float,
        help="with --sway: 0 keeps the centre of mass itself on the diagonal, 1 the "
        f"zero-moment point of the cart-table model (default: {defaults.sway_zmp:g})",
    )
    add_robot_argument(group)


def knee_signs_from_text(text: str) -> tuple[int, int, int, int]:
    """``"-1"`` for every leg, or ``"1,1,-1,-1"`` per leg (LF, RF, RH, LH); each must be ±1."""
    try:
        signs = [int(part.strip()) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not 1, -1 or four of them") from None
    if len(signs) == 1:
        signs *= 4
    if len(signs) != 4:
        raise argparse.ArgumentTypeError(f"give one sign or four (LF,RF,RH,LH), not {len(signs)}")
    if any(sign not in (-1, 1) for sign in signs):
        raise argparse.ArgumentTypeError(f"each knee sign must be 1 or -1, not {text!r}")
    return signs[0], signs[1], signs[2], signs[3]


def explicit_gait_flags(args: argparse.Namespace) -> dict[str, Any]:
    """The GaitParams fields the user set with a flag: {field: value}."""
    found = {}
    for field, flag in GAIT_FLAGS.items():
        value = getattr(args, flag.removeprefix("--").replace("-", "_"), None)
        if value is not None:
            found[field] = value
    return found


def validation_message(exc: ValidationError, flags: dict[str, str] | None = None) -> str:
    """The first error of a pydantic validation, in one line, naming the flag or field."""
    flags = flags or {}
    first = exc.errors()[0]
    field = ".".join(str(part) for part in first["loc"]) or "value"
    name = flags.get(field, field)
    message = first["msg"]
    more = len(exc.errors()) - 1
    return f"{name}: {message}" + (f" (and {more} more)" if more else "")


def gait_params_from_args(args: argparse.Namespace) -> GaitParams:
    """The preset's parameters (or the robot's default gait) with the flags given on top."""
    robot = robot_from_args(args) if hasattr(args, "robot") else None
    if getattr(args, "preset", None) is not None:
        try:
            start = load_preset_from(args.preset, None if robot is None else robot.name)
        except PresetError as exc:
            raise UserError(f"--preset: {exc}") from None
    elif robot is None:
        start = GaitParams()
    else:
        try:
            start = robot_default_gait(robot)
        except DefaultGaitError as exc:
            if not explicit_gait_flags(args):
                raise UserError(
                    f"--robot {args.robot}: {exc}; give the gait flags (they start from the "
                    "paper's experiment)"
                ) from None
            start = GaitParams()  # a robot without a default: the flags start from the paper
    try:
        return start.updated(**explicit_gait_flags(args))
    except ValidationError as exc:
        raise UserError(validation_message(exc, GAIT_FLAGS)) from None


def robot_dir_from_args(args: argparse.Namespace) -> Path:
    """The robot folder ``--robot`` names (a library name or a folder path)."""
    try:
        return resolve_robot(str(args.robot))
    except RobotLibraryError as exc:
        raise UserError(f"--robot: {exc}") from None


def robot_from_args(args: argparse.Namespace) -> Robot:
    try:
        return load_robot(robot_dir_from_args(args))
    except RobotModelError as exc:
        raise UserError(f"--robot {args.robot}: {exc}") from None


def feasible_plan_from_args(args: argparse.Namespace) -> GaitPlan:
    """Plan from the gait flags; an infeasible plan is a user error naming its first problem."""
    result = plan(gait_params_from_args(args), robot_from_args(args))
    if not result.feasible and not getattr(args, "allow_infeasible", False):
        first = result.problems[0]
        more = len(result.problems) - 1
        raise UserError(
            f"infeasible gait: {first.message}" + (f" (and {more} more problems)" if more else "")
        )
    return result


class _HeldMessages(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


@contextlib.contextmanager
def held_warnings(logger_name: str) -> Iterator[list[str]]:
    """Hold what is logged to ``logger_name`` while inside, for the command to print or drop."""
    logger = logging.getLogger(logger_name)
    held = _HeldMessages()
    propagate = logger.propagate
    logger.addHandler(held)
    logger.propagate = False
    try:
        yield held.messages
    finally:
        logger.removeHandler(held)
        logger.propagate = propagate


def emit(text: str, output: Path | None, flag: str = "--output") -> None:
    """Print to stdout, or write ``output`` atomically so a failure leaves the old file intact."""
    if output is None:
        sys.stdout.write(text)
        return
    try:
        write_atomic(output, text)
    except OSError as exc:
        raise UserError(f"{flag} {output}: {exc.strerror or exc}") from None
