"""trotter ports / upload / export, end to end: subprocesses against pty emulators, and gcc."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.planning.gait import GaitParams, plan
from app.servo.calibration import JOINT_NAMES, default_servo_map, validate_plan
from tests.support.servo_emulator import PtyEmulator

REPO = Path(__file__).resolve().parents[3]
FAST_FLAGS = ["--stride", "0.06", "--period", "0.5", "--keyframes", "10"]  # 50 ms keyframes
FAST = GaitParams(stride_m=0.06, period_s=0.5, keyframes=10)


def _trotter(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "app", *args],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_upload_streams_every_frame_to_the_device():
    expected = validate_plan(plan(FAST), default_servo_map())
    with PtyEmulator("ssc32", range(12)) as emulator:
        process = _trotter(
            "upload",
            "--backend",
            "ssc32",
            "--port",
            emulator.path,
            "--cycles",
            "2",
            "--no-realtime",
            *FAST_FLAGS,
        )
        out, err = process.communicate(timeout=120)
        assert process.returncode == 0, err
        assert emulator.wait_frames(20)
        frames = emulator.frames
        assert emulator.decoder.errors == []
    assert "sent 20 frames of 20 (2.00 cycles)" in out
    assert "timing (normal priority): lateness p50" in out and "drift" in out
    assert len(frames) == 20
    for k, frame in enumerate(frames):
        got = [frame.pulses_us[c] for c in range(12)]
        assert np.allclose(got, expected.pulses_us[k % 10], atol=0.5)
        assert frame.move_time_ms == 50


def test_ctrl_c_is_an_emergency_stop_with_relax(realtime_permitted):
    with PtyEmulator("lx16a", range(1, 13)) as emulator:
        process = _trotter(
            "upload", "--backend", "lx16a", "--port", emulator.path, "--cycles", "0", "--relax"
        )
        assert emulator.wait_frames(5, timeout_s=120), process.stderr.read()
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=90)
        assert emulator.wait_for(lambda emu: len(emu.relaxes) == 12)
        sent = len(emulator.frames)
    assert process.returncode == 130, err
    assert "stopped by Ctrl-C, servos relaxed" in err
    assert f"sent {sent} frames until stopped" in out
    assert "stopped" in out and "ms after the stop request" in out
    assert "Traceback" not in err
    # Real-time scheduling is the default, where the machine grants it.
    assert f"timing ({'real-time' if realtime_permitted else 'normal'} priority)" in out


def test_unplugged_device_is_reported_in_one_line(capsys):
    with PtyEmulator("maestro", range(12)) as emulator:
        threading.Timer(0.3, emulator.unplug).start()
        code = main(["upload", "--backend", "maestro", "--port", emulator.path, "--cycles", "0"])
    err = capsys.readouterr().err
    assert code == 1
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1 and "device error" in lines[0] and "Input/output error" in lines[0]


def test_upload_to_the_sim_needs_no_port(capsys):
    assert main(["upload", *FAST_FLAGS]) == 0
    out = capsys.readouterr().out
    assert "sent 10 frames of 10" in out
    assert "virtual controller: decoded 10 frames" in out and "0 decode errors" in out


def _user_error(capsys, *args: str) -> str:
    code = main(list(args))
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    return err


def test_sigterm_is_an_emergency_stop_like_ctrl_c():
    with PtyEmulator("lx16a", range(1, 13)) as emulator:
        process = _trotter(
            "upload", "--backend", "lx16a", "--port", emulator.path, "--cycles", "0", "--relax"
        )
        assert emulator.wait_frames(5, timeout_s=120), process.stderr.read()
        process.send_signal(signal.SIGTERM)
        out, err = process.communicate(timeout=30)
        assert emulator.wait_for(lambda emu: len(emu.relaxes) == 12)
        sent = len(emulator.frames)
    assert process.returncode == 143, err  # 128 + SIGTERM, as the shell reports it
    assert err.splitlines()[-1] == "trotter upload: stopped by SIGTERM, servos relaxed"
    assert f"sent {sent} frames until stopped" in out
    assert "Traceback" not in err


def test_user_errors_are_one_line(capsys, tmp_path):
    assert "--port is required for --backend ssc32" in _user_error(
        capsys, "upload", "--backend", "ssc32"
    )
    assert "cannot open" in _user_error(
        capsys, "upload", "--backend", "ssc32", "--port", str(tmp_path / "none")
    )
    assert "the sim backend takes no port" in _user_error(capsys, "upload", "--port", "x")
    assert "--cycles -1" in _user_error(capsys, "upload", "--cycles", "-1")
    bad = tmp_path / "servo_map.json"
    bad.write_text(json.dumps({"robot": "x", "joints": {"LF_hip": {"channel": "zero"}}}))
    message = _user_error(capsys, "upload", "--calibration", str(bad))
    assert "--calibration" in message and "joints" in message
    assert "infeasible gait" in _user_error(capsys, "upload", "--period", "0.2")
    assert "not a C identifier" in _user_error(capsys, "export", "--name", "2fast")


def test_out_of_range_upload_is_refused_before_any_byte(capsys, tmp_path):
    calibration = tmp_path / "servo_map.json"
    calibration.write_text(default_servo_map().with_joint("RH_knee", max_us=2100).to_json())
    with PtyEmulator("ssc32", range(12)) as emulator:
        message = _user_error(
            capsys,
            "upload",
            "--backend",
            "ssc32",
            "--port",
            emulator.path,
            "--calibration",
            str(calibration),
        )
        assert emulator.bytes_received == 0
    assert (
        "joint RH_knee" in message and "frame" in message and "above the calibrated max" in message
    )


def test_ports_lists_what_pyserial_sees(capsys):
    assert main(["ports"]) == 0
    captured = capsys.readouterr()
    assert captured.out or "no serial ports found" in captured.err


C_MAIN = r"""
#include <stdio.h>
#include "gait.h"
int main(void) {
    printf("%d %d %lu %lu\n", TROTTER_GAIT_FRAMES, TROTTER_GAIT_CHANNELS,
           TROTTER_GAIT_INTERVAL_US, TROTTER_GAIT_INTERVAL_MS);
    for (int c = 0; c < TROTTER_GAIT_CHANNELS; c++)
        printf("%s=%u%c", trotter_gait_joint_name[c], trotter_gait_channel[c],
               c + 1 < TROTTER_GAIT_CHANNELS ? ' ' : '\n');
    for (int k = 0; k < TROTTER_GAIT_FRAMES; k++)
        for (int c = 0; c < TROTTER_GAIT_CHANNELS; c++)
            printf("%u%c", trotter_gait_pulse_us[k][c], c + 1 < TROTTER_GAIT_CHANNELS ? ' ' : '\n');
    return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
def test_exported_c_header_compiles_and_holds_the_table(tmp_path, capsys):
    header = tmp_path / "gait.h"
    assert (
        main(["export", "--format", "c-header", "--output", str(header), "--keyframes", "24"]) == 0
    )
    assert "wrote" in capsys.readouterr().err
    (tmp_path / "main.c").write_text(C_MAIN)
    binary = tmp_path / "gait"
    subprocess.run(
        [
            "gcc",
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "main.c",
            "-o",
            str(binary),
        ],
        cwd=tmp_path,
        check=True,
        capture_output=True,
    )
    lines = subprocess.run([str(binary)], check=True, capture_output=True, text=True).stdout
    head, names, *rows = lines.splitlines()
    gait = plan(GaitParams(keyframes=24))
    expected = validate_plan(gait, default_servo_map())
    frames, channels, interval_us, interval_ms = (int(v) for v in head.split())
    assert (frames, channels) == (24, 12)
    assert interval_us == round(gait.keyframe_interval_s * 1e6) and interval_ms == 42
    assert names.split() == [f"{name}={k}" for k, name in enumerate(JOINT_NAMES)]
    table = np.array([[int(v) for v in row.split()] for row in rows])
    assert np.array_equal(table, expected.pulses_us.round().astype(int))


def test_export_to_stdout_refuses_out_of_range(capsys, tmp_path):
    assert main(["export"]) == 0
    assert "trotter_gait_pulse_us[TROTTER_GAIT_FRAMES]" in capsys.readouterr().out
    calibration = tmp_path / "servo_map.json"
    calibration.write_text(default_servo_map().with_joint("LF_shoulder", min_us=1100).to_json())
    output = tmp_path / "gait.h"
    output.write_text("old")
    message = _user_error(
        capsys, "export", "--calibration", str(calibration), "--output", str(output)
    )
    assert "joint LF_shoulder" in message and "below the calibrated min" in message
    assert message.startswith("trotter export: error: not exported: frame ")  # nothing is sent
    assert "sending" not in message
    assert output.read_text() == "old"


def test_no_stray_threads_or_fds_after_cli_runs(capsys):
    before = threading.active_count()
    fds = len(os.listdir("/proc/self/fd")) if os.path.isdir("/proc/self/fd") else None
    assert main(["upload", *FAST_FLAGS]) == 0
    capsys.readouterr()
    assert threading.active_count() == before
    if fds is not None:
        assert len(os.listdir("/proc/self/fd")) == fds
