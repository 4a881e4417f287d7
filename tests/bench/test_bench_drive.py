"""Drive benchmark: a command change to the first changed keyframe on the wire, over a real pty
to the decoding SSC-32 emulator, next to the plain upload path measured in the same run.

Run: ``uv run pytest tests/bench --bench -s -k drive``

- Drive: the robot walks one command steadily (its keyframes repeat every cycle), then the
  command changes at a random moment; the latency is from ``set_command`` to the arrival of
  the first keyframe that differs from the one a cycle before. Target: p95 under one keyframe
  interval + 5 ms. Also: the largest pulse step at the change against what the servo can move
  in one interval.
- Baseline, the upload path: the same change made as before live driving, stop the stream,
  change the gait, upload again; its latency is to the new plan's first keyframe on the wire,
  and its largest step is the jump to the new plan's first keyframe.
"""

from __future__ import annotations

import os
import random
import time

import numpy as np

from app.model.robot import default_robot
from app.planning.drive_planner import DriveCommand
from app.runtime.session import Session
from app.servo.controller import ServoController
from tests.bench.report import percentile_ms, report
from tests.support.servo_emulator import PtyEmulator

TRIALS = 30
SETTLE_S = 1.4  # one cycle (1 s) plus the ramp between the two commands, and some
COMMANDS = (
    DriveCommand(forward_mps=0.1),
    DriveCommand(forward_mps=0.06, yaw_rate_rad_s=0.3),
)
CHANGED_US = 1.5  # pulses are whole µs: a change of 2 or more is a changed keyframe


def _session(emulator: PtyEmulator) -> Session:
    robot = default_robot()
    servo = ServoController(robot, realtime=True)
    session = Session(robot, servo=servo)
    servo.connect("ssc32", emulator.path)
    return session


def _pulses(emulator: PtyEmulator, start: int = 0) -> np.ndarray:
    return np.array([[f.pulses_us[c] for c in range(12)] for f in emulator.frames[start:]])


def _drive_trials(emulator: PtyEmulator, session: Session) -> tuple[list[float], float]:
    cycle = session.params.keyframes
    interval = session.params.keyframe_interval_s
    drive = session.drive
    drive.set_command(COMMANDS[0])
    drive.start()
    latencies, steps = [], []
    rng = random.Random(0)
    for trial in range(TRIALS):
        deadline = time.monotonic() + SETTLE_S + rng.uniform(0.0, interval)
        while time.monotonic() < deadline:
            drive.touch()
            time.sleep(0.05)
        before = len(emulator.frames)
        asked = time.monotonic()
        drive.set_command(COMMANDS[(trial + 1) % 2])
        assert emulator.wait_frames(before + 4, timeout_s=5)
        frames = emulator.frames
        pulses = _pulses(emulator)
        for i in range(max(before - 1, cycle), len(frames)):
            if frames[i].time_s < asked:
                continue
            if np.abs(pulses[i] - pulses[i - cycle]).max() >= CHANGED_US:
                latencies.append(frames[i].time_s - asked)
                steps.append(np.abs(pulses[i] - pulses[i - 1]).max())
                break
        else:
            raise AssertionError(f"trial {trial}: no changed keyframe")
    drive.stop()
    session.servo.wait(10)
    return latencies, float(max(steps))


def _upload_trials(emulator: PtyEmulator, session: Session) -> tuple[list[float], float]:
    strides = (
        {"stride_m": 0.1, "yaw_rate_rad_s": 0.0},
        {"stride_m": 0.06, "yaw_rate_rad_s": 0.3},
    )
    session.update(**strides[0])
    session.upload(None)
    latencies, steps = [], []
    rng = random.Random(0)
    interval = session.params.keyframe_interval_s
    for trial in range(TRIALS):
        time.sleep(SETTLE_S + rng.uniform(0.0, interval))
        asked = time.monotonic()
        session.stop()
        session.update(**strides[(trial + 1) % 2])
        first = len(emulator.frames)
        session.upload(None)
        assert emulator.wait_frames(first + 1, timeout_s=5)
        latencies.append(emulator.frames[first].time_s - asked)
        pulses = _pulses(emulator, first - 1)
        steps.append(np.abs(pulses[1] - pulses[0]).max())
    session.stop()
    return latencies, float(max(steps))


def test_bench_drive_command_to_wire_against_the_upload_path():
    with PtyEmulator("ssc32", range(12), realtime=True) as emulator:
        session = _session(emulator)
        try:
            interval = session.params.keyframe_interval_s
            servo_map = session.servo.servo_map
            top_step_us = float(
                np.max(np.abs(servo_map.gain_us_per_rad))
                * session.robot.max_joint_speed_rad_s
                * interval
            )
            drive, drive_step = _drive_trials(emulator, session)
            upload, upload_step = _upload_trials(emulator, session)
            realtime = session.servo.status().stream.realtime
        finally:
            session.servo.disconnect()
    one, five, _ = os.getloadavg()
    target_ms = (interval + 0.005) * 1e3
    rows = [
        ("drive: command -> first changed keyframe, p50", percentile_ms(drive, 50), "ms", ""),
        (
            "drive: command -> first changed keyframe, p95",
            percentile_ms(drive, 95),
            "ms",
            f"< {target_ms:.0f} (interval + 5 ms)",
        ),
        ("drive: ... max", percentile_ms(drive, 100), "ms", ""),
        (
            "drive: largest pulse step at a change",
            drive_step,
            "us",
            f"<= {top_step_us:.0f} (servo speed x interval)",
        ),
        (
            "upload path: stop, re-plan, upload -> first keyframe, p50",
            percentile_ms(upload, 50),
            "ms",
            "baseline",
        ),
        ("upload path: ... p95", percentile_ms(upload, 95), "ms", "baseline"),
        ("upload path: largest pulse step at a change", upload_step, "us", "baseline"),
        ("keyframe interval", interval * 1e3, "ms", ""),
        ("stream real-time", float(realtime), "", ""),
        ("load average (1 min, 5 min)", one, f"/{five:.2f}", f"on {os.cpu_count()} CPUs"),
    ]
    report("drive", rows)
    print("  drive latencies (ms):", sorted(round(x * 1e3, 1) for x in drive))
    assert percentile_ms(drive, 95) < target_ms
    assert drive_step <= top_step_us + 1.0
