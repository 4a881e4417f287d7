"""``trotter ports``, ``trotter upload`` and ``trotter export``: the servo commands."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.cli import common
from app.cli.arduino_export import add_arduino_export_arguments, run_arduino_export
from app.core import signals
from app.planning.gait import GaitPlan
from app.servo.backends import Backend, BackendError, SerialBackend, SimBackend, list_ports
from app.servo.calibration import (
    CalibrationError,
    PlanRefusedError,
    PulseFrames,
    ServoMap,
    load_servo_map,
    robot_servo_map,
    validate_plan,
)
from app.servo.controller import BACKEND_KINDS, DEFAULT_BAUD, I2C_KINDS
from app.servo.export import C_IDENTIFIER, c_header
from app.servo.pca9685 import DEFAULT_ADDRESS
from app.servo.pca9685_backend import (
    DEFAULT_BUS,
    Pca9685Backend,
    Pca9685Settings,
    address_refusal,
)
from app.servo.pca9685_counts import DEFAULT_FREQUENCY_HZ, prescale_for
from app.servo.protocols import Protocol, get_protocol
from app.servo.streamer import Streamer, StreamState, StreamStatus

EXIT_DEVICE_ERROR = 1
SIM_PROTOCOL = "ssc32"


# --- ports --------------------------------------------------------------------------------------


def add_ports_arguments(parser: argparse.ArgumentParser) -> None:
    del parser  # no options


def run_ports(args: argparse.Namespace) -> int:
    ports = list_ports()
    if not ports:
        print("no serial ports found", file=sys.stderr)
        return 0
    for port in ports:
        print(f"{port.device}\t{port.description}\t{port.hwid}")
    return 0


# --- shared: calibration and validation --------------------------------------------------------


def _add_calibration_argument(
    parser: argparse._ActionsContainer,
    picked_by: str,  # a parser or an argument group
) -> None:
    parser.add_argument(
        "--calibration",
        type=Path,
        help="servo map JSON (default: the robot folder's servo_map.json, "
        f"or servo_map_lx16a.json for {picked_by} lx16a)",
    )


def _servo_map(args: argparse.Namespace, protocol: str) -> ServoMap:
    try:
        if args.calibration is not None:
            return load_servo_map(args.calibration)
        return robot_servo_map(common.robot_dir_from_args(args), protocol)
    except CalibrationError as exc:
        raise common.UserError(f"--calibration: {exc}") from None


# How calibration's refusals begin; export sends nothing, so it says what it refuses instead.
_REFUSED_BEFORE_SENDING = "refused before sending: "


def _validated(
    args: argparse.Namespace, protocol: str, refused: str | None = None
) -> tuple[GaitPlan, PulseFrames]:
    """The plan and its pulses; ``refused`` replaces the "refused before sending" opening."""
    plan = common.feasible_plan_from_args(args)
    try:
        return plan, validate_plan(plan, _servo_map(args, protocol))
    except PlanRefusedError as exc:
        message = str(exc)
        if refused is not None and message.startswith(_REFUSED_BEFORE_SENDING):
            message = refused + message.removeprefix(_REFUSED_BEFORE_SENDING)
        raise common.UserError(message) from None


# --- upload -------------------------------------------------------------------------------------


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"{text} must be 0 or more")
    return value


def _i2c_address(text: str) -> int:
    try:
        address = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an address (e.g. 0x40)") from None
    refusal = address_refusal(address)
    if refusal:
        raise argparse.ArgumentTypeError(refusal)
    return address


def _pwm_frequency(text: str) -> float:
    try:
        frequency_hz = float(text)
        prescale_for(frequency_hz)
    except ValueError as exc:
        message = str(exc) if "Hz" in str(exc) else f"{text!r} is not a number"
        raise argparse.ArgumentTypeError(message) from None
    return frequency_hz


def _natural(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} must be 0 or more")
    return value


def add_pca9685_arguments(group: argparse._ActionsContainer) -> None:
    """The pca9685 backend's settings: ``--i2c-bus``, ``--i2c-address``, ``--pwm-frequency``
    and ``--pca9685-oe-gpio``."""
    group.add_argument(
        "--i2c-bus", type=_natural, default=DEFAULT_BUS, help="pca9685: I2C bus N (/dev/i2c-N)"
    )
    group.add_argument(
        "--i2c-address",
        type=_i2c_address,
        default=DEFAULT_ADDRESS,
        help="pca9685: the chip's 7-bit address (default 0x40)",
    )
    group.add_argument(
        "--pwm-frequency",
        type=_pwm_frequency,
        default=DEFAULT_FREQUENCY_HZ,
        help="pca9685: PWM frequency (Hz; default 50, 60 and others allowed)",
    )
    group.add_argument(
        "--pca9685-oe-gpio",
        type=_natural,
        help="pca9685: the GPIO line wired to OE (needs the gpiod library)",
    )


def pca9685_settings_from_args(args: argparse.Namespace) -> Pca9685Settings:
    return Pca9685Settings(args.i2c_bus, args.i2c_address, args.pwm_frequency, args.pca9685_oe_gpio)


def add_servo_output_arguments(parser: argparse.ArgumentParser) -> argparse._ArgumentGroup:
    """``--backend``, ``--port``, ``--baud`` and the pca9685 settings, in a group the caller
    may add to."""
    group = parser.add_argument_group("servo output")
    group.add_argument(
        "--backend",
        choices=BACKEND_KINDS,
        default="sim",
        help="sim: the built-in virtual controller; ssc32, maestro, lx16a: a serial "
        "controller; pca9685: a PCA9685 on I2C (Raspberry Pi)",
    )
    group.add_argument("--port", help="serial device, COM port or pyserial URL (socket://…)")
    group.add_argument("--baud", type=int, default=DEFAULT_BAUD, help="baud rate (bit/s)")
    add_pca9685_arguments(group)
    return group


def add_upload_arguments(parser: argparse.ArgumentParser) -> None:
    common.add_gait_arguments(parser)
    group = add_servo_output_arguments(parser)
    group.add_argument(
        "--cycles", type=int, default=1, help="gait cycles to play; 0 plays until Ctrl-C"
    )
    _add_calibration_argument(group, "--backend")
    group.add_argument(
        "--relax", action="store_true", help="relax the servos when stopped (Ctrl-C or SIGTERM)"
    )
    group.add_argument(
        "--realtime",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="run the stream thread under real-time scheduling (Linux; root, CAP_SYS_NICE or "
        "an rtprio limit; default: on, where permitted)",
    )
    group.add_argument(
        "--no-exclusive", action="store_true", help="do not lock the port against other programs"
    )
    group.add_argument(
        "--write-timeout",
        type=_positive_float,
        default=0.5,
        help="give up a write after this long (s): a stalled or unplugged device",
    )
    group.add_argument(
        "--wait-after-open",
        type=_positive_float,
        default=0.0,
        help="wait this long after opening (s), for boards that reset on DTR (try 2)",
    )
    common.add_quiet_argument(parser)


def _backend(args: argparse.Namespace, servo_map: ServoMap) -> Backend:
    if args.backend in I2C_KINDS:
        if args.port:
            raise common.UserError("--port: the pca9685 backend takes --i2c-bus, not a port")
        settings = pca9685_settings_from_args(args)
        try:
            return Pca9685Backend(
                settings.bus, settings.address, settings.frequency_hz, oe_gpio=settings.oe_gpio
            )
        except BackendError as exc:
            raise common.UserError(str(exc)) from None
    if args.backend == "sim":
        if args.port:
            raise common.UserError("--port: the sim backend takes no port")
        return SimBackend(servo_map, SIM_PROTOCOL)
    if not args.port:
        raise common.UserError(f"--port is required for --backend {args.backend}")
    if args.baud <= 0:
        raise common.UserError(f"--baud {args.baud}: must be positive")
    return SerialBackend(
        args.port,
        args.baud,
        exclusive=not args.no_exclusive,
        write_timeout_s=args.write_timeout or None,
        wait_after_open_s=args.wait_after_open,
    )


def _report(status: StreamStatus, backend: Backend) -> None:
    total = "until stopped" if status.frames_total is None else f"of {status.frames_total}"
    print(
        f"sent {status.frames_sent} frames {total} ({status.cycles_sent:.2f} cycles) "
        f"to {backend.description}: {status.state.value}"
    )
    if status.stats is not None:
        priority = "real-time" if status.realtime else "normal"
        print(f"timing ({priority} priority): {status.stats.summary()}")
    if status.stop_latency_s is not None:
        print(f"stopped {status.stop_latency_s * 1e3:.2f} ms after the stop request")
    if isinstance(backend, SimBackend):
        pose = backend.pose()
        print(
            f"virtual controller: decoded {pose.frames} frames, "
            f"{pose.bytes_received} bytes, {pose.decode_errors} decode errors"
        )


def run_upload(args: argparse.Namespace) -> int:
    if args.cycles < 0:
        raise common.UserError(f"--cycles {args.cycles}: must be 0 (until Ctrl-C) or more")
    _, frames = _validated(args, SIM_PROTOCOL if args.backend == "sim" else args.backend)
    backend = _backend(args, frames.servo_map)
    protocol: Protocol = (
        backend.protocol
        if isinstance(backend, Pca9685Backend | SimBackend)
        else get_protocol(args.backend)
    )
    try:
        backend.open()
    except BackendError as exc:
        flag = "--i2c-bus" if args.backend in I2C_KINDS else "--port"
        raise common.UserError(f"{flag} {exc}") from None
    streamer = Streamer(backend, protocol, realtime=args.realtime)
    total = None if args.cycles == 0 else frames.frames * args.cycles
    plural = "" if args.cycles == 1 else "s"
    cycles = "until Ctrl-C" if args.cycles == 0 else f"x {args.cycles} cycle{plural}"
    interrupted: KeyboardInterrupt | None = None
    # The bar (tqdm pulls in multiprocessing and numpy.ma, 0.2 s) is built before the first
    # frame: an import once the stream runs holds the GIL and stalls it.
    with (
        common.progress_bar(args, total, "frame") as bar,
        signals.on_sigterm(lambda: streamer.stop(relax=args.relax)),  # the emergency stop
    ):
        try:
            common.raise_if_interrupted()
            streamer.start(frames, None if args.cycles == 0 else args.cycles)
        except PlanRefusedError as exc:
            backend.close()
            raise common.UserError(str(exc)) from None
        except KeyboardInterrupt:
            backend.close()
            raise
        bar.write(  # above the bar, which stays at the bottom
            f"streaming {frames.frames} keyframes every {frames.interval_s * 1e3:.1f} ms "
            f"{cycles} to {backend.description} ({protocol.label}); Ctrl-C stops",
            file=sys.stderr,
        )
        try:
            while streamer.is_streaming:
                common.raise_if_interrupted()
                streamer.wait_ended(0.1)
                bar.update(streamer.frames_sent - bar.n)
            common.raise_if_interrupted()  # a SIGTERM that stopped the last frames
        except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: an emergency stop
            interrupted = exc
            common.interrupt_handled()
            streamer.stop(relax=args.relax)
    status = streamer.status()
    _report(status, backend)
    backend.close()
    if status.state is StreamState.ERROR:
        print(f"trotter upload: error: {status.error}", file=sys.stderr)
        return EXIT_DEVICE_ERROR
    if interrupted is not None:
        relaxed = ", servos relaxed" if status.relaxed else ""
        print(
            f"trotter upload: stopped by {common.interruption(interrupted)}{relaxed}",
            file=sys.stderr,
        )
        return common.interrupted_exit_code(interrupted)
    return 0


# --- export -------------------------------------------------------------------------------------


def add_export_arguments(parser: argparse.ArgumentParser) -> None:
    common.add_gait_arguments(parser)
    parser.add_argument(
        "--format",
        choices=("c-header", "arduino"),
        default="c-header",
        help="c-header: the pulse table and its interval for firmware; arduino: the "
        "Arduino + PCA9685 sketch with the plan baked in (docs/firmware.md)",
    )
    parser.add_argument(
        "--output",
        type=Path,
        help="write here instead of stdout (arduino: the folder that gets trotter_pca9685/)",
    )
    parser.add_argument(
        "--name", default="trotter_gait", help="prefix of the C symbols (a C identifier)"
    )
    parser.add_argument(
        "--protocol",
        choices=tuple(p for p in BACKEND_KINDS if p != "sim"),
        default="ssc32",
        help="picks the robot's default servo map when --calibration is not given",
    )
    _add_calibration_argument(parser, "--protocol")
    add_arduino_export_arguments(parser)


def run_export(args: argparse.Namespace) -> int:
    if args.format == "arduino":
        return run_arduino_export(args, *_validated(args, args.protocol, refused="not exported: "))
    if not C_IDENTIFIER.fullmatch(args.name):
        raise common.UserError(f"--name {args.name!r}: not a C identifier")
    plan, frames = _validated(args, args.protocol, refused="not exported: ")
    common.emit(c_header(frames, plan, args.name), args.output)
    if args.output is not None:
        print(f"wrote {args.output}: {frames.frames} keyframes", file=sys.stderr)
    return 0


COMMANDS = (
    common.Command("ports", "list the serial ports", add_ports_arguments, run_ports),
    common.Command(
        "upload",
        "stream a planned trot to the servos (sim or serial)",
        add_upload_arguments,
        run_upload,
    ),
    common.Command(
        "export",
        "write the keyframe table as a C header for firmware",
        add_export_arguments,
        run_export,
    ),
)
