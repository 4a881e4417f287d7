"""What the docs state about behaviour and figures, checked against the real thing: only a PUT
(or a WebSocket message) feeds the drive's dead-man, a GET does not; the drive WebSocket
refuses another site's page with HTTP 403 at the handshake of a real server; and the paper's
experiment in physics gives the figures the docs print."""

from __future__ import annotations

import re
from pathlib import Path

import httpx
import pytest
import websockets.exceptions
import websockets.sync.client

from app.api import ApiSettings, create_app
from app.api.server import ApiServer
from tests.support.browser_helpers import free_port, wait_until

DOCS = Path(__file__).resolve().parents[2] / "docs"


def _page(name: str) -> str:
    return " ".join((DOCS / name).read_text(encoding="utf-8").split())


def test_only_a_put_feeds_the_dead_man_a_get_does_not(client, session):
    text = _page("driving.md")
    assert "Only a `PUT /api/drive` (or a WebSocket message) feeds the dead-man" in text
    assert "A `GET /api/drive` reads the status" in text and "refreshes nothing" in text
    command = {"forward_mps": 0.05}
    try:
        assert client.put("/api/drive", json=command).status_code == 200
        assert client.post("/api/drive/start").status_code == 200
        deadman_s = client.get("/api/drive").json()["deadman_s"]
        assert deadman_s == 0.5 and "within 0.5 s" in text

        def tripped() -> bool:  # polled by GET, at 10 Hz: well inside the dead-man's 0.5 s
            return client.get("/api/drive").json()["deadman_tripped"]

        wait_until(tripped, timeout_s=30, what="the dead-man to trip while only GETs come")
        status = client.put("/api/drive", json=command).json()
        assert status["deadman_tripped"] is False and status["last_command_age_s"] < deadman_s
    finally:
        session.drive.stop()


def test_the_drive_websocket_refuses_another_sites_page_with_http_403(session):
    assert "the server answers the upgrade request with HTTP 403" in _page("network.md")
    server = ApiServer(create_app(session, ApiSettings()), "127.0.0.1", free_port())
    server.start()
    url = f"ws://127.0.0.1:{server.port}/api/drive/ws"
    try:
        with pytest.raises(websockets.exceptions.InvalidStatus) as refused:
            websockets.sync.client.connect(
                url, origin="http://evil.example", subprotocols=["trotter-drive"], open_timeout=10
            )
        assert refused.value.response.status_code == 403
        own = f"http://127.0.0.1:{server.port}"  # the server's own page may connect
        with websockets.sync.client.connect(url, origin=own, open_timeout=10) as socket:
            socket.send('{"type": "ping"}')
            assert '"active"' in socket.recv(timeout=10)
        with httpx.Client(base_url=server.url, timeout=5) as http:
            assert http.get("/api/drive").json()["command"]["forward_mps"] == 0.0
    finally:
        server.stop()


def _figure(pattern: str, text: str) -> float:
    found = re.search(pattern, text)
    assert found is not None, pattern
    return float(found.group(1))


def test_the_papers_experiment_gives_the_figures_the_docs_print():
    import math

    from app.model.robot import default_robot
    from app.physics.run import simulate
    from app.physics.settings import SimulationSettings
    from app.planning.gait import GaitParams, plan

    text = _page("physics_and_balance.md")
    section = text.split("## The paper's experiment", 1)[1].split("## ", 1)[0]
    assert "`trotter simulate --cycles 10`" in section
    metrics = simulate(plan(GaitParams(), default_robot()), SimulationSettings(cycles=10)).metrics
    assert metrics.fell is False and "no fall" in section
    speed = _figure(r"walks at \*\*([0-9.]+) m/s\*\* against", section)
    assert round(metrics.mean_forward_speed_mps, 3) == speed
    drift_cm = _figure(r"with \*\*([0-9.]+) cm\*\* of lateral drift", section)
    assert round(abs(metrics.lateral_drift_m) * 100, 1) == drift_cm
    roll_deg = _figure(r"rolling up to ([0-9]+)°", section)
    pitch_deg = _figure(r"pitching up to ([0-9]+)°", section)
    assert round(math.degrees(metrics.roll_max_rad)) == roll_deg
    assert round(math.degrees(metrics.pitch_max_rad)) == pitch_deg
    torque = _figure(r"peak torque of ([0-9.]+) of stall", section)
    assert round(metrics.torque_ratio, 2) == torque
    # The balance table's baseline row is the same gait and run length at friction 0.8.
    baseline = _page("physics_and_balance.md").split("| paper, sway 0 (baseline) |", 1)[1]
    assert baseline.split("|", 1)[0].strip().split(", ")[2] == f"{drift_cm} cm"
