"""Servo controller wire protocols: pure frame encoders and stream decoders.

Three controllers, one job each: turn one keyframe (a pulse per channel) into bytes, and turn
bytes back into the targets they command (for the ``sim`` backend and the test emulators).

- Lynxmotion SSC-32 / SSC-32U, ASCII group move ``#<ch>P<µs>…T<ms>\\r``: every channel of the
  line starts and ends together over T, so with T = the keyframe interval the board
  interpolates between keyframes (the paper's "delay of period / keyframes"). ``#<ch>P0``
  stops the pulses (relax). The board outputs 500-2500 µs only, so anything else is refused
  here instead of being clamped by the board.
- Pololu Maestro compact protocol: Set Target ``84 ch lo hi`` and, for consecutive channels,
  Set Multiple Targets ``9F count first lo hi …`` (Mini Maestro 12/18/24, the only Maestros
  with 12 channels), targets in quarter-µs as two 7-bit bytes, low first. Target 0 relaxes.
  The Maestro has no move time: it jumps to each target (or follows its Set Speed limit).
- Hiwonder / LewanSoul LX-16A bus servos: ``55 55 ID LEN CMD params CHK``. A frame is one
  SERVO_MOVE_TIME_WAIT_WRITE (7) per servo, which stores the move, then one broadcast
  SERVO_MOVE_START (11) that starts all twelve at once. SERVO_MOVE_TIME_WRITE (1) would start
  each servo on receipt, so the twelfth would lag the first by eleven 10-byte packets
  (≈ 9.5 ms at 115200 baud, half a 50 Hz keyframe); the broadcast start costs 6 bytes. The move
  time is the keyframe interval, so the servo interpolates. LOAD_OR_UNLOAD_WRITE (31) with 0
  unloads (relax).

Pulses and LX-16A positions. The calibration speaks pulse µs for every controller. The LX-16A
has no pulse: its position is 0-1000 over 240° (0.24° a step, 500 = centre). Trotter maps the
standard 500-2500 µs span onto it, ``position = (pulse_us - 500) / 2``: 1500 µs is the centre,
one step is 2 µs, so an LX-16A servo map uses 2000 µs / 240° = 477.46 µs/rad (see
``app.servo.calibration.LX16A_US_PER_RAD``), not the 424.4 µs/rad of a 270° PWM servo.
"""

from __future__ import annotations

import re
import typing
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from app.core.errors import UserError

if typing.TYPE_CHECKING:
    from app.servo.calibration import ServoMap

WIRE_BITS_PER_BYTE = 10  # 8N1: start bit, 8 data bits, stop bit


class ProtocolError(UserError, ValueError):
    """A value the protocol cannot carry (channel, pulse or time out of its range)."""

    def __init__(self, message: str, channel: int | None = None):
        super().__init__(message)
        self.channel = channel


@dataclass(frozen=True)
class Targets:
    """Decoded: these channels move to these pulses (µs), over ``move_time_ms`` if given."""

    pulses_us: dict[int, float]
    move_time_ms: int | None = None


@dataclass(frozen=True)
class Relax:
    """Decoded: these channels stop driving their servos (None: every servo, a broadcast)."""

    channels: tuple[int, ...] | None


Command = Targets | Relax


def wire_time_s(n_bytes: int, baud: int) -> float:
    """Seconds ``n_bytes`` take on a UART at ``baud`` with 8N1 framing."""
    return n_bytes * WIRE_BITS_PER_BYTE / baud


def _move_time_ms(move_time_s: float, limit_ms: int, protocol: str) -> int:
    ms = round(move_time_s * 1000.0)
    if not 0 <= ms <= limit_ms:
        raise ProtocolError(f"{protocol}: move time {ms} ms is outside 0-{limit_ms} ms")
    return ms


def _check_channel(channel: int, highest: int, protocol: str) -> None:
    if not 0 <= channel <= highest:
        raise ProtocolError(f"{protocol}: channel {channel} is outside 0-{highest}", channel)


# --- Lynxmotion SSC-32 / SSC-32U --------------------------------------------------------------

SSC32_MIN_US = 500
SSC32_MAX_US = 2500
SSC32_CHANNELS = 32


