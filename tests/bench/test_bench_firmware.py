"""Frame timing of the Arduino + PCA9685 firmware in simavr, next to the SSC-32 pty stream of
the same plan, in the same run.

Run: ``uv run pytest tests/bench/test_bench_firmware.py --bench -s``

1. Stand-alone (the plan baked in, Timer1 keeps the interval): every keyframe interval at the
   simulated chip, in simulated time, over 50 cycles; and how fast the simulation runs.
   Target: every interval within 0.5 %.
2. Live: the streamer (as `trotter upload --backend ssc32` runs it, real-time priority) sends
   10 cycles to the simulated board's pty; intervals at the simulated chip, by the wall clock.
   simavr sends each line at 115200 baud and the board moves at its CR, so an interval also
   holds the difference of two lines' wire times (a 4-byte longer line lands 347 µs later,
   0.7 % of 50 ms, as on a real SSC-32): the figures are given raw and less that difference.
3. Baseline, same run: the same stream to the SSC-32 pty emulator (tests/support/servo_emulator.py),
   intervals at the emulator. The live figures are the baseline's plus the simulated board.
   Target for both: p99 within 0.5 % of the interval.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from app.planning.gait import plan
from app.servo.arduino_export import export_sketch
from app.servo.backends import SerialBackend
from app.servo.calibration import default_servo_map, validate_plan
from app.servo.protocols import get_protocol, wire_time_s
from app.servo.streamer import Streamer
from tests.bench.report import report
from tests.support.firmware_sim import build_harness, compile_avr, live_sim, run_sim
from tests.support.servo_emulator import PtyEmulator

PLAN = plan()
FRAMES = validate_plan(PLAN, default_servo_map())
INTERVAL_S = FRAMES.interval_s
STAND_ALONE_CYCLES = 50
LIVE_CYCLES = 10
TARGET = 0.005


LINES_WIRE_S = np.array(
    [
        wire_time_s(len(line), 115200)
        for line in get_protocol("ssc32").encode_frames(
            FRAMES.channels, FRAMES.pulses_us, INTERVAL_S
        )
    ]
)


def _errors(times_s: np.ndarray, wire_s: np.ndarray | None = None) -> np.ndarray:
    """Each interval's error, as a fraction of the planned interval; less the difference of
    the two lines' wire times when ``wire_s`` (each frame's) is given."""
    expected = INTERVAL_S + (np.diff(wire_s) if wire_s is not None else 0.0)
    return np.abs(np.diff(times_s) - expected) / INTERVAL_S


def _stream(port: str, cycles: int) -> None:
    backend = SerialBackend(port, 115200)
    backend.open()
    try:
        streamer = Streamer(backend, get_protocol("ssc32"), realtime=True)
        streamer.start(FRAMES, cycles)
        streamer.wait(cycles * PLAN.params.period_s + 60)
    finally:
        backend.close()


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bench-firmware")
    harness = build_harness(folder)
    sketch = export_sketch(PLAN, default_servo_map())
    ino = None
    for name, text in sketch.files.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        ino = path if name.endswith(".ino") else ino
    gait = compile_avr(ino, "atmega328p", folder / "gait.elf")
    # Live mode: the same sketch, told not to play on its own.
    header = next(folder / n for n in sketch.files if n.endswith(".h"))
    header.write_text(header.read_text().replace("PLAY_ON_POWER_UP 1", "PLAY_ON_POWER_UP 0"))
    live = compile_avr(ino, "atmega328p", folder / "live.elf")
    return folder, harness, gait, live


def test_bench_firmware_frame_timing(builds):
    folder, harness, gait, live = builds
    load = os.getloadavg()[0]

    run_ms = 1000 * STAND_ALONE_CYCLES * PLAN.params.period_s + 100
    started = time.perf_counter()
    log = run_sim(harness, gait.elf, run_ms)
    wall_s = time.perf_counter() - started
    played = [f for f in log.frames if f.counts.any()][: STAND_ALONE_CYCLES * FRAMES.frames]
    alone = _errors(np.array([f.sim_s for f in played]))

    with live_sim(harness, live.elf, folder) as sim:
        before = len(sim.read().frames)
        _stream(str(sim.link), LIVE_CYCLES)
        count = before + LIVE_CYCLES * FRAMES.frames
        log = sim.wait_for(lambda log: len(log.frames) >= count, 30, "every frame")
    live_times = np.array([f.wall_s for f in log.frames[before:count]])
    through_sim = _errors(live_times)
    through_sim_wire = _errors(live_times, np.tile(LINES_WIRE_S, LIVE_CYCLES))

    with PtyEmulator("ssc32", FRAMES.channels, realtime=True) as emulator:
        _stream(emulator.path, LIVE_CYCLES)
        assert emulator.wait_frames(LIVE_CYCLES * FRAMES.frames, 30)
        to_emulator = _errors(np.array([f.time_s for f in emulator.frames]))

    def rows(label: str, errors: np.ndarray) -> list[tuple[str, float, str, str]]:
        return [
            (f"{label}: interval error p50", float(np.percentile(errors, 50)) * 100, "%", ""),
            (f"{label}: interval error p99", float(np.percentile(errors, 99)) * 100, "%",
             f"< {TARGET:.1%}"),
            (f"{label}: interval error max", float(errors.max()) * 100, "%", ""),
            (f"{label}: within 0.5 %", float((errors <= TARGET).mean()) * 100, "% frames", ""),
        ]  # fmt: skip

    report(
        "firmware",
        [
            ("keyframe interval", INTERVAL_S * 1e3, "ms", ""),
            ("stand-alone: simulated s per wall s", run_ms / 1e3 / wall_s, "x", "> 1"),
            *rows(f"stand-alone, {alone.size + 1} frames, simulated time", alone),
            *rows(f"live through simavr, {through_sim.size + 1} frames", through_sim),
            *rows("live through simavr, less the lines' wire times", through_sim_wire),
            *rows(f"baseline: SSC-32 pty emulator, {to_emulator.size + 1} frames", to_emulator),
            ("load average (1 min) at the start", load, "", f"{os.cpu_count()} CPUs"),
        ],
    )
    assert alone.max() <= TARGET
