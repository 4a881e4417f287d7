"""The drive routes: status, command, start and stop on the sim, one-line 422s, the WebSocket,
the drive page, and the token and Origin rules off loopback for every one of them."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from app.api import ApiSettings, create_app
from app.servo.streamer import StreamState
from tests.support.api_helpers import bearer, session_in
from tests.support.browser_helpers import wait_until

TOKEN = "the-token"
BASE = "http://192.168.1.5:8000"


def test_put_start_and_stop_drive_the_sim(client, session):
    status = client.get("/api/drive").json()
    assert status["active"] is False and status["standing"] is True
    assert status["deadman_s"] == 0.5
    reply = client.put("/api/drive", json={"forward_mps": 0.1, "yaw_rate_rad_s": 0.2})
    assert reply.status_code == 200, reply.text
    assert reply.json()["command"] == {
        "forward_mps": 0.1,
        "lateral_mps": 0.0,
        "yaw_rate_rad_s": 0.2,
        "gait": "trot",
    }
    started = client.post("/api/drive/start")
    assert started.status_code == 200 and started.json()["active"] is True

    def walking() -> bool:  # each PUT also keeps the dead-man, however slow this machine is
        put = client.put("/api/drive", json={"forward_mps": 0.1, "yaw_rate_rad_s": 0.2})
        return put.json()["frames_sent"] >= 6 and put.json()["standing"] is False

    wait_until(walking, what="walking")
    status = client.get("/api/drive").json()
    assert status["commanded"]["forward_mps"] > 0
    assert status["body_pose"]["x_m"] > 0 and status["keyframe_interval_s"] == 0.05
    # An upload is refused while driving, and driving while an upload streams.
    assert client.post("/api/servo-link/upload", json={"cycles": 1}).status_code == 409
    stopping = client.post("/api/drive/stop").json()
    assert stopping["stopping"] is True
    final = session.servo.wait(10)
    assert final.state is StreamState.DONE
    status = client.get("/api/drive").json()
    assert status["active"] is False and status["standing"] is True
    assert client.post("/api/servo-link/upload", json={"cycles": None}).status_code == 200
    refused = client.post("/api/drive/start")
    assert refused.status_code == 409 and "stop first" in refused.json()["detail"]
    session.stop()


@pytest.mark.parametrize(
    ("body", "named"),
    [
        ({"forward_mps": 2.0}, "forward_mps"),
        ({"lateral_mps": "left"}, "lateral_mps"),
        ({"yaw_rate_rad_s": None}, "yaw_rate_rad_s"),
        ({"forward_mps": True}, "forward_mps"),
        ({"lateral_mps": "0.1"}, "lateral_mps"),
        ({"gait": "gallop"}, "gait"),
        ({"gait": "pronk"}, "no foot on the ground"),
        ({"forward": 0.1}, "forward"),
        ([0.1, 0, 0], "body"),
    ],
)
def test_a_bad_command_is_a_422_with_one_line_naming_the_field(client, session, body, named):
    before = client.get("/api/drive").json()["command"]
    reply = client.put("/api/drive", json=body)
    assert reply.status_code == 422
    detail = reply.json()["detail"]
    assert isinstance(detail, str) and "\n" not in detail and named in detail
    errors = reply.json()["errors"]  # pydantic's list beside it, each error located
    assert errors and all(error["loc"][0] == "body" for error in errors)
    assert client.get("/api/drive").json()["command"] == before


def test_the_websocket_takes_commands_pings_start_and_stop(client, session):
    with client.websocket_connect("/api/drive/ws") as socket:
        assert socket.receive_json()["type"] == "status"
        socket.send_json({"forward_mps": 0.05, "lateral_mps": 0.02})
        status = socket.receive_json()
        assert status["command"]["lateral_mps"] == 0.02 and status["active"] is False
        socket.send_json({"type": "start"})
        assert socket.receive_json()["active"] is True
        for bad, named in (
            ({"type": "fly"}, "unknown type"),
            ({"forward_mps": 9}, "forward_mps"),
            ("[1, 2]", "JSON object"),
            ("{nope", "not JSON"),
        ):
            if isinstance(bad, str):
                socket.send_text(bad)
            else:
                socket.send_json(bad)
            reply = socket.receive_json()
            while reply["type"] == "status":  # the 10 Hz status may come first
                reply = socket.receive_json()
            assert reply["type"] == "error" and named in reply["detail"], reply
            assert "\n" not in reply["detail"]
        socket.send_json({"type": "ping"})
        wait_until(lambda: session.drive.status().frames_sent > 5, what="driving")
        socket.send_json({"type": "stop"})
        wait_until(lambda: not session.drive.status().active, what="stopped at a stand")
    assert session.drive.last_frame.standing


def test_the_drive_page_is_served(client):
    page = client.get("/drive")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    assert "drive" in page.text.lower()


@pytest.fixture
def remote(tmp_path):
    session = session_in(tmp_path / "robot")
    client = TestClient(create_app(session, ApiSettings.for_host("0.0.0.0", token=TOKEN)), BASE)
    yield session, client
    session.servo.disconnect()


def test_off_loopback_the_drive_needs_the_token_and_its_stop_does_not(remote):
    session, client = remote
    for method, path, body in (
        ("put", "/api/drive", {"forward_mps": 0.1}),
        ("post", "/api/drive/start", None),
    ):
        for headers in ({}, bearer("wrong")):
            assert client.request(method, path, json=body, headers=headers).status_code == 401
        foreign = {**bearer(TOKEN), "Origin": "http://evil.example"}
        assert client.request(method, path, json=body, headers=foreign).status_code == 403
    assert session.drive.status().command.forward_mps == 0.0
    assert not session.drive.status().active
    assert client.post("/api/drive/start", headers=bearer(TOKEN)).status_code == 200
    # The stop needs nothing, from anyone.
    reply = client.post("/api/drive/stop", headers={"Origin": "http://evil.example"})
    assert reply.status_code == 200 and reply.json()["stopping"] is True
    wait_until(lambda: not session.drive.status().active, what="stopped")


@pytest.mark.parametrize(
    ("protocols", "headers"),
    [
        ([], {}),
        (["trotter-drive", "bearer.wrong"], {}),
        ([], bearer("wrong")),
        (["trotter-drive", f"bearer.{TOKEN}"], {"Origin": "http://evil.example"}),
        ([], {**bearer(TOKEN), "Origin": "http://evil.example"}),
    ],
    ids=["no token", "wrong subprotocol token", "wrong bearer", "foreign page", "foreign bearer"],
)
def test_off_loopback_the_websocket_is_refused_without_the_token_or_from_another_site(
    remote, protocols, headers
):
    session, client = remote
    with (
        pytest.raises(WebSocketDisconnect) as refused,
        client.websocket_connect("/api/drive/ws", protocols, headers=headers),
    ):
        pass
    assert refused.value.code == 1008
    assert session.drive.status().command.forward_mps == 0.0


@pytest.mark.parametrize(
    ("protocols", "headers"),
    [
        # The test client's websockets arrive at testserver:80, whatever its base URL.
        (["trotter-drive", f"bearer.{TOKEN}"], {"Origin": "http://testserver"}),
        ([], bearer(TOKEN)),
    ],
    ids=["own page, subprotocol token", "bearer, no browser"],
)
def test_off_loopback_the_websocket_drives_with_the_token(remote, protocols, headers):
    _, client = remote
    with client.websocket_connect("/api/drive/ws", protocols, headers=headers) as socket:
        assert socket.accepted_subprotocol == ("trotter-drive" if protocols else None)
        socket.receive_json()
        socket.send_json({"forward_mps": 0.04})
        assert socket.receive_json()["command"]["forward_mps"] == 0.04


def test_on_loopback_a_page_of_another_site_cannot_open_the_websocket(client, session):
    with (
        pytest.raises(WebSocketDisconnect),
        client.websocket_connect("/api/drive/ws", headers={"Origin": "http://evil.example"}),
    ):
        pass
    own = {"Origin": "http://127.0.0.1"}  # a loopback name and the port it arrived at (80)
    with client.websocket_connect("/api/drive/ws", headers=own) as socket:
        assert socket.receive_json()["type"] == "status"
