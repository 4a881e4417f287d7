"""The ``trotter`` command: serve (default), plan, and the other subcommands.

Every user mistake ends in one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from pydantic import ValidationError

from app.files import write_atomic
from app.gait import GaitParams, GaitPlan, plan
from app.robot import DEFAULT_ROBOT_DIR, Robot, RobotModelError, load_robot

USAGE_ERROR = 2

# CLI flag for each GaitParams field, so validation errors name the flag the user typed.
GAIT_FLAGS: dict[str, str] = {
    "stride_m": "--stride",
    "swing_height_m": "--swing-height",
    "period_s": "--period",
    "duty": "--duty",
    "body_height_m": "--body-height",
    "keyframes": "--keyframes",
}


class UserError(Exception):
    """A mistake in the user's input: reported in one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not usage + message
        self.exit(USAGE_ERROR, f"{self.prog}: error: {message}\n")


def add_gait_arguments(parser: argparse.ArgumentParser) -> None:
    """The gait flags shared by plan, upload, export and simulate (SI units)."""
    defaults = GaitParams()
    group = parser.add_argument_group("gait (SI units; defaults are the paper's experiment)")
    group.add_argument("--stride", type=float, default=defaults.stride_m, help="stride a (m)")
    group.add_argument(
        "--swing-height", type=float, default=defaults.swing_height_m, help="swing foot lift (m)"
    )
    group.add_argument("--period", type=float, default=defaults.period_s, help="cycle period T (s)")
    group.add_argument(
        "--duty", type=float, default=defaults.duty, help="duty factor β, support share in (0, 1)"
    )
    group.add_argument(
        "--body-height", type=float, default=defaults.body_height_m, help="body height (m)"
    )
    group.add_argument(
        "--keyframes", type=int, default=defaults.keyframes, help="keyframes per cycle (>= 2)"
    )
    group.add_argument(
        "--robot",
        type=Path,
        default=DEFAULT_ROBOT_DIR,
        help="robot folder with robot.json and its URDF (default: the built-in robot)",
    )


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
    try:
        return GaitParams(
            stride_m=args.stride,
            swing_height_m=args.swing_height,
            period_s=args.period,
            duty=args.duty,
            body_height_m=args.body_height,
            keyframes=args.keyframes,
        )
    except ValidationError as exc:
        raise UserError(validation_message(exc, GAIT_FLAGS)) from None


def robot_from_args(args: argparse.Namespace) -> Robot:
    try:
        return load_robot(args.robot)
    except RobotModelError as exc:
        raise UserError(str(exc)) from None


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


def emit(text: str, output: Path | None) -> None:
    """Print to stdout, or write ``output`` atomically so a failure leaves the old file intact."""
    if output is None:
        sys.stdout.write(text)
        return
    try:
        write_atomic(output, text)
    except OSError as exc:
        raise UserError(f"--output {output}: {exc.strerror or exc}") from None


# --- plan ---------------------------------------------------------------------------------


def _add_plan(parser: argparse.ArgumentParser) -> None:
    add_gait_arguments(parser)
    parser.add_argument("--format", choices=("json", "csv"), default="json")
    parser.add_argument("--output", type=Path, help="write here instead of stdout")
    parser.add_argument(
        "--allow-infeasible",
        action="store_true",
        help="write an infeasible plan (with its problems) instead of refusing",
    )


def _run_plan(args: argparse.Namespace) -> int:
    result = feasible_plan_from_args(args)
    if args.format == "json":
        text = json.dumps(result.to_dict(), indent=1) + "\n"
    else:
        text = result.to_csv()
    emit(text, args.output)
    if args.output is not None:
        print(f"wrote {args.output}: {result.summary()}", file=sys.stderr)
    return 0


# --- serve --------------------------------------------------------------------------------


def _add_serve(parser: argparse.ArgumentParser) -> None:
    add_gait_arguments(parser)
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        help="address both servers bind (default 127.0.0.1: this machine only)",
    )
    parser.add_argument("--port", type=int, default=8080, help="designer port (default 8080)")
    parser.add_argument("--api-port", type=int, default=8000, help="REST API port (default 8000)")
    parser.add_argument(
        "--token", help="bearer token for changes through the API (default: generated off loopback)"
    )
    parser.add_argument(
        "--allow-remote-hardware",
        action="store_true",
        help="let browsers on other machines connect a real serial servo controller",
    )
    parser.add_argument(
        "--realtime",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="run the playback, websocket and servo stream threads under real-time scheduling "
        "(Linux; root, CAP_SYS_NICE or an rtprio limit; default: on, where permitted)",
    )


