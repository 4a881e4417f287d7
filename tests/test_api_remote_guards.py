"""Off loopback: the emergency stop and relax are open to everyone (no token, any Origin), and
every other change from a page of another site is refused even when it carries the token."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.api import ApiSettings, create_app
from app.planning.gait import GaitParams
from app.servo.streamer import StreamState
from tests.api_helpers import bearer, session_in
from tests.browser_helpers import wait_until
from tests.servo_emulator import PtyEmulator

TOKEN = "the-token"
BASE = "http://192.168.1.5:8000"  # how a browser on the LAN reaches a 0.0.0.0 server
FOREIGN = {"Origin": "http://evil.example"}
ANYONE = pytest.mark.parametrize(
    "headers", [{}, bearer("wrong"), FOREIGN], ids=["no token", "wrong token", "foreign page"]
)


@pytest.fixture
def remote(tmp_path):
    session = session_in(tmp_path / "robot")
    client = TestClient(create_app(session, ApiSettings.for_host("0.0.0.0", token=TOKEN)), BASE)
    yield session, client
    session.servo.disconnect()


@ANYONE
def test_stop_ends_a_stream_without_the_token(remote, headers):
    session, client = remote
    assert client.post(
        "/api/servo-link/upload", json={"cycles": None}, headers=bearer(TOKEN)
    ).is_success
    wait_until(lambda: session.servo.status().stream.frames_sent > 0, what="streaming")
    reply = client.post("/api/servo-link/stop", json={"relax": False}, headers=headers)
    assert reply.status_code == 200, reply.text
    assert reply.json()["state"] == "stopped"
    assert session.servo.status().stream.state is StreamState.STOPPED


@ANYONE
def test_relax_needs_no_token(remote, headers):
    session, client = remote
    with PtyEmulator("ssc32", range(12)) as emulator:
        session.servo.connect("ssc32", emulator.path)  # as a loopback user would have
        assert client.post("/api/servo-link/relax", headers=headers).status_code == 200
        assert emulator.wait_for(lambda emu: len(emu.relaxes) == 1)


def test_the_open_stop_moves_nothing(remote):
    """What the open routes let through cannot start a stream or change the gait."""
    session, client = remote
    before = (session.params, session.version)
    for path in ("/api/servo-link/stop", "/api/servo-link/relax"):
        client.post(path, json={"relax": True} if path.endswith("stop") else None)
    assert (session.params, session.version) == before
    assert session.servo.sim_pose().frames == 0


@pytest.mark.parametrize(
    ("method", "path", "body"),
    [
        ("put", "/api/gait", GaitParams(stride_m=0.06).model_dump(mode="json")),
        ("patch", "/api/gait", {"stride_m": 0.06}),
        ("post", "/api/servo-link/upload", {"cycles": 1}),
        ("post", "/api/servo-link/connect", {"backend": "sim"}),
    ],
)
def test_a_foreign_origin_is_refused_with_a_valid_token(remote, method, path, body):
    """Mutation item 3: the Origin check was turned off for non-loopback hosts."""
    session, client = remote
    before = (session.params, session.version, session.servo.status().stream.state)
    for origin in ("http://evil.example", "http://evil.example:8000", "null"):
        headers = {**bearer(TOKEN), "Origin": origin}
        reply = client.request(method, path, json=body, headers=headers)
        assert reply.status_code == 403, (origin, reply.text)
        assert "another site" in reply.json()["detail"]
    assert (session.params, session.version, session.servo.status().stream.state) == before
    # The server's own page (same Origin as Host) with the token is let through.
    reply = client.request(method, path, json=body, headers={**bearer(TOKEN), "Origin": BASE})
    assert reply.status_code == 200, reply.text
    if path == "/api/gait":
        assert session.params == GaitParams(stride_m=0.06)


@pytest.mark.parametrize("route", ["connect", "upload"])
def test_the_first_servo_link_names_keep_the_token_rule(remote, route):
    session, client = remote
    body = {"backend": "sim"} if route == "connect" else {"cycles": 1}
    for headers in ({}, bearer("wrong"), {**FOREIGN, **bearer(TOKEN)}):
        reply = client.post(f"/api/robot/{route}", json=body, headers=headers)
        assert reply.status_code in (401, 403), reply.text
    assert session.servo.status().stream.frames_sent == 0
    reply = client.post(f"/api/robot/{route}", json=body, headers=bearer(TOKEN))
    assert reply.status_code == 200, reply.text


@ANYONE
def test_the_first_stop_name_still_stops_without_the_token(remote, headers):
    session, client = remote
    assert client.post(
        "/api/servo-link/upload", json={"cycles": None}, headers=bearer(TOKEN)
    ).is_success
    wait_until(lambda: session.servo.status().stream.frames_sent > 0, what="streaming")
    reply = client.post("/api/robot/stop", json={"relax": False}, headers=headers)
    assert reply.status_code == 200, reply.text
    assert session.servo.status().stream.state is StreamState.STOPPED
    assert client.get("/api/robot").json() == client.get("/api/servo-link").json()


def test_the_first_names_are_aliases_out_of_the_schema(remote):
    _, client = remote
    paths = client.get("/openapi.json").json()["paths"]
    assert {"/api/servo-link", "/api/servo-link/stop", "/api/servo-link/relax"} <= set(paths)
    assert not [
        path
        for path in paths
        if path == "/api/robot" or (path.startswith("/api/robot/") and path != "/api/robot/model")
    ]
