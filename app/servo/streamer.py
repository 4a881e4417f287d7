"""Streaming validated keyframes to a backend on an absolute monotonic schedule.

The paper (section 5) sends one keyframe every period / keyframes. Here frame k of the run is
due at ``t0 + k * interval`` on ``time.monotonic()``: the deadline advances by the interval
whatever the send took, so delays never pile up. A frame late by more than one interval
re-anchors the schedule at now instead of bursting to catch up.

Threading: one background thread per stream. ``stop()`` may be called from any thread; it
sets an Event that the thread waits on between frames, so streaming ends within one keyframe
interval (plus at most one frame's write). All writes to the backend (stream frames, poses,
relax) go through one lock, so they never interleave mid-frame. A device error during a write
(``SerialException``, write timeout, ``OSError``) ends the thread with state ERROR and the
error text, and closes the backend so that it can be opened again.

Real-time priority (``realtime=True``; the CLI and the designer ask for it by default): on
Linux the stream thread runs under SCHED_FIFO (``app.core.realtime``), which keeps its wake-ups on
time when other programs load the CPUs; without the privilege it stays at normal priority
(``StreamStatus.realtime`` says which). The thread sleeps between frames, so it never starves
the machine; it still needs the GIL, so other busy Python threads in the process can delay it
by up to ``sys.getswitchinterval()``.
"""

from __future__ import annotations

import functools
import itertools
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from enum import Enum

import numpy as np
import serial

from app.core.errors import TrotterError
from app.core.realtime import ask_for_realtime
from app.servo.backends import Backend
from app.servo.calibration import JOINT_NAMES, PlanRefusedError, PulseFrames
from app.servo.protocols import Protocol, ProtocolError

# Percentiles are over the most recent frames (a long run would otherwise grow without bound).
LATENESS_WINDOW = 100_000
DEVICE_ERRORS = (serial.SerialException, OSError)
# A live stream computes each frame this long before its deadline, then waits for the deadline.
SOURCE_LEAD_S = 0.002

# A live stream's next validated one-frame table, or None to end the stream (DONE).
FrameSource = Callable[[], "PulseFrames | None"]


class StreamState(str, Enum):
    IDLE = "idle"
    STREAMING = "streaming"
    STOPPED = "stopped"
    ERROR = "error"
    DONE = "done"


class StreamError(TrotterError, RuntimeError):
    """An operation the streamer cannot do now (not connected, already streaming)."""


@dataclass(frozen=True)
class TimingStats:
    """How well the frames kept to their schedule (all in seconds).

    Lateness is a frame's write start minus its deadline. Drift is the last frame's write
    start minus where the original schedule (``t0 + k * interval``) put it, so it includes any
    re-anchoring.
    """

    frames: int
    interval_s: float
    lateness_p50_s: float
    lateness_p99_s: float
    lateness_max_s: float
    drift_s: float
    reanchors: int
    write_max_s: float
    elapsed_s: float

    def summary(self) -> str:
        return (
            f"lateness p50 {self.lateness_p50_s * 1e3:.3f} ms, "
            f"p99 {self.lateness_p99_s * 1e3:.3f} ms, max {self.lateness_max_s * 1e3:.3f} ms; "
            f"drift {self.drift_s * 1e3:+.3f} ms over {self.elapsed_s:.3f} s; "
            f"{self.reanchors} re-anchors; longest write {self.write_max_s * 1e3:.3f} ms"
        )

    def to_dict(self) -> dict:
        return asdict(self)


