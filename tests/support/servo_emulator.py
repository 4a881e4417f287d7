"""A servo controller at the far end of a real pseudo-terminal, for tests and benchmarks.

pyserial opens the slave (by its ``os.ttyname``, or a symlink to it, as udev makes for USB
adapters); a thread reads the master, decodes the bytes with the protocol's decoder and
records every complete frame (all the expected channels commanded) with its arrival time.
Closing the master is an unplug.
"""

from __future__ import annotations

import contextlib
import os
import pty
import select
import threading
import time
import tty
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from app.servo.protocols import Protocol, Relax, Targets, get_protocol


@dataclass(frozen=True)
class Frame:
    time_s: float
    pulses_us: dict[int, float]
    move_time_ms: int | None


@dataclass(frozen=True)
class Relaxed:
    time_s: float
    channels: tuple[int, ...] | None


class WaitsOnState:
    """``wait_for``: an emulator whose ``_changed`` condition is notified at each change."""

    _changed: threading.Condition

    def wait_for(self, predicate, timeout_s: float = 5.0) -> bool:
        """Wait until ``predicate(self)`` holds (checked whenever the device state changes)."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while not predicate(self):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._changed.wait(min(remaining, 0.05))
            return True


class PtyEmulator(WaitsOnState):
    def __init__(
        self,
        protocol: Protocol | str,
        channels: Sequence[int],
        link: Path | None = None,
        decode_live: bool = True,
        realtime: bool = False,
    ):
        self.protocol = get_protocol(protocol) if isinstance(protocol, str) else protocol
        self.channels = frozenset(channels)
        self.master, self.slave = pty.openpty()
        tty.setraw(self.slave)
        self.device = os.ttyname(self.slave)
        self.link = link
        if link is not None:
            with contextlib.suppress(FileNotFoundError):
                link.unlink()
            link.symlink_to(self.device)
        self.path = str(link) if link is not None else self.device
        self.decoder = self.protocol.decoder()
        # decode_live=False only drains and keeps the bytes (decode_now() decodes them), so a
        # throughput benchmark does not pay for decoding in its own process.
        self.decode_live = decode_live
        # realtime: the reader asks for SCHED_FIFO (Linux, root), so that in a benchmark on a
        # loaded machine the device end measures the stream, not its own scheduling.
        self.realtime = realtime
        self.realtime_granted = False
        self._raw = bytearray()
        self.frames: list[Frame] = []
        self.relaxes: list[Relaxed] = []
        self.bytes_received = 0
        self.first_byte_s: float | None = None
        self._pending: dict[int, float] = {}
        self._pending_time: int | None = None
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._reading = threading.Event()
        self._reading.set()
        self._quit = threading.Event()
        self._master_open = True
        self._thread = threading.Thread(target=self._read_loop, daemon=True)
        self._thread.start()

    # --- the reader ---------------------------------------------------------------------------

    def _read_loop(self) -> None:
        if self.realtime:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
                self.realtime_granted = True
            except (AttributeError, OSError):
                pass
        while not self._quit.is_set():
            if not self._reading.is_set():
                self._quit.wait(0.005)
                continue
            try:
                ready, _, _ = select.select([self.master], [], [], 0.02)
                if not ready:
                    continue
                data = os.read(self.master, 65536)
            except OSError:  # master closed (unplugged) or slave gone
                return
            now = time.monotonic()
            if not data:
                return
            with self._changed:
                if self.first_byte_s is None:
                    self.first_byte_s = now
                self.bytes_received += len(data)
                if self.decode_live:
                    for command in self.decoder.feed(data):
                        self._record(command, now)
                else:
                    self._raw += data
                self._changed.notify_all()

    def _record(self, command: Targets | Relax, now: float) -> None:
        if isinstance(command, Relax):
            self.relaxes.append(Relaxed(now, command.channels))
            return
        self._pending.update(command.pulses_us)
        if command.move_time_ms is not None:
            self._pending_time = command.move_time_ms
        if self.channels <= self._pending.keys():
            self.frames.append(Frame(now, dict(self._pending), self._pending_time))
            self._pending = {}
            self._pending_time = None

    def decode_now(self) -> None:
        """Decode what a ``decode_live=False`` emulator has kept (frame times are all now)."""
        with self._changed:
            data, self._raw = bytes(self._raw), bytearray()
            now = time.monotonic()
            for command in self.decoder.feed(data):
                self._record(command, now)

    # --- controls -----------------------------------------------------------------------------

    def wait_frames(self, count: int, timeout_s: float = 5.0) -> bool:
        return self.wait_for(lambda emu: len(emu.frames) >= count, timeout_s)

    def stall(self) -> None:
        """Stop reading, as a device that no longer drains its input."""
        self._reading.clear()

    def unplug(self) -> None:
        """Close the master: the slave's writes now fail with EIO."""
        self._quit.set()
        self._thread.join(1.0)
        if self._master_open:
            os.close(self.master)
            self._master_open = False

    def close(self) -> None:
        self.unplug()
        with contextlib.suppress(OSError):
            os.close(self.slave)
        if self.link is not None:
            with contextlib.suppress(FileNotFoundError):
                self.link.unlink()

    def __enter__(self) -> PtyEmulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
