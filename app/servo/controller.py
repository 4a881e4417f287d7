"""One object for the UI and the REST API: connect, calibrate, upload, stop.

``ServoController`` ties a backend (sim, serial, or a PCA9685 on I2C), a protocol and a servo
map to a ``Streamer``. Every method may be called from any thread. ``stop()`` takes no lock
that a slow call (opening a port that waits for a board reset) could hold, so it always acts
at once.
Errors a user can cause raise ``PlanRefusedError`` (plan or pose outside the calibration),
``BackendError`` (port cannot open), ``StreamError`` (not connected, busy) or
``CalibrationError``; each message is one line fit for the UI.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.model.geometry import Robot
from app.model.robot import DEFAULT_ROBOT_DIR, default_robot, load_robot
from app.planning.gait import GaitPlan
from app.servo.backends import Backend, BackendError, SerialBackend, SimBackend, SimPose
from app.servo.calibration import (
    CalibrationError,
    PulseFrames,
    ServoMap,
    load_servo_map,
    robot_servo_map,
    save_servo_map,
    servo_map_path,
    validate_plan,
    validate_pose,
)
from app.servo.pca9685_backend import BusFactory, Pca9685Backend, Pca9685Settings
from app.servo.poses import stand_pose, zero_pose
from app.servo.protocols import PROTOCOLS, Protocol, get_protocol
from app.servo.streamer import FrameSource, Streamer, StreamError, StreamStatus

SERIAL_KINDS: tuple[str, ...] = tuple(PROTOCOLS)
I2C_KINDS: tuple[str, ...] = (Pca9685Backend.kind,)
BACKEND_KINDS: tuple[str, ...] = ("sim", *SERIAL_KINDS, *I2C_KINDS)
DEFAULT_BAUD = 115200
# 200 keyframes a second is beyond any hobby servo (50-330 Hz refresh): a faster plan would only
# keep the stream thread writing without pause.
MIN_KEYFRAME_INTERVAL_S = 0.005
DEFAULT_POSE_MOVE_S = 0.5
POSE_INTERVAL_S = 1.0  # a one-frame table has no interval; its move time is given apart


def keyframe_rate_refusal(plan: GaitPlan) -> str | None:
    """Why ``plan`` streams keyframes too fast for any servo, or None when it does not."""
    if plan.keyframe_interval_s >= MIN_KEYFRAME_INTERVAL_S:
        return None
    return (
        f"refused before sending: keyframes {plan.keyframe_interval_s * 1e3:.3f} ms apart, "
        f"under the {MIN_KEYFRAME_INTERVAL_S * 1e3:.0f} ms minimum: use fewer keyframes or a "
        "longer period"
    )


@dataclass(frozen=True)
class ConnectionInfo:
    kind: str  # "sim", "ssc32", "maestro", "lx16a" or "pca9685"
    protocol: str
    port: str | None
    baud: int | None
    description: str
    connected: bool
    pca9685: Pca9685Settings | None = None  # the I2C settings of a pca9685 link
    step_us: float | None = None  # the pulse resolution of a pca9685 link (µs)

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "protocol": self.protocol,
            "port": self.port,
            "baud": self.baud,
            "description": self.description,
            "connected": self.connected,
            "pca9685": None if self.pca9685 is None else self.pca9685.to_dict(),
            "step_us": self.step_us,
        }


@dataclass(frozen=True)
class LinkChoice:
    """The link a front end offers first (``trotter serve --backend …``); nothing connects it
    until the user does."""

    kind: str = "sim"
    port: str | None = None
    baud: int = DEFAULT_BAUD
    pca9685: Pca9685Settings = field(default_factory=Pca9685Settings)


@dataclass(frozen=True)
class ControllerStatus:
    connection: ConnectionInfo
    stream: StreamStatus
    connect_error: str | None = None  # the last connect that failed, until one succeeds

    @property
    def error(self) -> str | None:
        """The last error: a failed connect, else how the stream ended."""
        return self.connect_error or self.stream.error

    def to_dict(self) -> dict:
        return {
            "connection": self.connection.to_dict(),
            "stream": self.stream.to_dict(),
            "connect_error": self.connect_error,
        }


class ServoController:
    """See the module docstring. Starts connected to nothing; ``connect("sim")`` needs no port."""

    def __init__(
        self,
        robot: Robot | None = None,
        robot_dir: Path | str | None = None,
        servo_map: ServoMap | None = None,
        sim_protocol: str = "ssc32",
        realtime: bool = False,
        i2c_bus_factory: BusFactory | None = None,
    ):
        """``i2c_bus_factory`` opens an I2C bus by number for the pca9685 backend (default
        ``smbus2.SMBus``; tests pass a PCA9685 emulator)."""
        self.i2c_bus_factory = i2c_bus_factory
        self.link_choice = LinkChoice()
        self.robot_dir = Path(robot_dir) if robot_dir is not None else DEFAULT_ROBOT_DIR
        if robot is None:
            robot = default_robot() if robot_dir is None else load_robot(self.robot_dir)
        self.robot = robot
        self.sim_protocol = get_protocol(sim_protocol).name
        self.realtime = realtime  # ask for real-time scheduling of the stream thread
        self._lock = threading.RLock()
        self._custom_map = servo_map
        self._kind = "sim"
        self._port: str | None = None
        self._baud: int | None = None
        self._pca9685: Pca9685Settings | None = None
        self._backend: Backend | None = None
        self._protocol: Protocol = get_protocol(self.sim_protocol)
        self._servo_map = servo_map or robot_servo_map(self.robot_dir, self._protocol.name)
        self._streamer: Streamer | None = None
        self._error: str | None = None  # the last failed connect, until one succeeds
        self._connecting: str | None = None  # the link being opened (a board may take seconds)

    # --- connection ---------------------------------------------------------------------------

    def connect(
        self,
        kind: str = "sim",
        port: str | None = None,
        baud: int = DEFAULT_BAUD,
        *,
        exclusive: bool = True,
        write_timeout_s: float | None = 0.5,
        wait_after_open_s: float = 0.0,
        pca9685: Pca9685Settings | None = None,
    ) -> ConnectionInfo:
        """Open ``kind`` ("sim", a serial protocol with ``port``, or "pca9685" with its I2C
        ``pca9685`` settings, default bus 1, 0x40, 50 Hz), then close the previous link. A
        failure (``BackendError``, or ``CalibrationError`` for the robot folder's map of that
        protocol) keeps the previous link and is recorded in ``status().error``; only a
        reopen of the same device, which must be closed first, loses it, and the error says so.
        """
        if kind not in BACKEND_KINDS:
            raise StreamError(f"unknown backend {kind!r} (choose from {', '.join(BACKEND_KINDS)})")
        with self._lock:
            self._refuse_if_streaming()
            settings_used = None
            try:
                protocol: Protocol
                backend: Backend
                if kind in I2C_KINDS:
                    settings_used = pca9685 or Pca9685Settings()
                    backend = Pca9685Backend(
                        settings_used.bus,
                        settings_used.address,
                        settings_used.frequency_hz,
                        oe_gpio=settings_used.oe_gpio,
                        bus_factory=self.i2c_bus_factory,
                    )
                    protocol = backend.protocol
                    servo_map = self._custom_map or robot_servo_map(self.robot_dir, protocol.name)
                    port, baud_used = None, None
                else:
                    protocol = get_protocol(self.sim_protocol if kind == "sim" else kind)
                    servo_map = self._custom_map or robot_servo_map(self.robot_dir, protocol.name)
                    if kind == "sim":
                        backend = SimBackend(servo_map, protocol)
                        port, baud_used = None, None
                    else:
                        if not port:
                            raise StreamError(f"backend {kind} needs a serial port")
                        backend = SerialBackend(
                            port,
                            baud,
                            exclusive=exclusive,
                            write_timeout_s=write_timeout_s,
                            wait_after_open_s=wait_after_open_s,
                        )
                        baud_used = baud
            except (CalibrationError, BackendError) as exc:
                message = f"not connected to {kind}: {exc}; {self._link_left()}"
                raise self._failed(exc, message) from None
            same_device = self._is_open_on(port) or self._is_open_on_i2c(backend)
            if same_device:
                self._close_backend()  # a port opened exclusively cannot be opened twice
            self._connecting = backend.description
            try:
                backend.open()
            except BackendError as exc:
                left = (
                    "not connected: the previous link to this device was closed first"
                    if same_device
                    else self._link_left()
                )
                raise self._failed(exc, f"{exc}; {left}") from None
            finally:
                self._connecting = None
            self._close_backend()
            self._error = None
            self._kind, self._port, self._baud = kind, port, baud_used
            self._pca9685 = settings_used
            self._backend, self._protocol, self._servo_map = backend, protocol, servo_map
            self._streamer = Streamer(backend, protocol, self.realtime)
            return self.connection()

    def _link_left(self) -> str:
        backend = self._backend
        if backend is not None and backend.is_open:
            return f"still connected to {backend.description}"
        return "not connected"

    def _failed(self, exc: Exception, message: str) -> Exception:
        """Record a failed connect; the same kind of error, saying what is left connected."""
        self._error = message
        return type(exc)(message)

    def _is_open_on(self, port: str | None) -> bool:
        """Whether the open link is a serial port on the same device as ``port``."""
        backend = self._backend
        if port is None or not isinstance(backend, SerialBackend) or not backend.is_open:
            return False
        if "://" in port or "://" in backend.port:
            return port == backend.port
        return os.path.realpath(port) == os.path.realpath(backend.port)

    def _is_open_on_i2c(self, new: Backend) -> bool:
        """Whether the open link is the same PCA9685 (bus and address) as ``new``."""
        old = self._backend
        return (
            isinstance(old, Pca9685Backend)
            and isinstance(new, Pca9685Backend)
            and old.is_open
            and (old.bus, old.address) == (new.bus, new.address)
        )

    def reconnect(self) -> ConnectionInfo:
        """Reopen the last device (after an unplug, say)."""
        with self._lock:
            self._refuse_if_streaming()
            if self._backend is None:
                raise StreamError("nothing to reconnect: connect first")
            try:
                self._backend.open()
            except BackendError as exc:
                raise self._failed(exc, f"{exc}; not connected") from None
            self._error = None
            self._streamer = Streamer(self._backend, self._protocol, self.realtime)
            return self.connection()

    def disconnect(self, relax: bool = False) -> None:
        """Stop any stream (relaxing if asked) and release the device."""
        self.stop(relax=relax)
        with self._lock:
            self._close_backend()

    def _close_backend(self) -> None:
        if self._backend is not None:
            self._backend.close()

    def _refuse_if_streaming(self) -> None:
        if self._streamer is not None and self._streamer.is_streaming:
            raise StreamError("streaming: stop first")

    @property
    def connecting(self) -> str | None:
        """What a connect under way is opening, or None."""
        return self._connecting

    @property
    def connected(self) -> bool:
        backend = self._backend
        return backend is not None and backend.is_open

    def connection(self) -> ConnectionInfo:
        backend = self._backend
        return ConnectionInfo(
            kind=self._kind,
            protocol=self._protocol.name,
            port=self._port,
            baud=self._baud,
            description=backend.description if backend else "not connected",
            connected=self.connected,
            pca9685=self._pca9685,
            step_us=self._protocol.resolution_us if self._pca9685 is not None else None,
        )

    @property
    def protocol(self) -> Protocol:
        """The protocol of the link (a PCA9685's carries its PWM frequency and step)."""
        return self._protocol

    # --- calibration --------------------------------------------------------------------------

    @property
    def servo_map(self) -> ServoMap:
        return self._servo_map

    def set_servo_map(self, servo_map: ServoMap) -> None:
        """Use ``servo_map`` from now on (for every backend). Refused while streaming."""
        with self._lock:
            self._refuse_if_streaming()
            self._custom_map = self._servo_map = servo_map
            if isinstance(self._backend, SimBackend):
                self._backend.set_servo_map(servo_map)

    def set_robot(self, robot: Robot, robot_dir: Path | str) -> None:
        """Drive ``robot`` from now on, with its own calibration for the link's protocol (the
        user's saved map, else the folder's). Refused while streaming; the link stays open.
        A bad map raises ``CalibrationError`` and changes nothing."""
        with self._lock:
            self._refuse_if_streaming()
            servo_map = robot_servo_map(robot_dir, self._protocol.name)
            self.robot, self.robot_dir = robot, Path(robot_dir)
            self._custom_map, self._servo_map = None, servo_map
            if isinstance(self._backend, SimBackend):
                self._backend.set_servo_map(servo_map)

    def load_servo_map(self, path: Path | str) -> ServoMap:
        servo_map = load_servo_map(path)
        self.set_servo_map(servo_map)
        return servo_map

    def servo_map_path(self) -> Path:
        """Where ``save_servo_map()`` writes by default: the robot's map file in the user's data
        (``app.servo.calibration.servo_map_path``; never the installed package)."""
        return servo_map_path(self.robot_dir, self._protocol.name)

    def save_servo_map(self, path: Path | str | None = None) -> Path:
        target = Path(path) if path is not None else self.servo_map_path()
        save_servo_map(self._servo_map, target)
        return target

    # --- motion -------------------------------------------------------------------------------

    def _require_streamer(self) -> Streamer:
        streamer = self._streamer
        if streamer is None or not self.connected:
            raise StreamError("not connected")
        return streamer

    def validate(self, plan: GaitPlan) -> PulseFrames:
        """The plan's pulses, or ``PlanRefusedError`` naming the joint and frame (sends nothing)."""
        return validate_plan(plan, self._servo_map)

    def upload(self, plan: GaitPlan, cycles: int | None = 1) -> StreamStatus:
        """Validate the whole plan, then stream it ``cycles`` times (None: until stopped)."""
        refusal = keyframe_rate_refusal(plan)
        if refusal:
            raise StreamError(refusal)
        with self._lock:
            streamer = self._require_streamer()
            frames = self.validate(plan)
            streamer.start(frames, cycles)
            self._error = None
            return streamer.status()

    def start_live(self, source: FrameSource, interval_s: float) -> StreamStatus:
        """Stream the frames ``source`` makes, one every ``interval_s`` (a drive): each is a
        validated ``PulseFrames`` of this controller's servo map (see ``Streamer.start_source``).
        The same stop, the same timing, the same refusals as an upload."""
        if interval_s < MIN_KEYFRAME_INTERVAL_S:
            raise StreamError(
                f"refused before sending: keyframes {interval_s * 1e3:.3f} ms apart, under the "
                f"{MIN_KEYFRAME_INTERVAL_S * 1e3:.0f} ms minimum: use fewer keyframes or a "
                "longer period"
            )
        with self._lock:
            streamer = self._require_streamer()
            streamer.start_source(source, interval_s, self._servo_map.channels)
            self._error = None
            return streamer.status()

    @property
    def live_source(self) -> FrameSource | None:
        """The source of the live stream running now (``start_live``), else None."""
        streamer = self._streamer
        return None if streamer is None else streamer.source

    def stop(self, relax: bool = False) -> StreamStatus:
        """Emergency stop: ends streaming within one keyframe interval; relax if asked."""
        streamer = self._streamer
        if streamer is None:
            return Streamer.idle_status()
        return streamer.stop(relax=relax)

    def wait(self, timeout_s: float | None = None) -> StreamStatus:
        """Block until the current stream ends (or ``timeout_s`` passes)."""
        streamer = self._streamer
        return streamer.wait(timeout_s) if streamer is not None else Streamer.idle_status()

    def send_pose(
        self, angles_rad: np.ndarray, move_time_s: float = DEFAULT_POSE_MOVE_S
    ) -> np.ndarray:
        """Move to one pose (4, 3) rad, validated; returns its (12,) pulses (µs)."""
        with self._lock:
            streamer = self._require_streamer()
            pulses = validate_pose(angles_rad, self._servo_map)
            pose = PulseFrames(pulses[None, :], POSE_INTERVAL_S, self._servo_map)
            streamer.send_pose(pose, move_time_s)
            return pose.pulses_us[0]

    def stand(self, body_height_m: float | None = None, move_time_s: float = 1.0) -> np.ndarray:
        """Send the stand pose (feet below the hips at the body height)."""
        return self.send_pose(stand_pose(self.robot, body_height_m), move_time_s)

    def neutral(self, move_time_s: float = 1.0) -> np.ndarray:
        """Send every joint to 0 rad (the neutral pulses): the first calibration check."""
        return self.send_pose(zero_pose(), move_time_s)

    def nudge(
        self,
        joint: str,
        *,
        neutral_us: float | None = None,
        direction: int | None = None,
        pose: np.ndarray | None = None,
        move_time_s: float = 0.2,
    ) -> ServoMap:
        """Calibration: change one joint's neutral pulse and/or direction, then resend ``pose``
        (default: the neutral pose) so the servo moves live. Returns the new map (unsaved)."""
        changes: dict[str, float | int] = {}
        if neutral_us is not None:
            changes["neutral_us"] = neutral_us
        if direction is not None:
            changes["direction"] = direction
        new_map = self._servo_map.with_joint(joint, **changes)
        with self._lock:
            self.set_servo_map(new_map)
            if self.connected:
                self.send_pose(zero_pose() if pose is None else pose, move_time_s)
        return new_map

    def relax(self) -> None:
        """Stop driving every servo of the map now (while idle; use ``stop(relax=True)``)."""
        with self._lock:
            self._require_streamer().relax(self._servo_map.channels)

    # --- status -------------------------------------------------------------------------------

    def status(self) -> ControllerStatus:
        streamer = self._streamer
        stream = streamer.status() if streamer is not None else Streamer.idle_status()
        return ControllerStatus(self.connection(), stream, self._error)

    def sim_pose(self) -> SimPose | None:
        """The virtual controller's pose (None unless connected to ``sim``)."""
        backend = self._backend
        return backend.pose() if isinstance(backend, SimBackend) else None