def timing_stats(
    lateness_s: np.ndarray,
    write_s: np.ndarray,
    drift_s: float,
    elapsed_s: float,
    interval_s: float,
    reanchors: int = 0,
    frames: int | None = None,
    lateness_max_s: float | None = None,
) -> TimingStats:
    late = np.asarray(lateness_s, dtype=float)
    writes = np.asarray(write_s, dtype=float)
    empty = late.size == 0
    return TimingStats(
        frames=int(late.size if frames is None else frames),
        interval_s=interval_s,
        lateness_p50_s=0.0 if empty else float(np.percentile(late, 50)),
        lateness_p99_s=0.0 if empty else float(np.percentile(late, 99)),
        lateness_max_s=(0.0 if empty else float(late.max()))
        if lateness_max_s is None
        else lateness_max_s,
        drift_s=drift_s,
        reanchors=reanchors,
        write_max_s=0.0 if writes.size == 0 else float(writes.max()),
        elapsed_s=elapsed_s,
    )


@dataclass(frozen=True)
class StreamStatus:
    """A snapshot for the UI: poll it (e.g. at 10 Hz) from any thread."""

    state: StreamState
    frames_sent: int
    frames_total: int | None  # None: until stopped
    cycle_frames: int
    stats: TimingStats | None
    error: str | None
    stop_latency_s: float | None  # stop() call to the end of the last write
    relaxed: bool
    realtime: bool = False  # the stream thread got real-time scheduling

    @property
    def progress(self) -> float | None:
        """Fraction of the frames sent, or None for an endless stream."""
        if not self.frames_total:
            return None
        return self.frames_sent / self.frames_total

    @property
    def current_frame(self) -> int | None:
        """Index in the cycle of the keyframe sent last (None before the first)."""
        if not self.frames_sent or not self.cycle_frames:
            return None
        return (self.frames_sent - 1) % self.cycle_frames

    @property
    def cycles_sent(self) -> float:
        return self.frames_sent / self.cycle_frames if self.cycle_frames else 0.0

    def to_dict(self) -> dict:
        return {
            "state": self.state.value,
            "frames_sent": self.frames_sent,
            "frames_total": self.frames_total,
            "cycle_frames": self.cycle_frames,
            "progress": self.progress,
            "current_frame": self.current_frame,
            "stats": None if self.stats is None else self.stats.to_dict(),
            "error": self.error,
            "stop_latency_s": self.stop_latency_s,
            "relaxed": self.relaxed,
            "realtime": self.realtime,
        }


def _refusal(exc: ProtocolError, channels: tuple[int, ...], frame: int | None) -> PlanRefusedError:
    joint = JOINT_NAMES[channels.index(exc.channel)] if exc.channel in channels else None
    where = "pose" if frame is None else f"frame {frame}"
    named = f", joint {joint}" if joint else ""
    return PlanRefusedError(f"refused before sending: {where}{named}: {exc}", frame, joint)


def encode_all(frames: PulseFrames, protocol: Protocol, move_time_s: float) -> list[bytes]:
    """Encode every frame up front, so a value the protocol cannot carry, or one its
    resolution rounds out of the calibration, refuses the whole upload before the first byte
    (and the timed loop only writes)."""
    channels = frames.channels
    protocol.check_output(frames.pulses_us, frames.servo_map, frames.times_s, frames.frames == 1)
    encoded = []
    for k, row in enumerate(frames.pulses_us.tolist()):
        try:
            encoded.append(protocol.encode_frame(channels, row, move_time_s))
        except ProtocolError as exc:
            raise _refusal(exc, channels, k if frames.frames > 1 else None) from None
    return encoded


@functools.cache
def _load_what_status_uses() -> None:
    """Run ``status``'s statistics once before any stream: numpy's first percentile imports
    numpy.ma (0.1 s), which, once a stream runs, would hold the GIL and stall its frames."""
    timing_stats(np.zeros(2), np.zeros(2), 0.0, 0.0, 1.0).to_dict()


