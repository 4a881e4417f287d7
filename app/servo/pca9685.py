"""The NXP PCA9685 (16-channel, 12-bit PWM over I2C) as a Trotter protocol.

The PCA9685 has no byte stream: it has registers (datasheet Rev. 4, table 4). A frame is the
I2C write transaction that sets the channels' ``LEDn_ON``/``LEDn_OFF`` registers: with MODE1's
AI (auto-increment) set, one write message starting at ``LED<first>_ON_L`` carries four bytes
per channel for a run of consecutive channels, so 12 channels are one 49-byte message. Channels
that are not consecutive take one message per run, all in one ``I2C_RDWR`` transaction (joined
by repeated STARTs, one STOP). With MODE2's OCH = 0 the outputs change at that STOP: every
channel of the frame changes together, and a channel's ON and OFF never change apart.

The bytes ``encode_frame`` returns (the bytes a backend's ``write`` takes) are those messages,
each as ``length, register, data...`` (length = 1 + the data bytes): ``split_messages`` gives
them back for the I2C backend (``app.servo.pca9685_backend``), and ``Pca9685Decoder`` reads them
for the ``sim`` backend.

Pulses are quantised to the chip's 4096 steps a period (``app.servo.pca9685_counts``): every
pulse starts at count 0 (ON = 0) and ends at its OFF count. A pulse whose rounded value leaves
the calibrated range is refused by ``check_output`` before the first byte; none is clipped.

Relax (and, because the chip keeps driving its last pulses on its own, every stop) writes the
full-off bit of ``ALL_LED_OFF_H``: all sixteen outputs go low in one two-byte write, and each
servo goes limp. The move time of a frame is not carried: the servo gets the new pulse at the
chip's next period.
"""

from __future__ import annotations

import typing
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from app.servo.pca9685_counts import (
    DEFAULT_FREQUENCY_HZ,
    MAX_COUNT,
    MIN_COUNT,
    OSCILLATOR_HZ,
    PwmTiming,
    check_quantised,
    pwm_timing,
)
from app.servo.protocols import (
    Command,
    Protocol,
    ProtocolError,
    Relax,
    Targets,
    consecutive_runs,
)

if typing.TYPE_CHECKING:
    from app.servo.calibration import ServoMap

# Registers (datasheet table 4)
MODE1 = 0x00
MODE2 = 0x01
LED0_ON_L = 0x06
LED15_OFF_H = 0x45
ALL_LED_ON_L = 0xFA
ALL_LED_ON_H = 0xFB
ALL_LED_OFF_L = 0xFC
ALL_LED_OFF_H = 0xFD
PRE_SCALE = 0xFE
# MODE1 bits
MODE1_RESTART = 0x80
MODE1_EXTCLK = 0x40
MODE1_AI = 0x20
MODE1_SLEEP = 0x10
MODE1_ALLCALL = 0x01
# MODE2 bits
MODE2_INVRT = 0x10
MODE2_OCH = 0x08  # 0: outputs change on STOP; 1: on ACK
MODE2_OUTDRV = 0x04  # totem pole (1) or open drain (0)
FULL_BIT = 0x10  # bit 4 of LEDn_ON_H (full on) and of LEDn_OFF_H (full off, which wins)

CHANNELS = 16
DEFAULT_ADDRESS = 0x40
ALL_CALL_ADDRESS = 0x70
OSCILLATOR_SETTLE_S = 500e-6  # after SLEEP is cleared, before RESTART or the outputs


def led_register(channel: int) -> int:
    """``LEDn_ON_L`` of ``channel``; its ON_H, OFF_L and OFF_H follow."""
    return LED0_ON_L + 4 * channel


def channel_bytes(off_count: int) -> bytes:
    """ON_L, ON_H, OFF_L, OFF_H of a pulse from count 0 to ``off_count`` (neither full bit)."""
    return bytes((0, 0, off_count & 0xFF, (off_count >> 8) & 0x0F))


def pack_messages(messages: Sequence[bytes]) -> bytes:
    """``length, register, data...`` for each write message (register and data)."""
    out = bytearray()
    for message in messages:
        if not 1 <= len(message) <= 255:
            raise ProtocolError(f"PCA9685: a write message of {len(message)} bytes")
        out.append(len(message))
        out += message
    return bytes(out)


def split_messages(data: bytes) -> list[bytes]:
    """The write messages (register, data...) of ``pack_messages``; ValueError if malformed."""
    messages = []
    k = 0
    while k < len(data):
        length = data[k]
        end = k + 1 + length
        if length == 0 or end > len(data):
            raise ValueError(f"PCA9685: malformed frame at byte {k} of {len(data)}")
        messages.append(bytes(data[k + 1 : end]))
        k = end
    return messages