def ssc32_group_move(
    channels: Sequence[int], pulses_us: Sequence[float], time_ms: int | None
) -> bytes:
    """``#<ch>P<µs>`` per channel, then ``T<ms>`` (omitted if None) and a carriage return."""
    parts = []
    for channel, pulse in zip(channels, pulses_us, strict=True):
        _check_channel(channel, SSC32_CHANNELS - 1, "SSC-32")
        us = round(float(pulse))
        if not SSC32_MIN_US <= us <= SSC32_MAX_US:
            raise ProtocolError(
                f"SSC-32: channel {channel} pulse {us} µs is outside "
                f"{SSC32_MIN_US}-{SSC32_MAX_US} µs",
                channel,
            )
        parts.append(f"#{channel}P{us}")
    if time_ms is not None:
        if not 0 <= time_ms <= 65535:
            raise ProtocolError(f"SSC-32: move time {time_ms} ms is outside 0-65535 ms")
        parts.append(f"T{time_ms}")
    return ("".join(parts) + "\r").encode("ascii")


def ssc32_relax(channels: Sequence[int]) -> bytes:
    """``#<ch>P0`` for each channel: the board stops its pulses and the servos go limp."""
    for channel in channels:
        _check_channel(channel, SSC32_CHANNELS - 1, "SSC-32")
    return ("".join(f"#{channel}P0" for channel in channels) + "\r").encode("ascii")


_SSC32_MOVE = re.compile(r"#(\d+)P(\d+)(?:S(\d+))?")
_SSC32_LINE = re.compile(r"(?:#\d+P\d+(?:S\d+)?)+(?:T\d+)?")


class Ssc32Decoder:
    """Splits the byte stream at carriage returns and parses each group move line."""

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.errors: list[str] = []

    def feed(self, data: bytes) -> list[Command]:
        self._buffer += data
        commands: list[Command] = []
        while (end := self._buffer.find(b"\r")) >= 0:
            line = bytes(self._buffer[:end])
            del self._buffer[: end + 1]
            commands.extend(self._parse(line))
        return commands

    def _parse(self, raw: bytes) -> list[Command]:
        text = raw.decode("ascii", errors="replace").upper()
        text = re.sub(r"[ \t\n]", "", text)  # the board ignores spaces, tabs and line feeds
        if not text:
            return []
        if not _SSC32_LINE.fullmatch(text):
            self.errors.append(f"SSC-32: unsupported line {text!r}")
            return []
        time = re.search(r"T(\d+)$", text)
        moves = {int(ch): float(us) for ch, us, _ in _SSC32_MOVE.findall(text)}
        commands: list[Command] = []
        relaxed = tuple(ch for ch, us in moves.items() if us == 0)
        targets = {ch: us for ch, us in moves.items() if us != 0}
        if targets:
            commands.append(Targets(targets, int(time.group(1)) if time else None))
        if relaxed:
            commands.append(Relax(relaxed))
        return commands


# --- Pololu Maestro compact protocol -----------------------------------------------------------

MAESTRO_SET_TARGET = 0x84
MAESTRO_SET_MULTIPLE_TARGETS = 0x9F
MAESTRO_SET_SPEED = 0x87
MAESTRO_SET_ACCELERATION = 0x89
MAESTRO_POLOLU = 0xAA
MAESTRO_CHANNELS = 24
MAESTRO_MAX_QUARTER_US = 0x3FFF  # two 7-bit bytes


def maestro_quarter_us(pulse_us: float, channel: int) -> int:
    quarter = round(float(pulse_us) * 4.0)
    if not 0 <= quarter <= MAESTRO_MAX_QUARTER_US:
        raise ProtocolError(
            f"Maestro: channel {channel} pulse {pulse_us} µs is outside 0-4095.75 µs", channel
        )
    return quarter


def _seven_bit_pair(value: int) -> bytes:
    return bytes((value & 0x7F, (value >> 7) & 0x7F))


def maestro_set_target(channel: int, pulse_us: float) -> bytes:
    """Set Target ``84 ch lo hi``, the target in quarter-µs (0 stops the pulses)."""
    _check_channel(channel, MAESTRO_CHANNELS - 1, "Maestro")
    return bytes((MAESTRO_SET_TARGET, channel)) + _seven_bit_pair(
        maestro_quarter_us(pulse_us, channel)
    )


