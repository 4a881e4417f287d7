"""Where the bytes go: a serial port (pyserial) or the in-process virtual controller.

A backend only moves bytes; framing lives in ``app.servo.protocols``. Both backends raise
``serial.SerialException`` (or ``OSError``) from ``write`` when the device is gone, so the
streamer handles a real unplug and a simulated one the same way.

- ``SerialBackend`` opens every port through ``serial.serial_for_url``: a device path
  (/dev/ttyUSB0), a COM port (COM3) or a URL (loop://, socket://host:port, spy://…).
- ``SimBackend`` decodes what it receives with the protocol's decoder, as a real controller
  would, and keeps the resulting pose (4, 3) in rad, interpolated over each move's time like
  an SSC-32 or LX-16A does, with a frame counter. It is the default: no hardware needed.
"""

from __future__ import annotations

import contextlib
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import serial
import serial.tools.list_ports

from app.core.errors import HardwareError
from app.servo.calibration import JOINT_NAMES, ServoMap
from app.servo.protocols import Protocol, Relax, Targets, get_protocol


class BackendError(HardwareError, RuntimeError):
    """A port that cannot be opened or used; the message is one line for the user."""


@dataclass(frozen=True)
class PortInfo:
    device: str
    description: str
    hwid: str

    def to_dict(self) -> dict[str, str]:
        return {"device": self.device, "description": self.description, "hwid": self.hwid}


def list_ports() -> list[PortInfo]:
    """The serial ports pyserial can see, sorted by device name, for a port picker."""
    ports = serial.tools.list_ports.comports()
    return sorted(
        (PortInfo(p.device, p.description or "", p.hwid or "") for p in ports),
        key=lambda p: p.device,
    )


class Backend(ABC):
    """A byte sink for one controller. ``write`` is called from one thread at a time."""

    kind: str

    @abstractmethod
    def open(self) -> None:
        """Open (or reopen) the device; ``BackendError`` with a one-line reason if it can't."""

    @abstractmethod
    def close(self) -> None:
        """Release the device. Never raises; safe to call twice."""

    @property
    @abstractmethod
    def is_open(self) -> bool: ...

    @abstractmethod
    def write(self, data: bytes) -> None:
        """Send all of ``data``; raises ``serial.SerialException`` or ``OSError`` on failure."""

    @property
    def description(self) -> str:
        return self.kind


