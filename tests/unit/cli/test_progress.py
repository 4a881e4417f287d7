"""Progress bars on long terminal work: shown on a real pseudo-terminal, never when piped or with
``--quiet``, and never mixed into what a command prints on stdout."""

from __future__ import annotations

import fcntl
import os
import pty
import select
import struct
import subprocess
import sys
import termios
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
# 3 cycles of 10 keyframes, 50 ms apart.
FAST_UPLOAD = ["upload", "--cycles", "3", "--no-realtime"]
FAST_UPLOAD += ["--stride", "0.06", "--period", "0.5", "--keyframes", "10"]


def on_a_terminal(
    *args: str,
    columns: int = 0,
    trotter: Sequence[str] = (sys.executable, "-m", "app"),
    env: Mapping[str, str] | None = None,
) -> tuple[int, str]:
    """Run ``trotter ARGS`` with a pseudo-terminal as its stdout and stderr; what it drew.
    ``trotter``: the command line that runs trotter; ``env``: its environment."""
    master, slave = pty.openpty()
    if columns:
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, columns, 0, 0))
    process = subprocess.Popen(
        [*trotter, *args],
        env=env,
        cwd=REPO,
        stdin=subprocess.DEVNULL,
        stdout=slave,
        stderr=slave,
    )
    os.close(slave)
    seen = bytearray()
    deadline = time.monotonic() + 180
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.5)
            if ready:
                try:
                    chunk = os.read(master, 65536)
                except OSError:  # EIO: every writer has closed the terminal
                    break
                if not chunk:
                    break
                seen += chunk
            elif process.poll() is not None:
                break
        code = process.wait(timeout=30)
    finally:
        os.close(master)
    return code, seen.decode("utf-8", "replace")


def _piped(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "app", *args], cwd=REPO, capture_output=True, text=True, timeout=180
    )


@pytest.mark.parametrize("columns", [0, 100], ids=["unsized pty", "100 columns"])
def test_simulate_draws_a_baron_a_terminal(columns):
    code, seen = on_a_terminal("simulate", "--cycles", "2", columns=columns)
    assert code == 0, seen
    assert "trotter simulate:" in seen
    assert "s simulated" in seen and "|" in seen
    assert "\r" in seen.replace("\r\n", "\n")  # redrawn in place
    assert "/3.0 s simulated" in seen  # 1 s settling + 2 cycles of 1 s
    assert "mean forward speed" in seen  # and the table still follows


def test_simulate_draws_no_bar_when_piped_or_quiet():
    piped = _piped("simulate", "--cycles", "2")
    assert piped.returncode == 0, piped.stderr
    assert piped.stderr == ""
    assert "mean forward speed" in piped.stdout and "simulated |" not in piped.stdout
    code, seen = on_a_terminal("simulate", "--cycles", "2", "--quiet")
    assert code == 0, seen
    assert "s simulated" not in seen and "%|" not in seen
    assert "mean forward speed" in seen


def test_upload_draws_a_bar_of_frameson_a_terminal():
    code, seen = on_a_terminal(*FAST_UPLOAD)
    assert code == 0, seen
    assert "trotter upload:" in seen and "frame/s" in seen and "/30 [" in seen
    assert "sent 30 frames of 30" in seen


def test_upload_draws_no_bar_when_piped_or_quiet():
    piped = _piped(*FAST_UPLOAD)
    assert piped.returncode == 0, piped.stderr
    assert "frame/s" not in piped.stderr and "%|" not in piped.stderr
    assert piped.stderr.startswith("streaming 10 keyframes") and len(piped.stderr.splitlines()) == 1
    code, seen = on_a_terminal(*FAST_UPLOAD, "-q")
    assert code == 0, seen
    assert "frame/s" not in seen and "sent 30 frames of 30" in seen
