"""A register-level NXP PCA9685 behind smbus2's ``SMBus`` interface, for tests and benchmarks.

It answers the calls the backend makes (``i2c_rdwr`` with smbus2's own ``i2c_msg`` objects,
``write_byte_data``, ``read_byte_data``, ``write_i2c_block_data``, ``close``) the way the
chip does, after the NXP datasheet (Rev. 4):

- the register pointer auto-increments only with MODE1's AI set; past LED15_OFF_H (0x45) it
  rolls over to MODE1 (0x00), and from ALL_LED_ON_L (0xFA) it runs to PRE_SCALE (0xFE), then
  rolls over to 0x00; the reserved addresses 0x46-0xF9 and 0xFF are not acknowledged (an
  ``OSError``, errno EREMOTEIO, as Linux's i2c-dev reports a NACK);
- MODE1 powers up 0x11 (SLEEP, ALLCALL), MODE2 0x04 (OUTDRV), PRE_SCALE 0x1E, every channel
  full off (LEDn_OFF_H bit 4); PRE_SCALE writes are ignored unless SLEEP is set;
- RESTART (MODE1 bit 7) is set when the chip is put to sleep with a channel running, cleared
  by writing 1 to it (at least 500 µs after waking, or that is an error in ``errors``), by a
  PWM register write followed by a STOP, and writing 0 to it changes nothing;
- the ALL_LED registers are write-only (they read 0) and write the same byte into the matching
  register of all sixteen channels;
- a channel's output is from ON to OFF (mod 4096); full on (ON_H bit 4) holds it high and full
  off (OFF_H bit 4) holds it low, winning over full on; ON = OFF is an error in ``errors``;
- with MODE2's OCH = 0 the outputs change at the STOP that ends a transaction, with OCH = 1 at
  each byte's ACK (``glitches`` then counts the mixed states the outputs went through);
- the chip answers at its address, and writes only at the All Call address 0x70 while ALLCALL
  is set; other addresses are not acknowledged.

Every completed transaction (one ``i2c_rdwr`` call or one SMBus call) is logged with its
``time.monotonic()`` at the STOP and the output pulse widths (µs, None for a low output) of the
sixteen channels. ``fail_from`` makes every transaction from the Nth on raise ``OSError``
(EREMOTEIO), as a bus whose wire came off; ``bus_clock_hz`` makes each transaction take its
time on the wire (9 bits a byte, plus START and STOP).
"""

from __future__ import annotations

import errno
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from smbus2 import i2c_msg
from smbus2.smbus2 import I2C_M_RD

from app.servo.pca9685 import (
    ALL_CALL_ADDRESS,
    ALL_LED_ON_L,
    FULL_BIT,
    LED0_ON_L,
    LED15_OFF_H,
    MODE1,
    MODE1_AI,
    MODE1_ALLCALL,
    MODE1_RESTART,
    MODE1_SLEEP,
    MODE2,
    MODE2_OCH,
    OSCILLATOR_SETTLE_S,
    PRE_SCALE,
)
from tests.support.servo_emulator import WaitsOnState

OSCILLATOR_HZ = 25e6
CHANNELS = 16


@dataclass(frozen=True)
class Transaction:
    time_s: float  # time.monotonic() at the STOP
    registers: tuple[int, ...]  # every register written, in order
    widths_us: tuple[float | None, ...]  # the 16 outputs after the STOP (None: low)

    @property
    def wrote_leds(self) -> bool:
        return any(LED0_ON_L <= r <= LED15_OFF_H or r >= ALL_LED_ON_L for r in self.registers)


def _nack(what: str) -> OSError:
    return OSError(errno.EREMOTEIO, f"Remote I/O error ({what})")