def maestro_set_multiple_targets(first_channel: int, pulses_us: Sequence[float]) -> bytes:
    """Set Multiple Targets ``9F count first lo hi …`` for consecutive channels (Mini Maestro)."""
    count = len(pulses_us)
    last = first_channel + count - 1
    _check_channel(first_channel, MAESTRO_CHANNELS - 1, "Maestro")
    _check_channel(last, MAESTRO_CHANNELS - 1, "Maestro")
    out = bytearray((MAESTRO_SET_MULTIPLE_TARGETS, count, first_channel))
    for offset, pulse in enumerate(pulses_us):
        out += _seven_bit_pair(maestro_quarter_us(pulse, first_channel + offset))
    return bytes(out)


def consecutive_runs(
    channels: Sequence[int], values: Sequence[float]
) -> list[tuple[int, list[float]]]:
    """Group (channel, value) pairs, sorted by channel, into runs of consecutive channels."""
    pairs = sorted(zip(channels, values, strict=True))
    runs: list[tuple[int, list[float]]] = []
    for channel, value in pairs:
        if runs and runs[-1][0] + len(runs[-1][1]) == channel:
            runs[-1][1].append(value)
        else:
            runs.append((channel, [value]))
    return runs


def maestro_targets(
    channels: Sequence[int], pulses_us: Sequence[float], multiple: bool = True
) -> bytes:
    """All targets of one frame: one Set Multiple Targets per run of consecutive channels
    (``multiple``), Set Target for single channels or when ``multiple`` is off."""
    if len(set(channels)) != len(channels):
        raise ProtocolError("Maestro: a channel appears twice in one frame")
    out = bytearray()
    if not multiple:
        for channel, pulse in zip(channels, pulses_us, strict=True):
            out += maestro_set_target(channel, pulse)
        return bytes(out)
    for first, values in consecutive_runs(channels, pulses_us):
        if len(values) == 1:
            out += maestro_set_target(first, values[0])
        else:
            out += maestro_set_multiple_targets(first, values)
    return bytes(out)


_MAESTRO_DATA_BYTES = {
    MAESTRO_SET_TARGET: 3,
    MAESTRO_SET_SPEED: 3,
    MAESTRO_SET_ACCELERATION: 3,
    0x90: 1,  # Get Position
    0x93: 0,  # Get Moving State
    0xA1: 0,  # Get Errors
    0xA2: 0,  # Go Home
}


class MaestroDecoder:
    """Byte-wise state machine of the compact protocol (and the Pololu ``AA dev cmd`` form)."""

    def __init__(self) -> None:
        self._command: int | None = None
        self._data = bytearray()
        self._pololu: int = 0  # bytes of an AA prefix seen (0, 1: device number next, 2: command)
        self.errors: list[str] = []

    def _needed(self, command: int) -> int:
        if command == MAESTRO_SET_MULTIPLE_TARGETS:
            if len(self._data) < 2:
                return 2
            return 2 + 2 * self._data[0]
        return _MAESTRO_DATA_BYTES[command]

    def feed(self, data: bytes) -> list[Command]:
        commands: list[Command] = []
        for byte in data:
            if self._pololu == 1:  # device number
                self._pololu = 2
                continue
            if self._pololu == 2:  # compact command with its top bit cleared
                self._pololu = 0
                byte |= 0x80
            if byte & 0x80:
                if self._command is not None:
                    self.errors.append(f"Maestro: command 0x{self._command:02X} cut short")
                self._data.clear()
                if byte == MAESTRO_POLOLU:
                    self._command, self._pololu = None, 1
                    continue
                if byte not in _MAESTRO_DATA_BYTES and byte != MAESTRO_SET_MULTIPLE_TARGETS:
                    self.errors.append(f"Maestro: unknown command 0x{byte:02X}")
                    self._command = None
                    continue
                self._command = byte
            elif self._command is None:
                self.errors.append(f"Maestro: stray data byte 0x{byte:02X}")
                continue
            else:
                self._data.append(byte)
            if len(self._data) >= self._needed(self._command):
                commands.extend(self._complete())
        return commands

    def _complete(self) -> list[Command]:
        command, data = self._command, bytes(self._data)
        self._command = None
        self._data.clear()
        if command == MAESTRO_SET_TARGET:
            channel, quarters = data[0], [data[1] | (data[2] << 7)]
        elif command == MAESTRO_SET_MULTIPLE_TARGETS:
            channel = data[1]
            quarters = [data[k] | (data[k + 1] << 7) for k in range(2, len(data), 2)]
        else:
            return []  # speed, acceleration and queries move nothing
        targets = {channel + k: q / 4.0 for k, q in enumerate(quarters) if q != 0}
        relaxed = tuple(channel + k for k, q in enumerate(quarters) if q == 0)
        out: list[Command] = []
        if targets:
            out.append(Targets(targets, None))
        if relaxed:
            out.append(Relax(relaxed))
        return out


