"""``trotter drive``: steer the robot live from the terminal keyboard
(``app.runtime.drive_session``).

The keys are read with prompt_toolkit (its VT100 parser turns arrow keys and control keys into
key presses; nothing here parses escape sequences). A terminal sends no key releases, so each
press steps the command and it holds until changed:

- W / S or Up / Down: forward speed up / down; A / D or Left / Right: left / right;
- Q / E: turn left / right; Space: stop (ramp down to a stand); G: next gait;
- Ctrl-C or Ctrl-D: stop at a stand, then exit. SIGTERM is an emergency stop (exit 143;
  docs/signals.md).

The program refreshes the drive's 0.5 s dead-man ten times a second while it runs, so a
program that hangs stands the robot.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING

from app.cli import common
from app.cli.servo import add_servo_output_arguments, pca9685_settings_from_args
from app.core import signals
from app.planning.drive_planner import (
    MAX_FORWARD_MPS,
    MAX_LATERAL_MPS,
    MAX_YAW_RATE_RAD_S,
    DriveCommand,
)

if TYPE_CHECKING:
    from prompt_toolkit.input import Input

TICK_S = 0.1
DRIVE_GAITS = ("trot", "walk", "pace", "bound")
HELP_LINE = (
    "W/S or Up/Down: forward, A/D or Left/Right: sideways, Q/E: turn, Space: stop, G: gait, "
    "Ctrl-C: stand and quit"
)


def add_drive_arguments(parser: argparse.ArgumentParser) -> None:
    common.add_gait_arguments(parser)
    group = add_servo_output_arguments(parser)
    group.add_argument("--calibration", help="servo map JSON (default: the robot folder's)")
    group.add_argument(
        "--realtime",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="run the stream thread under real-time scheduling where permitted",
    )
    keys = parser.add_argument_group("keys")
    keys.add_argument(
        "--speed-step", type=float, default=0.02, help="forward and sideways change per key (m/s)"
    )
    keys.add_argument("--yaw-step", type=float, default=0.1, help="turn change per key (rad/s)")


@dataclass
class Keyboard:
    """The command the keys have set so far."""

    speed_step_mps: float
    yaw_step_rad_s: float
    forward_mps: float = 0.0
    lateral_mps: float = 0.0
    yaw_rate_rad_s: float = 0.0
    gait: str = "trot"
    quit: bool = False

    def press(self, key: str) -> None:
        """One key press (prompt_toolkit's key name, or the character typed)."""
        v, w = self.speed_step_mps, self.yaw_step_rad_s
        steps = {
            "w": (v, 0, 0), "up": (v, 0, 0), "s": (-v, 0, 0), "down": (-v, 0, 0),
            "a": (0, v, 0), "left": (0, v, 0), "d": (0, -v, 0), "right": (0, -v, 0),
            "q": (0, 0, w), "e": (0, 0, -w),
        }  # fmt: skip
        key = key.lower()
        if key in steps:
            df, dl, dw = steps[key]
            self.forward_mps = _within(self.forward_mps + df, MAX_FORWARD_MPS)
            self.lateral_mps = _within(self.lateral_mps + dl, MAX_LATERAL_MPS)
            self.yaw_rate_rad_s = _within(self.yaw_rate_rad_s + dw, MAX_YAW_RATE_RAD_S)
        elif key == " ":
            self.forward_mps = self.lateral_mps = self.yaw_rate_rad_s = 0.0
        elif key == "g":
            self.gait = DRIVE_GAITS[(DRIVE_GAITS.index(self.gait) + 1) % len(DRIVE_GAITS)]
        elif key in ("c-c", "c-d"):
            self.quit = True

    def command(self) -> DriveCommand:
        return DriveCommand.model_validate(
            {
                "forward_mps": self.forward_mps,
                "lateral_mps": self.lateral_mps,
                "yaw_rate_rad_s": self.yaw_rate_rad_s,
                "gait": self.gait,
            }
        )


def _within(value: float, bound: float) -> float:
    return round(max(-bound, min(bound, value)), 6)


def _status_line(drive_status: object) -> str:
    from app.runtime.drive_session import DriveStatus

    assert isinstance(drive_status, DriveStatus)
    c, m = drive_status.command, drive_status.commanded
    state = "standing" if drive_status.standing else "walking"
    line = (
        f"command {c.forward_mps:+.2f} m/s fwd {c.lateral_mps:+.2f} m/s left "
        f"{c.yaw_rate_rad_s:+.2f} rad/s {c.gait} | {state} {m.forward_mps:+.2f} "
        f"{m.lateral_mps:+.2f} m/s {m.yaw_rate_rad_s:+.2f} rad/s {drive_status.gait}"
    )
    if drive_status.pending_gait:
        line += f" (to {drive_status.pending_gait} at the stand)"
    if drive_status.clipped:
        line += f" | clipped: {drive_status.clipped[:120]}"
    return line


async def _drive_loop(drive: object, keyboard: Keyboard, terminal: Input) -> str:
    """Read keys and follow the drive until the user quits or the stream ends; why it ended.
    A SIGTERM raises ``common.Terminated`` at the next tick."""
    from prompt_toolkit.keys import Keys

    from app.runtime.drive_session import DriveSession

    assert isinstance(drive, DriveSession)
    changed = asyncio.Event()

    def keys_ready() -> None:
        for press in terminal.read_keys():
            keyboard.press(press.key.value if isinstance(press.key, Keys) else press.key)
            changed.set()

    out = sys.stdout
    with terminal.raw_mode(), terminal.attach(keys_ready):
        out.write(HELP_LINE + "\r\n")
        while True:
            common.raise_if_interrupted()
            if changed.is_set():
                changed.clear()
                if keyboard.quit:
                    drive.stop()
                else:
                    drive.set_command(keyboard.command())
            drive.touch()
            status = drive.status()
            out.write("\r" + _status_line(status) + "\x1b[K")
            out.flush()
            if not status.active:
                out.write("\r\n")
                return "stood and stopped" if keyboard.quit else (status.error or "stream ended")
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(changed.wait(), TICK_S)


COMMAND_FIELDS = ("stride_m", "lateral_stride_m", "yaw_rate_rad_s")  # the keys' job here


def run_drive(args: argparse.Namespace) -> int:
    given = common.explicit_gait_flags(args)
    commanded = [common.GAIT_FLAGS[field] for field in COMMAND_FIELDS if field in given]
    if commanded:
        raise common.UserError(
            f"{', '.join(commanded)}: the keys set the command in `trotter drive` "
            "(the gait flags set its period, duty, heights and keyframes)"
        )
    if not sys.stdin.isatty():
        raise common.UserError("drive reads the keyboard: run it in a terminal")
    if args.speed_step <= 0 or args.yaw_step <= 0:
        raise common.UserError("--speed-step and --yaw-step must be positive")
    robot = common.robot_from_args(args)
    params = common.gait_params_from_args(args)

    from app.runtime.drive_session import DriveSession
    from app.servo.backends import BackendError
    from app.servo.calibration import CalibrationError, PlanRefusedError, load_servo_map
    from app.servo.controller import ServoController
    from app.servo.streamer import StreamError

    robot_dir = common.robot_dir_from_args(args)
    try:
        servo_map = load_servo_map(args.calibration) if args.calibration else None
    except CalibrationError as exc:
        raise common.UserError(f"--calibration: {exc}") from None
    controller = ServoController(robot, robot_dir, servo_map, realtime=args.realtime)
    if args.backend == "sim" and args.port:
        raise common.UserError("--port: the sim backend takes no port")
    try:
        controller.connect(
            args.backend, args.port, args.baud, pca9685=pca9685_settings_from_args(args)
        )
    except (BackendError, StreamError, CalibrationError) as exc:
        raise common.UserError(str(exc).splitlines()[0]) from None
    drive = DriveSession(controller, lambda: (robot, params))
    keyboard = Keyboard(args.speed_step, args.yaw_step)
    if params.gait in DRIVE_GAITS:
        keyboard.gait = params.gait  # --gait picks the gait to start with
    # The keyboard (prompt_toolkit) and the event loop load before the first frame: an import
    # once the stream runs would hold the GIL and stall it.
    from prompt_toolkit.input import create_input
    from prompt_toolkit.keys import Keys  # noqa: F401  # for the loop, loaded now

    terminal = create_input()
    with signals.on_sigterm(controller.stop):  # SIGTERM: an emergency stop, at once
        try:
            common.raise_if_interrupted()
            drive.start()
        except (StreamError, PlanRefusedError) as exc:
            controller.disconnect()
            raise common.UserError(str(exc).splitlines()[0]) from None
        except KeyboardInterrupt:
            controller.disconnect()
            raise
        print(
            f"driving {robot.name} on {controller.connection().description}, keyframes every "
            f"{params.keyframe_interval_s * 1e3:.1f} ms",
            file=sys.stderr,
            flush=True,
        )
        try:
            ended = asyncio.run(_drive_loop(drive, keyboard, terminal))
            common.raise_if_interrupted()
        except KeyboardInterrupt:  # SIGTERM (or a Ctrl-C outside raw mode): an emergency stop
            controller.stop()
            controller.disconnect()
            raise
    final = controller.status().stream
    controller.disconnect()
    print(f"trotter drive: {ended} after {final.frames_sent} keyframes", file=sys.stderr)
    return 1 if final.error and not keyboard.quit else 0


COMMANDS = (
    common.Command(
        "drive",
        "steer the robot live from the keyboard (W/A/S/D or arrows, Q/E, Space)",
        add_drive_arguments,
        run_drive,
    ),
)
