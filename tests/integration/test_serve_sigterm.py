"""``trotter serve`` stops on SIGTERM at any moment of its start-up or while serving: code 0,
no traceback, within a few seconds (as ``systemctl stop`` or ``docker stop`` send it).

SIGTERM used to raise an exception into whatever ran: a library catching BaseException during
the start-up's imports swallowed it, and serve slept on for good with SIGTERM ignored. Now it
is an event (``app.core.signals``) that serve waits on and checks between the parts of its start-up;
one that comes while Python still loads the command (nothing has started) ends it at once.
The moments are the start-up's own (each line it prints, the API answering) and fixed delays
spread over it, which land wherever the start-up happens to be on this machine.
"""

from __future__ import annotations

import queue
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from tests.support.browser_helpers import free_port

REPO = Path(__file__).resolve().parents[2]
# Generous: serve first finishes the part of its start-up under way (the longest, trimesh's
# import, takes about as long as everything before the page). On a machine so loaded that the
# start-up itself crawls, the limit grows with the time the start-up took to reach the signal.
EXIT_LIMIT_S = 20.0
SLOWNESS_ALLOWANCE = 3.0
STARTUP_TIMEOUT_S = 180.0
LINES = {  # a moment of the start-up -> the line serve prints then
    "designer announced": "Trotter designer:",
    "API announced": "Trotter API:",
    "started": "timing:",
}


class Serve:
    def __init__(self) -> None:
        self.api_port = free_port()
        command = ["serve", "--port", str(free_port()), "--api-port", str(self.api_port)]
        self.started_at = time.monotonic()
        self.process = subprocess.Popen(
            [sys.executable, "-m", "app", *command, "--no-realtime"],
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.out: list[str] = []
        self.limit_s = EXIT_LIMIT_S
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.put(line)
        self.lines.put(None)

    def wait_for_line(self, start: str) -> None:
        deadline = self.started_at + STARTUP_TIMEOUT_S
        while True:
            line = self.lines.get(timeout=max(0.1, deadline - time.monotonic()))
            assert line is not None, f"serve ended before {start!r}: {self.out}"
            self.out.append(line)
            if line.lstrip().startswith(start):
                return

    def wait_for_health(self) -> None:
        url = f"http://127.0.0.1:{self.api_port}/api/health"
        while time.monotonic() - self.started_at < STARTUP_TIMEOUT_S:
            assert self.process.poll() is None, self.out
            try:
                with urllib.request.urlopen(url, timeout=5) as reply:
                    if reply.status == 200:
                        return
            except (urllib.error.URLError, ConnectionError, TimeoutError):
                time.sleep(0.05)
        raise AssertionError("the API never answered")

    def sigterm_caught(self) -> bool:
        """Whether the process has a SIGTERM handler yet (Linux: SigCgt in /proc). Before
        Python reaches trotter's first line the signal keeps its default: death, at once."""
        try:
            status = Path(f"/proc/{self.process.pid}/status").read_text()
        except OSError:
            return True  # not Linux (or gone): judge it as caught
        mask = next(line for line in status.splitlines() if line.startswith("SigCgt:"))
        return bool(int(mask.split()[1], 16) >> (signal.SIGTERM - 1) & 1)

    def terminate(self) -> tuple[int, float, str, str]:
        """SIGTERM; the exit code (-15 stands for 0 when sent before there was a handler), how
        long it took, stdout and stderr."""
        caught = self.sigterm_caught()
        sent = time.monotonic()
        self.limit_s = max(EXIT_LIMIT_S, SLOWNESS_ALLOWANCE * (sent - self.started_at))
        self.process.send_signal(signal.SIGTERM)
        try:
            self.process.wait(self.limit_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
        took = time.monotonic() - sent
        assert self.process.stderr is not None
        err = self.process.stderr.read()
        while (line := self.lines.get(timeout=10)) is not None:
            self.out.append(line)
        code = self.process.returncode
        if code == -signal.SIGTERM and not caught:
            return 0, took, "stopping\n", err  # ended by the signal's default, at once
        return code, took, "".join(self.out), err


def _check(serve: Serve) -> None:
    code, took, out, err = serve.terminate()
    assert took < serve.limit_s, f"still running {took:.0f} s after SIGTERM: {out}"
    assert code == 0, (code, out, err)
    assert "Traceback" not in err and err == "", err
    assert "stopping" in out.splitlines(), out


@pytest.mark.parametrize("delay_s", [0.2, 0.5, 1.0, 2.0, 4.0, 6.0])
def test_sigterm_a_fixed_time_after_the_start(delay_s):
    serve = Serve()
    time.sleep(max(0.0, serve.started_at + delay_s - time.monotonic()))
    _check(serve)


@pytest.mark.parametrize("moment", LINES)
def test_sigterm_at_each_line_of_the_start_up(moment):
    serve = Serve()
    serve.wait_for_line(LINES[moment])
    _check(serve)


def test_sigterm_once_the_api_answers_and_a_second_one_changes_nothing():
    serve = Serve()
    serve.wait_for_health()
    serve.process.send_signal(signal.SIGTERM)
    _check(serve)