# --- Hiwonder / LewanSoul LX-16A -----------------------------------------------------------------

LX16A_HEADER = b"\x55\x55"
LX16A_BROADCAST_ID = 0xFE
LX16A_MAX_ID = 253
LX16A_MOVE_TIME_WRITE = 1
LX16A_MOVE_TIME_WAIT_WRITE = 7
LX16A_MOVE_START = 11
LX16A_MOVE_STOP = 12
LX16A_LOAD_OR_UNLOAD_WRITE = 31
LX16A_MAX_POSITION = 1000
LX16A_MAX_TIME_MS = 30000
LX16A_TRAVEL_DEG = 240.0
LX16A_US_PER_STEP = 2.0  # position = (pulse_us - 500) / 2: 500-2500 µs <-> 0-1000
LX16A_ZERO_US = 500.0


def lx16a_checksum(body: bytes) -> int:
    """``~(ID + LEN + CMD + params) & 0xFF`` over the bytes after the 55 55 header."""
    return (~sum(body)) & 0xFF


def lx16a_packet(servo_id: int, command: int, params: bytes = b"") -> bytes:
    if not (0 <= servo_id <= LX16A_MAX_ID or servo_id == LX16A_BROADCAST_ID):
        raise ProtocolError(f"LX-16A: servo ID {servo_id} is outside 0-{LX16A_MAX_ID}", servo_id)
    body = bytes((servo_id, len(params) + 3, command)) + params
    return LX16A_HEADER + body + bytes((lx16a_checksum(body),))


def lx16a_position_from_pulse(pulse_us: float, servo_id: int) -> int:
    position = round((float(pulse_us) - LX16A_ZERO_US) / LX16A_US_PER_STEP)
    if not 0 <= position <= LX16A_MAX_POSITION:
        raise ProtocolError(
            f"LX-16A: servo {servo_id} pulse {pulse_us} µs is outside 500-2500 µs "
            f"(positions 0-{LX16A_MAX_POSITION})",
            servo_id,
        )
    return position


def lx16a_pulse_from_position(position: int) -> float:
    return LX16A_ZERO_US + LX16A_US_PER_STEP * position


def _u16(value: int) -> bytes:
    return bytes((value & 0xFF, (value >> 8) & 0xFF))


def lx16a_move_time_write(servo_id: int, position: int, time_ms: int) -> bytes:
    """SERVO_MOVE_TIME_WRITE: move now to ``position`` (0-1000) over ``time_ms``."""
    return lx16a_packet(servo_id, LX16A_MOVE_TIME_WRITE, _u16(position) + _u16(time_ms))


def lx16a_move_time_wait_write(servo_id: int, position: int, time_ms: int) -> bytes:
    """SERVO_MOVE_TIME_WAIT_WRITE: store the move until SERVO_MOVE_START."""
    return lx16a_packet(servo_id, LX16A_MOVE_TIME_WAIT_WRITE, _u16(position) + _u16(time_ms))


def lx16a_move_start(servo_id: int = LX16A_BROADCAST_ID) -> bytes:
    """SERVO_MOVE_START: start the stored moves (broadcast: every servo at once)."""
    return lx16a_packet(servo_id, LX16A_MOVE_START)


