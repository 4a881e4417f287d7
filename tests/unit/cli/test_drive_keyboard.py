"""``trotter drive`` on a real pseudo-terminal: key presses (letters, arrow keys as the terminal
sends them, Space, Ctrl-C) steer the robot, whose keyframes a decoding SSC-32 emulator reads
from a second pty."""

from __future__ import annotations

import os
import pty
import select
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.support.servo_emulator import PtyEmulator
from tests.support.stream_imports import CHILD, REPORT_ENV, check_report, read_report

REPO = Path(__file__).resolve().parents[3]


class Terminal:
    """``trotter drive`` with a pty as its stdin, stdout and stderr."""

    def __init__(self, *args: str, imports_report: Path | None = None):
        """``imports_report``: run it under ``tests.support.stream_imports``, its record there."""
        self.master, slave = pty.openpty()
        command = [sys.executable, "-m", "app"]
        env = dict(os.environ)
        if imports_report is not None:
            command = CHILD
            env[REPORT_ENV] = str(imports_report)
        self.process = subprocess.Popen(
            [*command, "drive", *args],
            cwd=REPO,
            env=env,
            stdin=slave,
            stdout=slave,
            stderr=slave,
        )
        os.close(slave)
        self.seen = bytearray()

    def read_until(self, text: str, timeout_s: float = 60.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while text.encode() not in self.seen and time.monotonic() < deadline:
            ready, _, _ = select.select([self.master], [], [], 0.2)
            if ready:
                try:
                    self.seen += os.read(self.master, 65536)
                except OSError:
                    return text.encode() in self.seen
        return text.encode() in self.seen

    def type(self, keys: bytes) -> None:
        os.write(self.master, keys)

    def close(self) -> int:
        try:
            return self.process.wait(timeout=30)
        finally:
            self.read_until("\0", timeout_s=0.5)
            os.close(self.master)


def wire(emulator: PtyEmulator, start: int = 0) -> np.ndarray:
    return np.array([[f.pulses_us[c] for c in range(12)] for f in emulator.frames[start:]])


def test_keys_steer_the_robot_and_ctrl_c_stands_it_before_exiting(tmp_path):
    """... and nothing is imported once the first keyframe is out (tests.support.stream_imports)."""
    report = tmp_path / "imports.json"
    with PtyEmulator("ssc32", range(12)) as emulator:
        terminal = Terminal(
            "--backend", "ssc32", "--port", emulator.path, "--no-realtime", imports_report=report
        )
        assert terminal.read_until("Ctrl-C: stand and quit"), terminal.seen
        assert emulator.wait_frames(5, timeout_s=10)
        standing = wire(emulator)
        assert np.all(standing == standing[0])  # it starts standing still

        terminal.type(b"www")  # three steps of 0.02 m/s
        assert terminal.read_until("command +0.06 m/s fwd"), terminal.seen
        assert terminal.read_until("walking +0.06"), terminal.seen
        walking_from = len(emulator.frames)
        terminal.type(b"\x1b[A")  # the Up arrow, as the terminal sends it
        assert terminal.read_until("command +0.08 m/s fwd"), terminal.seen
        terminal.type(b"\x1b[D" + b"q")  # Left arrow: +0.02 m/s to the left; Q: turn left
        assert terminal.read_until("+0.02 m/s left +0.10 rad/s"), terminal.seen
        assert emulator.wait_frames(walking_from + 20, timeout_s=10)
        walking = wire(emulator, walking_from)
        assert np.ptp(walking, axis=0).max() > 50  # the legs step

        terminal.type(b" ")  # Space: ramp down to a stand
        assert terminal.read_until("command +0.00 m/s fwd +0.00 m/s left +0.00 rad/s")
        assert terminal.read_until("| standing"), terminal.seen
        terminal.type(b"\x03")  # Ctrl-C: stand, then quit
        code = terminal.close()
        assert code == 0, terminal.seen
        assert b"trotter drive: stood and stopped after" in terminal.seen
        assert emulator.decoder.errors == []
        # It ended at the stand it started from (feet within 1 mm of under the hips).
        assert np.abs(wire(emulator)[-1] - standing[0]).max() < 15.0
    check_report(read_report(report))


def test_drive_needs_a_terminal_and_a_port_for_real_hardware():
    piped = subprocess.run(
        [sys.executable, "-m", "app", "drive"],
        cwd=REPO,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert piped.returncode == 2
    assert (
        piped.stderr.strip()
        == "trotter drive: error: drive reads the keyboard: run it in a terminal"
    )
    terminal = Terminal("--backend", "ssc32")
    assert terminal.close() == 2
    assert b"needs a serial port" in terminal.seen


@pytest.mark.parametrize(
    "flags", [("--stride", "0.05"), ("--lateral-stride", "0.02", "--yaw-rate", "0.3")]
)
def test_drive_refuses_command_flags_in_one_line_rather_than_ignoring_them(flags, capsys):
    from app.cli import main

    assert main(["drive", *flags]) == 2
    out, err = capsys.readouterr()
    given = ", ".join(flag for flag in flags if flag.startswith("--"))
    assert err == (
        f"trotter drive: error: {given}: the keys set the command in `trotter drive` "
        "(the gait flags set its period, duty, heights and keyframes)\n"
    )
    assert out == ""
