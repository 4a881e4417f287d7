"""No stall in a real ``trotter upload``: every frame of a 2-cycle upload over a pty comes on
time, in each protocol, and nothing is imported once the first frame is out.

An import in the main thread after the stream started (tqdm and numpy.ma, once) held the GIL
for 0.1-0.2 s: frames 4 to 5 arrived 167 ms apart instead of 50. Here the command runs as a
user runs it (a child process, its stdout and stderr a terminal so the progress bar draws,
real-time priority as the CLI asks) to a decoding emulator whose reader runs real-time too, so
what it sees is the stream, not its own scheduling. A stall is judged twice: on the wire, each
frame's arrival against the one before, and on the send side, by the streamer's own lateness
(the largest, from the command's timing line), which no load outside the process moves once
the stream thread runs real-time.
"""

from __future__ import annotations

import contextlib
import gc
import os
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from app.servo.calibration import default_lx16a_servo_map, default_servo_map
from app.servo.protocols import PROTOCOLS
from tests.support.servo_emulator import PtyEmulator
from tests.support.stream_imports import CHILD, REPORT_ENV, check_report, read_report
from tests.unit.cli.test_progress import on_a_terminal

STALL_S = 0.010
INTERVAL_S = 0.050  # the default plan: 20 keyframes over a 1 s period
CYCLES = 2
TIMING = re.compile(r"timing \((?P<priority>[a-z-]+) priority\): .* max (?P<max>[\d.]+) ms;")


def upload_on_a_terminal(
    protocol: str, port: str, report: Path | None, cycles: int = CYCLES
) -> tuple[int, str]:
    """``trotter upload``, a pty as its stdout and stderr; under the import guard when given
    a ``report`` file."""
    args = ("upload", "--backend", protocol, "--port", port, "--cycles", str(cycles))
    if report is None:
        return on_a_terminal(*args)
    return on_a_terminal(*args, trotter=CHILD, env={**os.environ, REPORT_ENV: str(report)})


@contextlib.contextmanager
def no_collections() -> Iterator[None]:
    """No garbage collection in this process while the emulator reads: a collection holds the
    GIL, which its reader needs to note each frame's arrival, and a full one takes ~60 ms in a
    test worker with the app, viser and mujoco loaded (once a 14 ms gap between two frames
    that the upload sent on time). The upload, in its own process, is not touched."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


@pytest.mark.parametrize("protocol", sorted(PROTOCOLS))
def test_no_frame_of_an_upload_is_held_up_in_any_protocol(protocol, tmp_path, realtime_permitted):
    if not realtime_permitted:
        pytest.skip("needs real-time scheduling, to tell a stall of ours from the machine's load")
    servo_map = default_lx16a_servo_map() if protocol == "lx16a" else default_servo_map()
    report = tmp_path / "imports.json"
    with no_collections(), PtyEmulator(protocol, servo_map.channels, realtime=True) as emulator:
        code, seen = upload_on_a_terminal(protocol, emulator.path, report)
        assert code == 0, seen
        frames = CYCLES * 20
        assert emulator.wait_frames(frames, 10), seen
        arrivals = np.array([frame.time_s for frame in emulator.frames])
        assert emulator.decoder.errors == [] and emulator.realtime_granted
    assert f"sent {frames} frames of {frames}" in seen and "frame/s" in seen  # the bar drew
    check_report(read_report(report))  # nothing imported once the first frame was out

    timing = TIMING.search(seen)
    assert timing is not None, seen
    assert timing["priority"] == "real-time", seen
    assert float(timing["max"]) < STALL_S * 1e3, f"a frame left late: {timing[0]}"
    spacing = np.diff(arrivals)
    worst = int(np.argmax(np.abs(spacing - INTERVAL_S)))
    assert abs(spacing[worst] - INTERVAL_S) < STALL_S, (
        f"frames {worst} to {worst + 1} arrived {spacing[worst] * 1e3:.1f} ms apart, "
        f"not {INTERVAL_S * 1e3:.0f}: {np.round(spacing * 1e3, 1).tolist()}"
    )