def lx16a_unload(servo_id: int) -> bytes:
    """LOAD_OR_UNLOAD_WRITE 0: the motor is unpowered and the servo goes limp."""
    return lx16a_packet(servo_id, LX16A_LOAD_OR_UNLOAD_WRITE, b"\x00")


def lx16a_frame(channels: Sequence[int], pulses_us: Sequence[float], time_ms: int) -> bytes:
    if not 0 <= time_ms <= LX16A_MAX_TIME_MS:
        raise ProtocolError(f"LX-16A: move time {time_ms} ms is outside 0-{LX16A_MAX_TIME_MS}")
    out = bytearray()
    for servo_id, pulse in zip(channels, pulses_us, strict=True):
        out += lx16a_move_time_wait_write(
            servo_id, lx16a_position_from_pulse(pulse, servo_id), time_ms
        )
    return bytes(out + lx16a_move_start())


class Lx16aDecoder:
    """Finds ``55 55`` packets, checks length and checksum, and applies stored moves at START."""

    def __init__(self) -> None:
        self._buffer = bytearray()
        self._stored: dict[int, tuple[int, int]] = {}  # id -> (position, time ms)
        self.errors: list[str] = []

    def feed(self, data: bytes) -> list[Command]:
        self._buffer += data
        commands: list[Command] = []
        while True:
            start = self._buffer.find(LX16A_HEADER)
            if start < 0:
                # Keep a trailing 0x55: it may be the first half of the next header.
                keep = 1 if self._buffer.endswith(b"\x55") else 0
                if len(self._buffer) > keep:
                    self.errors.append(f"LX-16A: {len(self._buffer) - keep} bytes outside a packet")
                del self._buffer[: len(self._buffer) - keep]
                return commands
            if start:
                self.errors.append(f"LX-16A: {start} bytes before a header")
                del self._buffer[:start]
            if len(self._buffer) < 4:
                return commands
            length = self._buffer[3]
            if not 3 <= length <= 10:
                self.errors.append(f"LX-16A: bad length {length}")
                del self._buffer[:2]
                continue
            total = length + 3
            if len(self._buffer) < total:
                return commands
            packet = bytes(self._buffer[:total])
            del self._buffer[:total]
            body, checksum = packet[2:-1], packet[-1]
            if lx16a_checksum(body) != checksum:
                self.errors.append(f"LX-16A: bad checksum in {packet.hex(' ')}")
                continue
            commands.extend(self._apply(body[0], body[2], body[3:]))

    def _apply(self, servo_id: int, command: int, params: bytes) -> list[Command]:
        if command in (LX16A_MOVE_TIME_WRITE, LX16A_MOVE_TIME_WAIT_WRITE) and len(params) == 4:
            position = params[0] | (params[1] << 8)
            time_ms = params[2] | (params[3] << 8)
            if position > LX16A_MAX_POSITION:
                self.errors.append(f"LX-16A: servo {servo_id} position {position} > 1000")
                return []
            if command == LX16A_MOVE_TIME_WAIT_WRITE:
                self._stored[servo_id] = (position, time_ms)
                return []
            return [Targets({servo_id: lx16a_pulse_from_position(position)}, time_ms)]
        if command == LX16A_MOVE_START and not params:
            if servo_id == LX16A_BROADCAST_ID:
                moves, self._stored = self._stored, {}
            else:
                moves = {servo_id: self._stored.pop(servo_id)} if servo_id in self._stored else {}
            if not moves:
                return []
            return [
                Targets(
                    {sid: lx16a_pulse_from_position(pos) for sid, (pos, _) in moves.items()},
                    max(time for _, time in moves.values()),
                )
            ]
        if command == LX16A_LOAD_OR_UNLOAD_WRITE and len(params) == 1:
            if params[0] == 0:
                return [Relax(None if servo_id == LX16A_BROADCAST_ID else (servo_id,))]
            return []
        if command == LX16A_MOVE_STOP and not params:
            return []
        self.errors.append(f"LX-16A: unsupported command {command} to servo {servo_id}")
        return []


# --- the registry ------------------------------------------------------------------------------


class Decoder(typing.Protocol):
    """A stream decoder: bytes in, the commands they complete out, problems in ``errors``."""

    errors: list[str]

    def feed(self, data: bytes) -> list[Command]: ...