class Streamer:
    """Plays ``PulseFrames`` on a backend through a protocol; see the module docstring."""

    def __init__(self, backend: Backend, protocol: Protocol, realtime: bool = False):
        self.backend = backend
        self.protocol = protocol
        self.realtime = realtime
        self._realtime_granted = False
        self._lock = threading.Lock()  # guards the fields below
        self._write_lock = threading.Lock()  # one writer on the backend at a time
        self._thread: threading.Thread | None = None
        # Set when the stream thread has finished everything (relax included). Liveness is
        # read from this, not from Thread.join/is_alive: a KeyboardInterrupt landing in
        # Thread.join leaves is_alive() wrong on Python 3.11.
        self._finished = threading.Event()
        self._finished.set()
        self._stop = threading.Event()
        self._state = StreamState.IDLE
        self._error: str | None = None
        self._sent = 0
        self._total: int | None = 0
        self._cycle_frames = 0
        self._interval_s = 0.0
        # Ring buffers of the last LATENESS_WINDOW frames: status() copies them under the lock
        # (a memcpy) and computes percentiles outside it, so polling never delays a frame.
        self._lateness = np.zeros(LATENESS_WINDOW)
        self._writes = np.zeros(LATENESS_WINDOW)
        self._late_max = 0.0
        self._drift = 0.0
        self._elapsed = 0.0
        self._reanchors = 0
        self._stop_requested_at: float | None = None
        self._stop_latency: float | None = None
        self._relax_on_stop = False
        self._relaxed = False
        self._channels: tuple[int, ...] | None = None  # of the last stream or pose
        self._source: FrameSource | None = None  # the live stream's source (None: a table)

    # --- queries ------------------------------------------------------------------------------

    @staticmethod
    def idle_status() -> StreamStatus:
        """The status of a streamer that has not streamed yet."""
        return StreamStatus(StreamState.IDLE, 0, 0, 0, None, None, None, False)

    @property
    def is_streaming(self) -> bool:
        return not self._finished.is_set()

    @property
    def source(self) -> FrameSource | None:
        """The source of the live stream running now (``start_source``), else None."""
        return self._source if self.is_streaming else None

    @property
    def frames_sent(self) -> int:
        """Frames written so far: for a progress bar, without ``status``'s timing statistics."""
        return self._sent

    def status(self) -> StreamStatus:
        with self._lock:
            sent = self._sent
            kept = min(sent, LATENESS_WINDOW)
            lateness, writes = self._lateness[:kept].copy(), self._writes[:kept].copy()
            late_max, drift, elapsed = self._late_max, self._drift, self._elapsed
            interval, reanchors = self._interval_s, self._reanchors
            snapshot = StreamStatus(
                state=self._state,
                frames_sent=sent,
                frames_total=self._total,
                cycle_frames=self._cycle_frames,
                stats=None,
                error=self._error,
                stop_latency_s=self._stop_latency,
                relaxed=self._relaxed,
                realtime=self._realtime_granted,
            )
        stats = None
        if sent:
            stats = timing_stats(
                lateness,
                writes,
                drift,
                elapsed,
                interval,
                reanchors,
                frames=sent,
                lateness_max_s=late_max,
            )
        return replace(snapshot, stats=stats)

    # --- streaming ----------------------------------------------------------------------------

    def start(self, frames: PulseFrames, cycles: int | None = 1) -> None:
        """Send ``frames`` ``cycles`` times (None: until ``stop()``) in a background thread."""
        if cycles is not None and cycles < 1:
            raise StreamError(f"cycles must be at least 1, not {cycles}")
        if not isinstance(frames, PulseFrames):
            raise TypeError("start() takes validated PulseFrames (see validate_plan)")
        encoded = encode_all(frames, self.protocol, frames.interval_s)
        frame_bytes = itertools.cycle(encoded)
        total = None if cycles is None else cycles * frames.frames
        self._launch(
            lambda: next(frame_bytes), frames.interval_s, total, frames.frames, frames.channels, 0.0
        )
        self._source = None

    def start_source(
        self, source: FrameSource, interval_s: float, channels: tuple[int, ...]
    ) -> None:
        """Stream live: every ``interval_s``, on the same absolute schedule as ``start``, send
        the frame ``source()`` returns (a validated one-frame ``PulseFrames``, asked for
        ``SOURCE_LEAD_S`` before its deadline) until it returns None or ``stop()``. A
        ``PlanRefusedError`` from the source (or a pulse its protocol cannot carry) ends the
        stream (STOPPED, the refusal as the error, the link left open) before that frame."""
        if not (interval_s > 0):
            raise StreamError(f"interval must be positive, not {interval_s}")

        def next_bytes() -> bytes | None:
            frame = source()
            if frame is None:
                return None
            if not isinstance(frame, PulseFrames) or frame.frames != 1:
                raise TypeError("a frame source returns validated one-frame PulseFrames")
            (data,) = encode_all(frame, self.protocol, interval_s)
            return data

        with self._lock:
            self._source = source
        try:
            self._launch(
                next_bytes, interval_s, None, 1, channels, min(SOURCE_LEAD_S, interval_s / 4)
            )
        except StreamError:
            with self._lock:
                self._source = None
            raise

    def _launch(
        self,
        next_bytes: Callable[[], bytes | None],
        interval_s: float,
        total: int | None,
        cycle_frames: int,
        channels: tuple[int, ...],
        lead_s: float,
    ) -> None:
        _load_what_status_uses()
        with self._lock:
            if self.is_streaming:
                raise StreamError("already streaming: stop first")
            if not self.backend.is_open:
                raise StreamError("not connected")
            self._stop = threading.Event()
            self._finished = threading.Event()
            self._state = StreamState.STREAMING
            self._error = None
            self._sent = 0
            self._total = total
            self._cycle_frames = cycle_frames
            self._interval_s = interval_s
            self._late_max = self._drift = self._elapsed = 0.0
            self._reanchors = 0
            self._stop_requested_at = self._stop_latency = None
            self._relax_on_stop = False
            self._relaxed = False
            self._channels = channels
            self._realtime_granted = False
            self._thread = threading.Thread(
                target=self._run,
                args=(next_bytes, interval_s, total, lead_s, self._stop, self._finished),
                name="trotter-servo-stream",
                daemon=True,
            )
            self._thread.start()

    def _run(
        self,
        next_bytes: Callable[[], bytes | None],
        interval: float,
        total: int | None,
        lead_s: float,
        stop: threading.Event,
        finished: threading.Event,
    ) -> None:
        try:
            granted = self.realtime and ask_for_realtime()
            with self._lock:
                self._realtime_granted = granted
            self._stream(next_bytes, interval, total, lead_s, stop)
        finally:
            finished.set()

    def _stream(
        self,
        next_bytes: Callable[[], bytes | None],
        interval: float,
        total: int | None,
        lead_s: float,
        stop: threading.Event,
    ) -> None:
        clock = time.monotonic
        indices = range(total) if total is not None else itertools.count()
        t0 = clock()
        deadline = t0
        state = StreamState.DONE
        try:
            for k in indices:
                data: bytes | None = None
                if lead_s > 0:  # a live frame: computed just before its deadline
                    delay = deadline - lead_s - clock()
                    if delay > 0 and stop.wait(delay):
                        break
                    if stop.is_set():
                        break
                    try:
                        data = next_bytes()
                    except (PlanRefusedError, ProtocolError) as exc:
                        self._refused(str(exc))
                        return
                    if data is None:
                        break
                delay = deadline - clock()
                if delay > 0 and stop.wait(delay):
                    break
                if stop.is_set():
                    break
                begin = clock()
                late = begin - deadline
                reanchored = late > interval
                if reanchored:
                    deadline = begin
                if data is None:
                    data = next_bytes()
                    assert data is not None  # a fixed table always has a next frame
                with self._write_lock:
                    self.backend.write(data)
                end = clock()
                with self._lock:
                    slot = self._sent % LATENESS_WINDOW
                    self._lateness[slot] = late
                    self._writes[slot] = end - begin
                    self._sent += 1
                    self._late_max = max(self._late_max, late)
                    self._drift = begin - (t0 + k * interval)
                    self._elapsed = begin - t0
                    self._reanchors += reanchored
                deadline += interval
        except DEVICE_ERRORS as exc:
            self._fail(f"device error after {self._sent} frames: {exc}")
            return
        except Exception as exc:  # anything else must not leave a silent dead thread
            self._fail(f"streaming failed after {self._sent} frames: {type(exc).__name__}: {exc}")
            return
        ended = clock()
        if stop.is_set():
            state = StreamState.STOPPED
            with self._lock:
                requested = self._stop_requested_at
                relax = self._relax_on_stop
                self._stop_latency = None if requested is None else ended - requested
            if relax and self._channels is not None:
                try:
                    self._write_relax(self._channels)
                except DEVICE_ERRORS as exc:
                    self._fail(f"device error while relaxing: {exc}")
                    return
        with self._lock:
            self._state = state

    def _refused(self, message: str) -> None:
        """A live frame was refused before sending: the stream ends, the link stays open."""
        with self._lock:
            self._state = StreamState.STOPPED
            self._error = message

    def _fail(self, message: str) -> None:
        with self._lock:
            self._state = StreamState.ERROR
            self._error = message
        self.backend.close()

    def _write_relax(self, channels: tuple[int, ...]) -> None:
        data = self.protocol.encode_relax(channels)
        with self._write_lock:
            self.backend.write(data)
        with self._lock:
            self._relaxed = True

    def stop(self, relax: bool = False, timeout_s: float | None = 5.0) -> StreamStatus:
        """Emergency stop from any thread: ends streaming within one keyframe interval, then
        relaxes the servos if asked (always, for a protocol that ``stop_releases``). Returns
        the final status."""
        relax = relax or self.protocol.stop_releases
        with self._lock:
            thread, finished = self._thread, self._finished
            self._stop_requested_at = time.monotonic()
            self._relax_on_stop = relax
            self._stop.set()
        if thread is not threading.current_thread():
            finished.wait(timeout_s)
        if relax and finished.is_set():
            with self._lock:
                relaxed, channels = self._relaxed, self._channels
            if not relaxed and self.backend.is_open and channels is not None:
                try:
                    self._write_relax(channels)
                except DEVICE_ERRORS as exc:
                    self._fail(f"device error while relaxing: {exc}")
        return self.status()

    def wait(self, timeout_s: float | None = None) -> StreamStatus:
        """Block until the stream ends (or ``timeout_s`` passes); returns the status."""
        self._finished.wait(timeout_s)
        return self.status()

    def wait_ended(self, timeout_s: float | None = None) -> bool:
        """Block until the stream ends (or ``timeout_s`` passes); whether it has, without
        ``status``'s statistics (a progress loop need not sort the lateness at every turn)."""
        return self._finished.wait(timeout_s)

    # --- single poses -------------------------------------------------------------------------

    def send_pose(self, pose: PulseFrames, move_time_s: float = 0.5) -> None:
        """Send one validated pose (a one-frame ``PulseFrames``), moving over ``move_time_s``
        where the protocol can. Refused while streaming. Device errors propagate."""
        if not isinstance(pose, PulseFrames) or pose.frames != 1:
            raise TypeError("send_pose() takes a validated one-frame PulseFrames")
        (data,) = encode_all(pose, self.protocol, move_time_s)
        self._guarded_write(data, pose.channels)

    def relax(self, channels: tuple[int, ...]) -> None:
        """Stop driving ``channels`` now (refused while streaming: use ``stop(relax=True)``)."""
        self._guarded_write(self.protocol.encode_relax(channels), channels, relax=True)

    def _guarded_write(self, data: bytes, channels: tuple[int, ...], relax: bool = False) -> None:
        if self.is_streaming:
            raise StreamError("streaming: stop first")
        if not self.backend.is_open:
            raise StreamError("not connected")
        try:
            with self._write_lock:
                self.backend.write(data)
        except DEVICE_ERRORS as exc:
            self._fail(f"device error: {exc}")
            raise StreamError(f"device error: {exc}") from None
        with self._lock:
            self._relaxed = relax
            self._channels = channels