def frame_messages(channels: Sequence[int], off_counts: Sequence[int]) -> list[bytes]:
    """One auto-increment write per run of consecutive channels."""
    if len(set(channels)) != len(channels):
        raise ProtocolError("PCA9685: a channel appears twice in one frame")
    messages = []
    for first, counts in consecutive_runs(channels, off_counts):
        body = bytearray((led_register(first),))
        for count in counts:
            body += channel_bytes(int(count))
        messages.append(bytes(body))
    return messages


RELEASE_ALL = bytes((ALL_LED_OFF_H, FULL_BIT))  # every output full off


@dataclass(frozen=True)
class Pca9685(Protocol):
    """PCA9685 frames at ``frequency_hz`` (the chip's prescaled period sets the step)."""

    frequency_hz: float = DEFAULT_FREQUENCY_HZ
    oscillator_hz: float = OSCILLATOR_HZ
    name: str = "pca9685"
    label: str = "NXP PCA9685 16-channel PWM (I2C)"
    resolution_us: float = field(init=False)
    stop_releases: typing.ClassVar[bool] = True

    def __post_init__(self) -> None:
        try:
            timing = pwm_timing(self.frequency_hz, self.oscillator_hz)
        except ValueError as exc:
            raise ProtocolError(f"PCA9685: {exc}") from None
        object.__setattr__(self, "resolution_us", timing.step_us)

    @property
    def timing(self) -> PwmTiming:
        return pwm_timing(self.frequency_hz, self.oscillator_hz)

    def off_count(self, channel: int, pulse_us: float) -> int:
        if not 0 <= channel < CHANNELS:
            raise ProtocolError(f"PCA9685: channel {channel} is outside 0-{CHANNELS - 1}", channel)
        count = int(np.floor(float(pulse_us) / self.resolution_us + 0.5))
        if not MIN_COUNT <= count <= MAX_COUNT:
            raise ProtocolError(
                f"PCA9685: channel {channel} pulse {pulse_us:.1f} µs needs count {count}, "
                f"outside {MIN_COUNT}-{MAX_COUNT} at {self.resolution_us:.3f} µs a step",
                channel,
            )
        return count

    def encode_frame(
        self, channels: Sequence[int], pulses_us: Sequence[float], move_time_s: float
    ) -> bytes:
        del move_time_s  # the chip has no move time
        pairs = zip(channels, pulses_us, strict=True)
        counts = [self.off_count(channel, pulse) for channel, pulse in pairs]
        return pack_messages(frame_messages(channels, counts))

    def encode_relax(self, channels: Sequence[int]) -> bytes:
        """Full off on every output (``ALL_LED_OFF_H``), whichever ``channels`` are asked."""
        del channels
        return pack_messages([RELEASE_ALL])

    def check_output(
        self,
        pulses_us: np.ndarray,
        servo_map: ServoMap,
        times_s: np.ndarray | None,
        single_pose: bool,
    ) -> None:
        check_quantised(
            pulses_us, servo_map, self.frequency_hz, times_s, single_pose, self.oscillator_hz
        )

    def decoder(self) -> Pca9685Decoder:
        return Pca9685Decoder(self.resolution_us)


class Pca9685Decoder:
    """Reads ``encode_frame``'s messages as the chip's LED registers (auto-increment on) and
    reports each message's complete channels as Targets, and full-off as Relax. For the
    ``sim`` backend; the register-exact model the tests use is
    ``tests/support/pca9685_emulator.py``."""

    def __init__(self, step_us: float) -> None:
        self.step_us = step_us
        self._registers = bytearray(4 * CHANNELS)
        self.errors: list[str] = []

    def feed(self, data: bytes) -> list[Command]:
        try:
            messages = split_messages(data)
        except ValueError as exc:
            self.errors.append(str(exc))
            return []
        commands: list[Command] = []
        targets: dict[int, float] = {}
        relaxed: list[int] = []
        for message in messages:
            register, payload = message[0], message[1:]
            if register == ALL_LED_OFF_H and payload:
                if payload[0] & FULL_BIT:
                    commands.append(Relax(None))
                continue
            if not LED0_ON_L <= register <= LED15_OFF_H:
                continue  # MODE1, MODE2, PRE_SCALE: nothing moves
            touched = set()
            for offset, value in enumerate(payload):
                address = register + offset
                if address > LED15_OFF_H:
                    self.errors.append("PCA9685: a write ran past LED15_OFF_H")
                    break
                self._registers[address - LED0_ON_L] = value
                touched.add((address - LED0_ON_L) // 4)
            for channel in sorted(touched):
                on_l, on_h, off_l, off_h = self._registers[4 * channel : 4 * channel + 4]
                if off_h & FULL_BIT:
                    relaxed.append(channel)
                    continue
                on, off = on_l | (on_h & 0x0F) << 8, off_l | (off_h & 0x0F) << 8
                width = (off - on) % (MAX_COUNT + 1)
                targets[channel] = self.step_us * width
        if targets:
            commands.append(Targets(targets, None))
        if relaxed:
            commands.append(Relax(tuple(relaxed)))
        return commands
