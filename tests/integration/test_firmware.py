"""The Arduino + PCA9685 firmware, for real: compiled by avr-gcc for the Uno and the Mega, run
in simavr on a simulated 16 MHz AVR with our PCA9685 model on the TWI bus, and its output
compared with the plan, in stand-alone mode (the plan baked in) and in live mode (`trotter
upload --backend ssc32` through the simulated board's pty).

Without avr-gcc or simavr these tests skip, saying so; under CI (``CI`` set) they fail.
"""

from __future__ import annotations

import io
import os
import signal
import statistics
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import serial

from app.cli import main
from app.planning.gait import plan
from app.servo.arduino_export import GAIT_HEADER, SKETCH_FILE, SKETCH_NAME, export_sketch
from app.servo.calibration import default_servo_map, save_servo_map, validate_plan
from app.servo.pca9685_counts import pulse_counts, step_us
from app.servo.protocols import get_protocol, wire_time_s
from tests.support.firmware_sim import (
    FIRMWARE,
    PROBE_EXPECTED,
    PROBE_SOURCE,
    REPO,
    Build,
    SimLog,
    build_harness,
    chip_columns,
    compile_as_the_ide,
    compile_avr,
    live_sim,
    run_sim,
)

MCUS = ("atmega328p", "atmega2560")
UNO_FLASH_BYTES = 32 * 1024 - 512  # less the Optiboot bootloader
UNO_RAM_BYTES = 2048
CYCLES = 2
PLAN = plan()  # the default gait: 20 keyframes every 50 ms
FRAMES = validate_plan(PLAN, default_servo_map())
SKETCH = export_sketch(PLAN, default_servo_map())
INTERVAL_S = FRAMES.interval_s
STEP_US = step_us(50.0)
SSC32_LINES = get_protocol("ssc32").encode_frames(FRAMES.channels, FRAMES.pulses_us, INTERVAL_S)