class Protocol(ABC):
    """One controller's framing: a keyframe, a relax command, and a decoder for its bytes."""

    name: str
    label: str
    resolution_us: float
    # A stop (not only a relax) releases every servo: for a controller that holds its last
    # pulses by itself, as the PCA9685 does, the emergency stop turns them off.
    stop_releases: typing.ClassVar[bool] = False

    def check_output(
        self,
        pulses_us: np.ndarray,
        servo_map: ServoMap,
        times_s: np.ndarray | None,
        single_pose: bool,
    ) -> None:
        """Refuse (``PlanRefusedError``) pulses the controller would output outside the
        calibration once rounded to its resolution; the serial controllers' 1 µs or finer
        steps need no check beyond the calibration's own."""
        del pulses_us, servo_map, times_s, single_pose

    @abstractmethod
    def encode_frame(
        self, channels: Sequence[int], pulses_us: Sequence[float], move_time_s: float
    ) -> bytes:
        """The bytes that move ``channels`` to ``pulses_us`` in step, over ``move_time_s``."""

    @abstractmethod
    def encode_relax(self, channels: Sequence[int]) -> bytes:
        """The bytes that stop driving ``channels`` (the servos go limp)."""

    @abstractmethod
    def decoder(self) -> Decoder:
        """A fresh stream decoder for this protocol's bytes."""

    def encode_frames(
        self, channels: Sequence[int], pulses_us: np.ndarray, move_time_s: float
    ) -> list[bytes]:
        """Encode every row of ``pulses_us`` (frames, channels)."""
        return [self.encode_frame(channels, row, move_time_s) for row in pulses_us.tolist()]


@dataclass(frozen=True)
class Ssc32(Protocol):
    name: str = "ssc32"
    label: str = "Lynxmotion SSC-32 / SSC-32U"
    resolution_us: float = 1.0

    def encode_frame(
        self, channels: Sequence[int], pulses_us: Sequence[float], move_time_s: float
    ) -> bytes:
        return ssc32_group_move(channels, pulses_us, _move_time_ms(move_time_s, 65535, "SSC-32"))

    def encode_relax(self, channels: Sequence[int]) -> bytes:
        return ssc32_relax(channels)

    def decoder(self) -> Ssc32Decoder:
        return Ssc32Decoder()


@dataclass(frozen=True)
class Maestro(Protocol):
    name: str = "maestro"
    label: str = "Pololu Mini Maestro (compact protocol)"
    resolution_us: float = 0.25
    multiple_targets: bool = field(default=True)

    def encode_frame(
        self, channels: Sequence[int], pulses_us: Sequence[float], move_time_s: float
    ) -> bytes:
        return maestro_targets(channels, pulses_us, self.multiple_targets)

    def encode_relax(self, channels: Sequence[int]) -> bytes:
        return maestro_targets(channels, [0.0] * len(channels), self.multiple_targets)

    def decoder(self) -> MaestroDecoder:
        return MaestroDecoder()


@dataclass(frozen=True)
class Lx16a(Protocol):
    name: str = "lx16a"
    label: str = "Hiwonder / LewanSoul LX-16A bus servos"
    resolution_us: float = LX16A_US_PER_STEP

    def encode_frame(
        self, channels: Sequence[int], pulses_us: Sequence[float], move_time_s: float
    ) -> bytes:
        return lx16a_frame(
            channels, pulses_us, _move_time_ms(move_time_s, LX16A_MAX_TIME_MS, "LX-16A")
        )

    def encode_relax(self, channels: Sequence[int]) -> bytes:
        return b"".join(lx16a_unload(servo_id) for servo_id in channels)

    def decoder(self) -> Lx16aDecoder:
        return Lx16aDecoder()


PROTOCOLS: dict[str, Protocol] = {p.name: p for p in (Ssc32(), Maestro(), Lx16a())}


def get_protocol(name: str) -> Protocol:
    try:
        return PROTOCOLS[name]
    except KeyError:
        known = ", ".join(PROTOCOLS)
        raise ProtocolError(f"unknown protocol {name!r} (known: {known})") from None