class SerialBackend(Backend):
    """A pyserial port. ``wait_after_open_s`` gives boards that reset on DTR time to boot."""

    kind = "serial"

    def __init__(
        self,
        port: str,
        baud: int = 115200,
        *,
        exclusive: bool = True,
        write_timeout_s: float | None = 0.5,
        wait_after_open_s: float = 0.0,
    ):
        if not port:
            raise BackendError("no serial port given")
        if baud <= 0:
            raise BackendError(f"baud rate {baud} must be positive")
        self.port = port
        self.baud = baud
        self.exclusive = exclusive
        self.write_timeout_s = write_timeout_s
        self.wait_after_open_s = wait_after_open_s
        self._serial: serial.SerialBase | None = None

    @property
    def description(self) -> str:
        return f"{self.port} at {self.baud} baud"

    def open(self) -> None:
        self.close()
        try:
            port = serial.serial_for_url(
                self.port,
                baudrate=self.baud,
                write_timeout=self.write_timeout_s,
                exclusive=self.exclusive,
                do_not_open=True,
            )
            port.open()
        except (serial.SerialException, OSError, ValueError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise BackendError(f"{self.port}: cannot open ({reason})") from None
        self._serial = port
        if self.wait_after_open_s > 0:
            time.sleep(self.wait_after_open_s)
        with contextlib.suppress(serial.SerialException, OSError):
            port.reset_input_buffer()

    def close(self) -> None:
        port, self._serial = self._serial, None
        if port is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                port.close()

    @property
    def is_open(self) -> bool:
        return self._serial is not None and self._serial.is_open

    def write(self, data: bytes) -> None:
        port = self._serial
        if port is None:
            raise serial.PortNotOpenError()
        written = port.write(data)
        if written is not None and written != len(data):
            raise serial.SerialTimeoutException(f"wrote {written} of {len(data)} bytes")

    def flush(self) -> None:
        """Wait until the OS has sent every byte written so far."""
        if self._serial is not None:
            self._serial.flush()


@dataclass(frozen=True, eq=False)
class SimPose:
    """The virtual controller's servos at one moment.

    ``angles_rad`` (4, 3) is where the servos are (mid-move if a move is under way),
    ``target_angles_rad`` where they are heading; ``relaxed`` (4, 3) is True for servos that
    are not driven (never commanded, or relaxed). ``frames`` counts the moves received.
    """

    angles_rad: np.ndarray
    target_angles_rad: np.ndarray
    relaxed: np.ndarray
    pulses_us: np.ndarray
    frames: int
    bytes_received: int
    decode_errors: int
    time_s: float


class SimBackend(Backend):
    """The in-process virtual servo controller (thread-safe)."""

    kind = "sim"

    def __init__(
        self,
        servo_map: ServoMap,
        protocol: Protocol | str = "ssc32",
        clock: Callable[[], float] = time.monotonic,
    ):
        self.protocol = get_protocol(protocol) if isinstance(protocol, str) else protocol
        self._clock = clock
        self._lock = threading.Lock()
        self._open = False
        self._unplugged = False
        self._decoder = self.protocol.decoder()
        self._set_map(servo_map)
        n = len(JOINT_NAMES)
        self._start_us = servo_map.neutral_us.copy()
        self._target_us = servo_map.neutral_us.copy()
        self._move_start_s = np.zeros(n)
        self._move_time_s = np.zeros(n)
        self._relaxed = np.ones(n, dtype=bool)
        self._frames = 0
        self._bytes = 0

    @property
    def description(self) -> str:
        return f"virtual {self.protocol.label}"

    def _set_map(self, servo_map: ServoMap) -> None:
        self._map = servo_map
        self._index = {channel: k for k, channel in enumerate(servo_map.channels)}

    def set_servo_map(self, servo_map: ServoMap) -> None:
        """Read the pulses through a new calibration (the channels may have moved)."""
        with self._lock:
            self._set_map(servo_map)

    def open(self) -> None:
        with self._lock:
            self._open = True
            self._unplugged = False
            self._decoder = self.protocol.decoder()

    def close(self) -> None:
        with self._lock:
            self._open = False

    @property
    def is_open(self) -> bool:
        return self._open

    def unplug(self) -> None:
        """Simulate pulling the cable: every write fails until ``open()`` again."""
        with self._lock:
            self._unplugged = True

    def write(self, data: bytes) -> None:
        with self._lock:
            if self._unplugged:
                raise serial.SerialException("write failed: [Errno 5] virtual device unplugged")
            if not self._open:
                raise serial.PortNotOpenError()
            now = self._clock()
            self._bytes += len(data)
            for command in self._decoder.feed(bytes(data)):
                self._apply(command, now)

    def _current_us(self, now: float) -> np.ndarray:
        elapsed = now - self._move_start_s
        with np.errstate(divide="ignore", invalid="ignore"):
            progress = np.where(
                self._move_time_s > 0, np.clip(elapsed / self._move_time_s, 0.0, 1.0), 1.0
            )
        return self._start_us + (self._target_us - self._start_us) * progress

    def _apply(self, command: Targets | Relax, now: float) -> None:
        if isinstance(command, Relax):
            channels = self._index if command.channels is None else command.channels
            for channel in channels:
                if channel in self._index:
                    k = self._index[channel]
                    self._relaxed[k] = True
                    self._start_us[k] = self._target_us[k] = self._current_us(now)[k]
                    self._move_time_s[k] = 0.0
            return
        current = self._current_us(now)
        move_s = (command.move_time_ms or 0) / 1000.0
        for channel, pulse in command.pulses_us.items():
            if channel not in self._index:
                continue
            k = self._index[channel]
            # A relaxed servo has no known position: it jumps, as a real one does on power-up.
            self._start_us[k] = pulse if self._relaxed[k] else current[k]
            self._target_us[k] = pulse
            self._move_start_s[k] = now
            self._move_time_s[k] = move_s
            self._relaxed[k] = False
        self._frames += 1

    def pose(self, now: float | None = None) -> SimPose:
        with self._lock:
            now = self._clock() if now is None else now
            current = self._current_us(now)
            servo_map = self._map
            return SimPose(
                angles_rad=servo_map.pulses_to_angles(current),
                target_angles_rad=servo_map.pulses_to_angles(self._target_us.copy()),
                relaxed=self._relaxed.reshape(4, 3).copy(),
                pulses_us=current,
                frames=self._frames,
                bytes_received=self._bytes,
                decode_errors=len(self._decoder.errors),
                time_s=now,
            )

    @property
    def decode_errors(self) -> list[str]:
        with self._lock:
            return list(self._decoder.errors)