class Pca9685Emulator(WaitsOnState):
    """One PCA9685 at ``address`` on one bus; see the module docstring. Thread-safe."""

    def __init__(
        self,
        address: int = 0x40,
        oscillator_hz: float = OSCILLATOR_HZ,
        fail_from: int | None = None,
        bus_clock_hz: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.address = address
        self.oscillator_hz = oscillator_hz
        self.fail_from = fail_from
        self.bus_clock_hz = bus_clock_hz
        self._clock = clock
        self.registers = bytearray(256)
        self.registers[MODE1] = MODE1_SLEEP | MODE1_ALLCALL
        self.registers[MODE2] = 0x04
        self.registers[PRE_SCALE] = 0x1E
        for channel in range(CHANNELS):
            self.registers[LED0_ON_L + 4 * channel + 3] = FULL_BIT
        self._outputs = self._widths()
        self._awake_since: float | None = None
        self._pointer = 0
        self.log: list[Transaction] = []
        self.errors: list[str] = []
        self.glitches = 0
        self.transactions = 0
        self.closed = False
        self.opened_bus: int | None = None
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._pwm_written = False

    # --- the SMBus seam: a factory the backend calls with the bus number ---------------------

    def factory(self, bus: int) -> Pca9685Emulator:
        self.opened_bus = bus
        self.closed = False
        return self

    # --- derived state -------------------------------------------------------------------------

    @property
    def prescale(self) -> int:
        return self.registers[PRE_SCALE]

    @property
    def frequency_hz(self) -> float:
        return self.oscillator_hz / (4096 * (self.prescale + 1))

    @property
    def step_us(self) -> float:
        return 1e6 * (self.prescale + 1) / self.oscillator_hz

    @property
    def asleep(self) -> bool:
        return bool(self.registers[MODE1] & MODE1_SLEEP)

    def channel_counts(self, channel: int) -> tuple[int, int, bool, bool]:
        """ON count, OFF count, full on, full off of ``channel``'s registers."""
        on_l, on_h, off_l, off_h = self.registers[
            LED0_ON_L + 4 * channel : LED0_ON_L + 4 * channel + 4
        ]
        return (
            on_l | (on_h & 0x0F) << 8,
            off_l | (off_h & 0x0F) << 8,
            bool(on_h & FULL_BIT),
            bool(off_h & FULL_BIT),
        )

    def _widths(self) -> tuple[float | None, ...]:
        widths: list[float | None] = []
        period_us = 4096 * self.step_us
        for channel in range(CHANNELS):
            on, off, full_on, full_off = self.channel_counts(channel)
            if full_off or self.asleep:
                widths.append(None)
            elif full_on:
                widths.append(period_us)
            elif on == off:
                widths.append(None)
            else:
                widths.append(((off - on) % 4096) * self.step_us)
        return tuple(widths)

    @property
    def outputs_us(self) -> tuple[float | None, ...]:
        """The sixteen outputs' pulse widths now (µs; None: held low). One tuple, replaced
        whole at each change: read without the lock (``wait_for`` predicates hold it)."""
        return self._outputs

    # --- the register file ---------------------------------------------------------------------

    def _advance(self, register: int) -> int:
        if not self.registers[MODE1] & MODE1_AI:
            return register
        if register in (LED15_OFF_H, PRE_SCALE):
            return MODE1
        return register + 1

    @staticmethod
    def _acknowledged(register: int) -> bool:
        return register <= LED15_OFF_H or ALL_LED_ON_L <= register <= PRE_SCALE

    def _write_register(self, register: int, value: int, now: float, written: list[int]) -> None:
        if not self._acknowledged(register):
            raise _nack(f"register 0x{register:02X} is reserved")
        written.append(register)
        if register == MODE1:
            self._write_mode1(value, now)
        elif register == PRE_SCALE:
            if self.asleep:
                self.registers[PRE_SCALE] = max(3, value)  # the hardware forces at least 3
            else:
                self.errors.append("PRE_SCALE written while awake: ignored")
        elif register >= ALL_LED_ON_L:
            for channel in range(CHANNELS):
                self._write_led(LED0_ON_L + 4 * channel + register - ALL_LED_ON_L, value, now)
        elif register >= LED0_ON_L:
            self._write_led(register, value, now)
        else:
            self.registers[register] = value
        if self.registers[MODE2] & MODE2_OCH:  # outputs change at every ACK
            previous, self._outputs = self._outputs, self._widths()
            self.glitches += previous != self._outputs

    def _write_led(self, register: int, value: int, now: float) -> None:
        if (register - LED0_ON_L) % 2 == 1:
            value &= 0x1F  # bits 7:5 of the _H registers are reserved, read 0
        self.registers[register] = value
        self._pwm_written = True
        awake_s = None if self.asleep or self._awake_since is None else now - self._awake_since
        if awake_s is not None and awake_s < OSCILLATOR_SETTLE_S:
            self.errors.append("an output was set before the oscillator settled (500 µs)")

    def _write_mode1(self, value: int, now: float) -> None:
        old = self.registers[MODE1]
        was_asleep = bool(old & MODE1_SLEEP)
        new = (value & ~MODE1_RESTART) | (old & MODE1_RESTART)
        if value & MODE1_RESTART and old & MODE1_RESTART:
            settled = (
                self._awake_since is not None and now - self._awake_since >= OSCILLATOR_SETTLE_S
            )
            if was_asleep or not settled or value & MODE1_SLEEP:
                self.errors.append("RESTART written less than 500 µs after waking")
            new &= ~MODE1_RESTART
        if not was_asleep and value & MODE1_SLEEP:
            if any(w is not None for w in self._widths()):
                new |= MODE1_RESTART  # put to sleep while running
            self._awake_since = None
        if was_asleep and not value & MODE1_SLEEP:
            self._awake_since = now
        self.registers[MODE1] = new

    def _read_register(self, register: int) -> int:
        if not self._acknowledged(register):
            raise _nack(f"register 0x{register:02X} is reserved")
        if ALL_LED_ON_L <= register < PRE_SCALE:
            return 0  # write-only
        return self.registers[register]

    # --- transactions --------------------------------------------------------------------------

    def _transaction(self, parts: Iterable[tuple[int, bool, bytes | int]]) -> list[bytes]:
        """Run one transaction: (address, is_read, data or read length) per message."""
        now = self._clock()
        with self._changed:
            self.transactions += 1
            if self.closed:
                raise OSError(errno.EBADF, "Bad file descriptor (bus closed)")
            if self.fail_from is not None and self.transactions >= self.fail_from:
                raise _nack("the bus is gone")
            written: list[int] = []
            reads: list[bytes] = []
            wire_bytes = 0
            self._pwm_written = False
            for address, is_read, payload in parts:
                wire_bytes += 1
                all_call = address == ALL_CALL_ADDRESS and self.registers[MODE1] & MODE1_ALLCALL
                if address != self.address and not (all_call and not is_read):
                    raise _nack(f"no device at 0x{address:02X}")
                if is_read:
                    assert isinstance(payload, int)
                    data = bytearray()
                    for _ in range(payload):
                        data.append(self._read_register(self._pointer))
                        self._pointer = self._advance(self._pointer)
                    reads.append(bytes(data))
                    wire_bytes += payload
                    continue
                assert isinstance(payload, bytes)
                if not payload:
                    continue
                self._pointer = payload[0]
                wire_bytes += len(payload)
                for value in payload[1:]:
                    self._write_register(self._pointer, value, now, written)
                    self._pointer = self._advance(self._pointer)
            # The STOP: with OCH = 0 the outputs change now; a PWM write clears RESTART.
            if self._pwm_written:
                self.registers[MODE1] &= ~MODE1_RESTART
            for channel in range(CHANNELS):
                on, off, full_on, full_off = self.channel_counts(channel)
                if on == off and not (full_on or full_off) and self._pwm_written:
                    self.errors.append(f"channel {channel}: ON = OFF = {on}")
            self._outputs = self._widths()
            if self.bus_clock_hz:  # the bytes' time on the wire
                time.sleep(max(0.0, now + (9 * wire_bytes + 2) / self.bus_clock_hz - self._clock()))
            stop = self._clock()
            if written:
                self.log.append(Transaction(stop, tuple(written), self._outputs))
            self._changed.notify_all()
            return reads

    def i2c_rdwr(self, *messages: i2c_msg) -> None:
        """smbus2's combined transaction: its read messages get the data read."""
        parts = [
            (m.addr, bool(m.flags & I2C_M_RD), m.len if m.flags & I2C_M_RD else bytes(m))
            for m in messages
        ]
        reads = iter(self._transaction(parts))
        for m in messages:
            if m.flags & I2C_M_RD:
                data = next(reads)
                for k, value in enumerate(data):
                    m.buf[k] = bytes((value,))

    def write_byte_data(self, i2c_addr: int, register: int, value: int, force=None) -> None:
        self._transaction([(i2c_addr, False, bytes((register, value)))])

    def write_i2c_block_data(self, i2c_addr: int, register: int, data, force=None) -> None:
        if len(data) > 32:
            raise ValueError("Data length cannot exceed 32 bytes")  # as smbus2 does
        self._transaction([(i2c_addr, False, bytes((register, *data)))])

    def read_byte_data(self, i2c_addr: int, register: int, force=None) -> int:
        reads = self._transaction([(i2c_addr, False, bytes((register,))), (i2c_addr, True, 1)])
        return reads[0][0]

    def close(self) -> None:
        self.closed = True

    # --- the log ------------------------------------------------------------------------------

    def frames(self, channels: Iterable[int]) -> list[Transaction]:
        """The logged transactions that drive every one of ``channels``."""
        wanted = tuple(channels)
        return [
            t
            for t in list(self.log)
            if t.wrote_leds and all(t.widths_us[c] is not None for c in wanted)
        ]
