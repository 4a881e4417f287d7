"""A device that blocks once for about three keyframe intervals: the streamer re-anchors its
schedule instead of sending the missed frames back to back.

The backend is a real ``SerialBackend`` on a pseudo-terminal with a pty emulator at the far end;
the subclass only holds one write for three intervals, as a device holding off its input would,
and notes when each write began. Timing bounds are functional (a burst is frames a fraction of
a millisecond apart; the schedule is tens of milliseconds), not speed measurements.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from app.planning.gait import plan
from app.servo.backends import SerialBackend
from app.servo.calibration import PulseFrames, default_servo_map, validate_plan
from app.servo.protocols import get_protocol
from app.servo.streamer import Streamer, StreamState
from tests.support.servo_emulator import PtyEmulator

INTERVAL_S = 0.05
STALL_S = 3 * INTERVAL_S
STALLED_WRITE = 10  # the 0-based index of the write that blocks
FRAMES = 30


class StallOnceBackend(SerialBackend):
    """A serial port whose ``STALLED_WRITE``-th write blocks for ``STALL_S`` before going out."""

    def __init__(self, port: str) -> None:
        super().__init__(port, 115200)
        self.write_starts_s: list[float] = []

    def write(self, data: bytes) -> None:
        self.write_starts_s.append(time.monotonic())
        if len(self.write_starts_s) == STALLED_WRITE + 1:
            time.sleep(STALL_S)
        super().write(data)


def test_a_write_blocked_for_three_intervals_re_anchors_without_a_burst():
    servo_map = default_servo_map()
    frames = PulseFrames(validate_plan(plan(), servo_map).pulses_us, INTERVAL_S, servo_map)
    cycles = -(-FRAMES // frames.frames)
    with PtyEmulator("ssc32", frames.channels) as emulator:
        backend = StallOnceBackend(emulator.path)
        backend.open()
        # Real-time where permitted (as the CLI and the designer run it), so that a busy
        # machine does not add late wake-ups of its own to the one stall under test.
        streamer = Streamer(backend, get_protocol("ssc32"), realtime=True)
        streamer.start(frames, cycles)
        status = streamer.wait(30)
        assert emulator.wait_frames(status.frames_sent)
        received = len(emulator.frames)
        backend.close()
    assert status.state is StreamState.DONE
    assert received == status.frames_sent == cycles * frames.frames
    assert status.stats is not None
    assert status.stats.reanchors >= 1

    starts = np.array(backend.write_starts_s)
    gaps = np.diff(starts)
    # The stalled write held the next frame back by the stall...
    assert gaps[STALLED_WRITE] >= STALL_S - 0.005
    after = gaps[STALLED_WRITE + 1 :]
    # ...and the frames after it kept the interval: no catch-up burst of back-to-back frames.
    assert after.min() > 0.25 * INTERVAL_S, np.round(after * 1e3, 2)
    assert after.mean() == pytest.approx(INTERVAL_S, rel=0.15)
    # The whole schedule moved on by the two intervals the stall cost (it had one anyway).
    assert status.stats.drift_s == pytest.approx(STALL_S - INTERVAL_S, abs=0.5 * INTERVAL_S)