def _check_port(flag: str, port: int) -> None:
    if not 0 < port < 65536:
        raise UserError(f"{flag} {port}: must be 1-65535")


def _run_serve(args: argparse.Namespace) -> int:
    from app.api import ApiSettings, create_app
    from app.api.deps import is_loopback
    from app.api.server import ApiServer
    from app.session import Session
    from app.ui.designer import Designer

    _check_port("--port", args.port)
    _check_port("--api-port", args.api_port)
    if args.port == args.api_port:
        raise UserError("--port and --api-port must differ")
    session = Session(robot_from_args(args), gait_params_from_args(args), realtime=args.realtime)
    settings = ApiSettings.for_host(
        args.host,
        token=args.token,
        port=args.api_port,
        designer_port=args.port,
        allow_remote_hardware=args.allow_remote_hardware,
    )
    try:
        designer = Designer(
            session, host=args.host, port=args.port, settings=settings, realtime=args.realtime
        )
    except OSError as exc:
        raise UserError(
            f"cannot listen on {args.host}:{args.port}: {exc.strerror or exc}"
        ) from None
    api = ApiServer(create_app(session, settings), args.host, args.api_port)
    try:
        api.start()
    except OSError as exc:
        designer.stop()
        raise UserError(str(exc)) from None
    print(f"Trotter designer: open {designer.url} in a browser (Ctrl-C to quit)", flush=True)
    print(f"Trotter API:      {api.url}/docs  (landing page {api.url}/)", flush=True)
    if not is_loopback(args.host):
        print(f"  listening beyond this machine; API token: {settings.token}", flush=True)
    print(f"  {session.plan.summary()}", flush=True)
    print(f"  timing: {designer.realtime_summary()}", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        print("stopping", flush=True)
    finally:
        api.stop()
        designer.stop()
    return 0


Command = tuple[str, str, Callable[[argparse.ArgumentParser], None], Callable[..., int]]


def _lazy_command(name: str, help_text: str, module: str, add: str, run: str) -> Command:
    """A command implemented in ``module``, imported when used: those modules import this one,
    and ``simulate`` should not load MuJoCo for the other commands."""

    def add_arguments(parser: argparse.ArgumentParser) -> None:
        target = getattr(importlib.import_module(module), add)
        (target[name] if isinstance(target, dict) else target)(parser)

    def run_command(args: argparse.Namespace) -> int:
        target = getattr(importlib.import_module(module), run)
        return (target[name] if isinstance(target, dict) else target)(args)

    return (name, help_text, add_arguments, run_command)


def _servo_command(name: str, help_text: str) -> Command:
    return _lazy_command(name, help_text, "app.servo.commands", "ARGUMENTS", "RUNNERS")


COMMANDS: list[Command] = [
    ("serve", "open the gait designer (the default)", _add_serve, _run_serve),
    ("plan", "plan a trot and print it as JSON or CSV", _add_plan, _run_plan),
    _lazy_command(
        "simulate",
        "run the planned trot in MuJoCo and report how it really walks",
        "app.simulate_command",
        "add_arguments",
        "run",
    ),
    _servo_command("ports", "list the serial ports"),
    _servo_command("upload", "stream a planned trot to the servos (sim or serial)"),
    _servo_command("export", "write the keyframe table as a C header for firmware"),
]


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="trotter", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    for name, help_text, add_arguments, run in COMMANDS:
        command = sub.add_parser(name, help=help_text, description=help_text)
        add_arguments(command)
        command.set_defaults(run=run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    names = {name for name, *_ in COMMANDS}
    if not argv or (argv[0] not in names and argv[0] not in ("-h", "--help")):
        argv.insert(0, "serve")
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except UserError as exc:
        print(f"trotter {args.command}: error: {exc}", file=sys.stderr)
        return USAGE_ERROR
    except KeyboardInterrupt:
        print(f"trotter {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`trotter plan | head`): not an error of ours
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
