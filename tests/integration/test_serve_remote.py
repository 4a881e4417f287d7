"""``trotter serve --host 0.0.0.0`` as a real process, reached through 127.0.0.1: it prints a
token, the API and the designer refuse changes without it, ``--token`` and
``--allow-remote-hardware`` are honoured, and stop stays open (mutation item 2 of issue 13:
serve off loopback once built loopback settings and no test noticed)."""

from __future__ import annotations

import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from tests.support.api_helpers import bearer
from tests.support.browser_helpers import free_port
from tests.support.servo_emulator import PtyEmulator
from tests.support.viser_client import try_to_set
from tests.unit.api.test_gait_routes import _listening_addresses

START_TIMEOUT_S = 90.0
TOKEN_LINE = re.compile(r"token: (\S+)$")

pytestmark = pytest.mark.skipif(
    not Path("/proc/net/tcp").exists(), reason="needs Linux /proc/net/tcp"
)


@dataclass
class Served:
    output: str
    designer_port: int
    api: httpx.Client

    @property
    def token(self) -> str | None:
        for line in self.output.splitlines():
            match = TOKEN_LINE.search(line.strip())
            if match:
                return match.group(1)
        return None

    @property
    def designer_ws(self) -> str:
        return f"ws://127.0.0.1:{self.designer_port}"


@contextmanager
def serve(*flags: str) -> Iterator[Served]:
    designer_port, api_port = free_port(), free_port()
    command = [sys.executable, "-m", "app", "serve", "--host", "0.0.0.0", "--port"]
    command += [str(designer_port), "--api-port", str(api_port), "--no-realtime", *flags]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: queue.Queue[str | None] = queue.Queue()

    def read() -> None:
        for line in process.stdout:  # type: ignore[union-attr]
            lines.put(line)
        lines.put(None)

    threading.Thread(target=read, daemon=True).start()
    output = ""
    deadline = time.monotonic() + START_TIMEOUT_S
    try:
        while "timing:" not in output:  # the last line serve prints once both servers run
            line = lines.get(timeout=max(0.1, deadline - time.monotonic()))
            assert line is not None, f"serve exited ({process.wait()}):\n{output}"
            output += line
        with httpx.Client(base_url=f"http://127.0.0.1:{api_port}", timeout=10) as api:
            yield Served(output, designer_port, api)
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5)


def test_serve_off_loopback_prints_a_token_and_refuses_changes_without_it():
    with serve() as served:
        token = served.token
        assert token is not None and re.fullmatch(r"[A-Za-z0-9_-]{32}", token), served.output
        for port in (served.designer_port, int(served.api.base_url.port)):
            assert _listening_addresses(port) == {"00000000"}, port  # 0.0.0.0
        api = served.api
        for headers in ({}, bearer("wrong")):
            assert api.patch("/api/gait", json={"duty": 0.6}, headers=headers).status_code == 401
        assert api.get("/api/gait").json()["duty"] == 0.5
        # A foreign page is refused even with the token; the server's own name is not.
        foreign = {**bearer(token), "Origin": "http://evil.example"}
        assert api.patch("/api/gait", json={"duty": 0.6}, headers=foreign).status_code == 403
        assert api.patch("/api/gait", json={"duty": 0.6}, headers=bearer(token)).status_code == 200
        assert api.post("/api/servo-link/stop").status_code == 200  # stop needs no token

        # Real hardware is refused without --allow-remote-hardware, even with the token.
        assert api.get("/api/servo-link").json()["hardware_allowed"] is False
        with PtyEmulator("ssc32", range(12)) as emulator:
            body = {"backend": "ssc32", "port": emulator.path}
            refused = api.post("/api/servo-link/connect", json=body, headers=bearer(token))
            assert refused.status_code == 403, refused.text
            assert "--allow-remote-hardware" in refused.json()["detail"]
            assert api.get("/api/servo-link").json()["backend"] == "sim"

        # The designer: the lock page, and its websocket only with the token.
        page = httpx.get(f"http://127.0.0.1:{served.designer_port}/")
        assert "Unlock the designer" in page.text and token not in page.text
        attempt = try_to_set(served.designer_ws, "Stride (cm)", 6.0)
        assert attempt.status == 401 and attempt.messages == []
        assert api.get("/api/gait").json()["stride_m"] == 0.1
        attempt = try_to_set(served.designer_ws, "Stride (cm)", 6.0, headers=bearer(token))
        assert attempt.sent_update
        deadline = time.monotonic() + 10
        while api.get("/api/gait").json()["stride_m"] != 0.06:
            assert time.monotonic() < deadline, "the designer's stride change did not arrive"
            time.sleep(0.1)


def test_serve_honours_token_and_allow_remote_hardware():
    with serve("--token", "given-token", "--allow-remote-hardware") as served:
        assert served.token == "given-token", served.output
        api = served.api
        assert api.patch("/api/gait", json={"duty": 0.6}).status_code == 401
        assert api.patch("/api/gait", json={"duty": 0.6}, headers=bearer("given-token")).is_success
        assert api.get("/api/servo-link").json()["hardware_allowed"] is True
        with PtyEmulator("ssc32", range(12)) as emulator:
            body = {"backend": "ssc32", "port": emulator.path}
            assert api.post("/api/servo-link/connect", json=body).status_code == 401
            reply = api.post("/api/servo-link/connect", json=body, headers=bearer("given-token"))
            assert reply.status_code == 200, reply.text
            status = reply.json()
            assert status["backend"] == "ssc32" and status["port"] == emulator.path
            assert status["connected"] is True
            assert (
                api.post("/api/servo-link/relax").status_code == 200
            )  # no token: it moves nothing
            assert emulator.wait_for(lambda emu: len(emu.relaxes) == 1)
            api.post("/api/servo-link/connect", json={}, headers=bearer("given-token"))
        attempt = try_to_set(served.designer_ws, "Stride (cm)", 6.0, headers=bearer("wrong"))
        assert attempt.status == 401
