"""While ``trotter serve`` streams (an upload or a drive through the API, with the designer
running beside it), nothing in the process imports once the stream's first frame is out.

An import holds the GIL and stalls the stream thread (tests.support.stream_imports). The first
request a server answers, the first JSON it encodes, the first websocket it accepts may each import
a module lazily: here the upload is the server's very first request, and the drive starts from a
websocket opened while nothing had been asked of the API yet.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import httpx
from websockets.sync.client import connect

from tests.support.browser_helpers import free_port
from tests.support.stream_imports import CHILD, REPORT_ENV, check_report, read_report

REPO = Path(__file__).resolve().parents[2]
STARTUP_TIMEOUT_S = 180


def _wait(predicate, what: str, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


def test_an_upload_and_a_drive_through_the_api_import_nothing_while_streaming(tmp_path):
    report = tmp_path / "imports.json"
    port, api_port = free_port(), free_port()
    process = subprocess.Popen(
        [*CHILD, "serve", "--port", str(port), "--api-port", str(api_port), "--no-realtime"],
        cwd=REPO,
        env={**os.environ, REPORT_ENV: str(report)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    timer = threading.Timer(STARTUP_TIMEOUT_S, process.kill)
    timer.start()
    try:
        assert process.stdout is not None
        for line in process.stdout:
            if line.lstrip().startswith("timing:"):
                break
        timer.cancel()
        api = f"http://127.0.0.1:{api_port}"
        with httpx.Client(base_url=api, timeout=30) as client:
            reply = client.post("/api/servo-link/upload", json={"cycles": 2})  # the first request
            assert reply.status_code == 200, reply.text
            _wait(
                lambda: client.get("/api/servo-link").json()["stream"]["state"] == "done",
                "the upload to end",
            )
            with connect(f"ws://127.0.0.1:{api_port}/api/drive/ws") as socket:
                socket.send(json.dumps({"type": "start"}))
                socket.send(json.dumps({"forward_mps": 0.05}))
                for _ in range(10):  # 1 s of walking, the dead-man kept up
                    socket.send(json.dumps({"type": "ping"}))
                    assert json.loads(socket.recv(timeout=10))
                    time.sleep(0.1)
                socket.send(json.dumps({"type": "stop"}))
                _wait(lambda: not client.get("/api/drive").json()["active"], "the drive to end")
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=60)
    finally:
        timer.cancel()
        if process.poll() is None:
            process.kill()
            process.communicate(timeout=30)
    assert process.returncode == 0, err
    check_report(read_report(report), streams=2)  # the upload and the drive