@pytest.fixture(scope="module")
def build(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("firmware-build")


@pytest.fixture(scope="module")
def harness(build) -> Path:
    return build_harness(build)


def _export(folder: Path, *flags: str) -> Path:
    assert main(["export", "--format", "arduino", "--output", str(folder), *flags]) == 0
    return folder / SKETCH_NAME / SKETCH_FILE


@pytest.fixture(scope="module")
def exported(build) -> dict[str, Build]:
    """The default plan's sketch, as `trotter export` writes it, compiled for each board."""
    ino = _export(build / "export")
    return {mcu: compile_avr(ino, mcu, build / f"gait-{mcu}.elf") for mcu in MCUS}


@pytest.fixture(scope="module")
def on_command(build) -> Build:
    """The sketch that waits for 'P' or pin D3 (live mode tests use it too)."""
    ino = _export(build / "on-command", "--play-on", "command")
    return compile_avr(ino, "atmega328p", build / "on-command.elf")


# --- the comparison ------------------------------------------------------------------------


def gait_frames(log: SimLog, after_s: float = 0.0) -> list:
    """The chip frames from the first that drives a servo (the set-up turns every output off)."""
    frames = [f for f in log.frames if f.sim_s >= after_s]
    driving = [k for k, f in enumerate(frames) if f.counts.any()]
    assert driving, "no frame drives a servo"
    return frames[driving[0] :]


def assert_plays_the_plan(log: SimLog, cycles: int = CYCLES, exact: bool = True) -> list:
    """Every keyframe of ``cycles`` cycles in order, each pulse within one chip step of the
    plan (exactly the exported counts when ``exact``), each frame within 0.5 % of its
    interval after the one before; the played frames."""
    assert log.errors == [], log.errors
    assert log.prescale and log.prescale[-1] == SKETCH.timing.prescale, log.prescale
    frames = gait_frames(log)
    count = cycles * FRAMES.frames
    assert len(frames) >= count, f"{len(frames)} frames, wanted {count}"
    played = frames[:count]
    got = chip_columns(np.array([f.counts for f in played]), FRAMES.channels)
    plan_us = np.tile(FRAMES.pulses_us, (cycles, 1))
    want = np.tile(SKETCH.counts, (cycles, 1))
    assert np.abs(got * STEP_US - plan_us).max() <= STEP_US, "a pulse is off the plan by a step"
    assert np.abs(got - want).max() <= (0 if exact else 1)
    unmapped = [c for c in range(16) if c not in FRAMES.channels]
    assert not np.array([f.counts for f in played])[:, unmapped].any()
    return played


def assert_on_time(played: list, clock: str = "sim_s") -> None:
    times = np.array([getattr(f, clock) for f in played])
    error = np.abs(np.diff(times) - INTERVAL_S) / INTERVAL_S
    assert error.max() <= 0.005, f"frame {int(error.argmax()) + 1} is {error.max():.2%} off"


def assert_stands_then_relaxes(frames: list, stop_s: float, clock: str = "sim_s") -> None:
    """After ``stop_s``: the stand pose, then every output off, both within one interval."""
    after = [f for f in frames if getattr(f, clock) >= stop_s]
    stand = next(f for f in after if not np.array_equal(f.counts[list(FRAMES.channels)], 0))
    assert np.array_equal(chip_columns(stand.counts[None], FRAMES.channels)[0], SKETCH.stand_counts)
    relaxed = next(f for f in after if not f.counts.any())
    assert getattr(stand, clock) - stop_s <= INTERVAL_S
    assert getattr(relaxed, clock) - stop_s <= INTERVAL_S
    assert getattr(relaxed, clock) > getattr(stand, clock)
    assert after[-1] is relaxed or not any(f.counts.any() for f in after[after.index(relaxed) :])


# --- builds --------------------------------------------------------------------------------


@pytest.mark.parametrize("mcu", MCUS)
def test_the_shipped_sketch_builds_for_the_uno_and_the_mega(build, mcu):
    """The sketch in firmware/ as it is (live mode only): plain avr-gcc, -Werror."""
    built = compile_avr(FIRMWARE / SKETCH_NAME / SKETCH_FILE, mcu, build / f"shipped-{mcu}.elf")
    print(f"shipped sketch, {mcu}: flash {built.flash_bytes} B, RAM {built.ram_bytes} B")
    assert 0 < built.flash_bytes < UNO_FLASH_BYTES and built.ram_bytes < UNO_RAM_BYTES


def test_the_exported_sketch_builds_for_both_boards_and_fits_an_uno(exported, build):
    files = sorted(p.name for p in (build / "export" / SKETCH_NAME).iterdir())
    assert files == sorted([SKETCH_FILE, GAIT_HEADER])
    for mcu, built in exported.items():
        print(f"exported sketch, {mcu}: flash {built.flash_bytes} B, RAM {built.ram_bytes} B")
    uno = exported["atmega328p"]
    assert uno.flash_bytes < UNO_FLASH_BYTES and uno.ram_bytes < UNO_RAM_BYTES
    # The keyframes are in flash, not RAM: the table alone is 480 bytes.
    assert uno.ram_bytes < 600 < uno.flash_bytes - 2000


@pytest.mark.parametrize("mcu", MCUS)
def test_the_exported_sketch_compiles_as_the_arduino_ide_compiles_it(exported, build, mcu):
    """Arduino.h first, as the IDE prepends it to a .ino: none of its names clash."""
    ino = build / "export" / SKETCH_NAME / SKETCH_FILE
    built = compile_as_the_ide(ino, mcu, build / f"ide-{mcu}.elf")
    assert abs(built.flash_bytes - exported[mcu].flash_bytes) < 200


# --- the harness itself --------------------------------------------------------------------


def test_the_harness_gives_the_datasheet_twi_to_a_known_firmware(harness, build):
    """twi_probe's statuses and byte times are known: the harness must reproduce them, and
    simavr's own TWCR handler (the bug the harness works around) must not."""
    probe = compile_avr(PROBE_SOURCE, "atmega328p", build / "probe.elf", language="c")
    ours = run_sim(harness, probe.elf, 20).tx.decode()
    match = PROBE_EXPECTED.fullmatch(ours)
    assert match, ours
    cycles_100k, cycles_400k = (int(v) for v in match.groups())
    assert 1440 <= cycles_100k < 1440 + 40  # 9 SCL periods of 10 µs at 16 MHz
    assert 360 <= cycles_400k < 360 + 40
    stock = run_sim(harness, probe.elf, 20, extra=("--stock-twi",)).tx.decode()
    assert not PROBE_EXPECTED.fullmatch(stock), stock


@pytest.mark.parametrize("model", ["nack", "no-ai", "swap", "prescale-ignored"])
def test_a_broken_chip_model_fails_the_comparison(harness, exported, model):
    log = run_sim(harness, exported["atmega328p"].elf, 1000 * CYCLES * 1.0 + 200, model=model)
    with pytest.raises(AssertionError):
        assert_on_time(assert_plays_the_plan(log))


# --- stand-alone mode ----------------------------------------------------------------------


@pytest.mark.parametrize("mcu", MCUS)
def test_stand_alone_plays_the_plan_from_power_up_and_stops_on_a_byte(harness, exported, mcu):
    stop_ms = 1000 * CYCLES * PLAN.params.period_s + 270
    log = run_sim(harness, exported[mcu].elf, stop_ms + 200, events=(f"{stop_ms}:byte:S",), mcu=mcu)
    played = assert_plays_the_plan(log)
    assert_on_time(played)
    assert played[0].sim_s < 0.01  # from power-up: the set-up takes under 10 ms
    assert_stands_then_relaxes(log.frames, stop_ms / 1e3)


def test_stand_alone_waits_for_pin_d3_and_stops_on_pin_d2(harness, on_command):
    play_ms, stop_ms = 300.0, 300.0 + 1000 * CYCLES * PLAN.params.period_s + 120
    log = run_sim(
        harness,
        on_command.elf,
        stop_ms + 200,
        events=(f"{play_ms}:pin:D3:0", f"{play_ms + 50}:pin:D3:1", f"{stop_ms}:pin:D2:0"),
    )
    assert not any(f.counts.any() for f in log.frames if f.sim_s < play_ms / 1e3)
    played = assert_plays_the_plan(log)
    assert_on_time(played)
    assert 0 <= played[0].sim_s - play_ms / 1e3 <= INTERVAL_S
    assert_stands_then_relaxes(log.frames, stop_ms / 1e3)


def test_stand_alone_plays_on_a_p_byte_and_q_says_so(harness, on_command):
    queries = ("50:byte:Q", "50.2:byte:\r", "600:byte:Q", "600.2:byte:\r")
    log = run_sim(harness, on_command.elf, 1300, events=("100:byte:P", *queries))
    played = assert_plays_the_plan(log, cycles=1)
    assert_on_time(played)
    assert 0 <= played[0].sim_s - 0.1 <= INTERVAL_S
    assert log.tx == b".+"  # idle, then playing


# --- live mode -----------------------------------------------------------------------------


def _upload(port: Path, *flags: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "app", "upload", "--backend", "ssc32", "--port", str(port),
         "-q", *flags],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def test_live_upload_streams_through_the_simulated_arduino(harness, on_command, tmp_path):
    """`trotter upload --backend ssc32` to the simulated board's pty: the chip gets every
    keyframe within one step; frames follow the host's stream (the median interval, less the
    lines' wire-time differences, within 0.5 %: a loaded machine delays a few frames, which the
    benchmark measures). Then Q, QP and the stop byte."""
    with live_sim(harness, on_command.elf, tmp_path) as sim:
        upload = _upload(sim.link, "--cycles", str(CYCLES))
        out, err = upload.communicate(timeout=180)
        assert upload.returncode == 0, err
        count = 1 + CYCLES * FRAMES.frames
        log = sim.wait_for(lambda log: len(log.frames) >= count, 30, "every frame")
        played = assert_plays_the_plan(log, exact=False)
        # The board moves at each line's CR, so an interval also holds the difference of the
        # two lines' wire times at 115200 baud (simavr times the USART).
        wire_s = [wire_time_s(len(line), 115200) for line in SSC32_LINES] * CYCLES
        errors = np.diff([f.wall_s for f in played]) - INTERVAL_S - np.diff(wire_s)
        assert abs(statistics.median(errors)) <= 0.005 * INTERVAL_S, out
        with serial.Serial(str(sim.link), 115200, timeout=5) as port:
            port.write(b"Q\r")
            assert port.read(1) == b"."
            channel = FRAMES.channels[0]
            port.write(f"QP{channel}\r".encode())
            last_us = SKETCH.counts[-1][0] * STEP_US
            assert abs(port.read(1)[0] * 10 - last_us) <= 10 + STEP_US
            stop_s = time.monotonic()
            port.write(b"S")
            log = sim.wait_for(lambda log: not log.frames[-1].counts.any(), 10, "relax")
        assert_stands_then_relaxes(log.frames, stop_s, clock="wall_s")


def test_live_ctrl_c_relaxes_the_servos_within_one_interval(harness, on_command, tmp_path):
    with live_sim(harness, on_command.elf, tmp_path) as sim:
        upload = _upload(sim.link, "--cycles", "0", "--relax")
        sim.wait_for(lambda log: len(log.frames) >= 11, 120, "ten streamed frames")
        stop_s = time.monotonic()
        upload.send_signal(signal.SIGINT)
        upload.communicate(timeout=30)
        log = sim.wait_for(lambda log: not log.frames[-1].counts.any(), 10, "relax")
    after = [f for f in log.frames if f.wall_s >= stop_s]
    relaxed = next(f for f in after if not f.counts.any())
    # One interval, plus 50 ms for the host to take the signal on a loaded machine.
    assert relaxed.wall_s - stop_s <= INTERVAL_S + 0.05
    assert not any(f.counts.any() for f in after[after.index(relaxed) :])


def test_live_mode_refuses_a_line_outside_the_calibration(harness, tmp_path):
    """A sketch exported with LF_hip's range just around the plan's moves nothing for a line
    beyond it, and moves for one inside it."""
    lf_hip = FRAMES.pulses_us[:, 0]
    low, high = float(lf_hip.min()) - 20.0, float(lf_hip.max()) + 20.0
    servo_map = default_servo_map().with_joint("LF_hip", min_us=low, max_us=high)
    calibration = tmp_path / "servo_map.json"
    save_servo_map(servo_map, calibration)
    ino = _export(tmp_path / "export", "--play-on", "command", "--calibration", str(calibration))
    elf = compile_avr(ino, "atmega328p", tmp_path / "tight.elf").elf
    channel = servo_map.joints["LF_hip"].channel
    inside = round((low + high) / 2)
    with live_sim(harness, elf, tmp_path) as sim, serial.Serial(str(sim.link), 115200) as port:
        before = len(sim.read().frames)
        port.write(f"#{channel}P{round(high) + 30}T50\r#{channel}P{inside}T50\r".encode())
        log = sim.wait_for(lambda log: len(log.frames) > before, 10, "the allowed move")
    moved = log.frames[before:]
    assert len(moved) == 1  # the line beyond the range moved nothing
    assert moved[0].counts[channel] == pulse_counts(np.array([float(inside)]), 50.0)[0]


# --- export refusals, the API and the designer ---------------------------------------------


def test_export_refuses_what_upload_refuses(tmp_path, capsys):
    tight = default_servo_map().with_joint("RH_knee", min_us=1400.0, max_us=1600.0)
    calibration = tmp_path / "tight.json"
    save_servo_map(tight, calibration)
    out = tmp_path / "out"
    flags = ["export", "--format", "arduino", "--output", str(out)]
    assert main([*flags, "--calibration", str(calibration)]) == 2
    err = capsys.readouterr().err
    assert "not exported: frame" in err and "joint RH_knee" in err and "calibrated" in err
    assert main([*flags, "--swing-height", "0.08"]) == 2
    assert "infeasible" in capsys.readouterr().err
    assert main([*flags, "--period", "20", "--keyframes", "2"]) == 2
    assert "longer than the Arduino's Timer1 counts" in capsys.readouterr().err
    assert main([*flags, "--pwm-frequency", "5000"]) == 2
    assert "outside what a PCA9685 runs" in capsys.readouterr().err
    assert not out.exists()
    moved = default_servo_map().with_joint("LF_hip", channel=16)
    save_servo_map(moved, calibration)
    assert main([*flags, "--calibration", str(calibration)]) == 2
    assert "joint LF_hip is on channel 16" in capsys.readouterr().err
    (out / SKETCH_NAME).mkdir(parents=True)
    (out / SKETCH_NAME / "notes.txt").write_text("mine")
    assert main(flags) == 2
    assert "already holds notes.txt" in capsys.readouterr().err
    assert (out / SKETCH_NAME / "notes.txt").read_text() == "mine"


def _zip_files(data: bytes) -> dict[str, str]:
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        return {name: archive.read(name).decode() for name in archive.namelist()}


def test_api_export_is_the_sketch_zip_behind_the_upload_checks(client, session):
    reply = client.get("/api/export", params={"format": "arduino"})
    assert reply.status_code == 200 and reply.headers["content-type"] == "application/zip"
    assert f'filename="{SKETCH_NAME}.zip"' in reply.headers["content-disposition"]
    files = _zip_files(reply.content)
    expected = export_sketch(session.plan, session.servo.servo_map)
    assert files == expected.files
    assert f"#define TROTTER_FRAMES {session.plan.frames}" in files[f"{SKETCH_NAME}/{GAIT_HEADER}"]
    waiting = client.get("/api/export", params={"format": "arduino", "play_on": "command"})
    assert (
        "TROTTER_PLAY_ON_POWER_UP 0" in _zip_files(waiting.content)[f"{SKETCH_NAME}/{GAIT_HEADER}"]
    )
    assert client.get("/api/export", params={"format": "elf"}).status_code == 422
    servo_map = client.get("/api/calibration").json()
    servo_map["joints"]["RH_knee"].update(min_us=1400.0, max_us=1600.0)
    assert client.put("/api/calibration", json=servo_map).status_code == 200
    refused = client.get("/api/export", params={"format": "arduino"})
    assert refused.status_code == 409 and refused.json()["joint"] == "RH_knee"


def test_the_robot_panel_exports_the_firmware_zip():
    from app.runtime.session import Session
    from tests.support.browser_helpers import running_designer

    session = Session()
    with running_designer(session) as designer:
        panel = designer.servo_link_panel
        data = panel.export_firmware(None)
        assert data is not None
        assert _zip_files(data) == export_sketch(session.plan, session.servo.servo_map).files
        assert "Exported" in panel.robot.notice.content
        session.update(swing_height_m=0.08)
        assert panel.export_firmware(None) is None
        assert "Not exported" in panel.robot.notice.content
        assert "infeasible" in panel.robot.notice.content


def test_missing_tools_fail_under_ci(monkeypatch, tmp_path):
    """Under CI a missing avr-gcc is a failure, not a skip."""
    from tests.support import firmware_sim

    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setenv("CI", "1")
    with pytest.raises(pytest.fail.Exception, match="CI needs the AVR toolchain"):
        firmware_sim.tools()
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception, match="apt-get install"):
        firmware_sim.tools()
    assert os.environ["PATH"] == str(tmp_path)
