"""Wrong tokens are counted per address: after ten in a minute every token from that address
is refused unseen (429, with the wait), on the API, the drive websocket and the designer; no
token at all is not a guess, and the emergency stop never asks for one."""

from __future__ import annotations

import httpx
import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from app.access.wrong_tokens import MAX_WRONG, WrongTokens
from app.api import ApiSettings, create_app
from app.runtime.session import Session
from tests.support.api_helpers import bearer, session_in
from tests.support.viser_client import try_to_set
from tests.unit.ui.test_designer_origin import remote_designer

TOKEN = "the-right-token"
BASE = "http://192.168.1.5:8000"


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 1000.0

    def __call__(self) -> float:
        return self.now_s


def test_the_count_is_per_address_and_the_wait_ends_with_the_window():
    clock = FakeClock()
    wrong = WrongTokens(max_wrong=3, window_s=60.0, clock=clock)
    for _ in range(2):
        wrong.record("10.0.0.7")
        clock.now_s += 10.0
    assert wrong.refusal("10.0.0.7") is None
    wrong.record("10.0.0.7")  # the third in 20 s
    assert wrong.refusal("10.0.0.7") == "too many wrong tokens from 10.0.0.7: try again in 40 s"
    assert wrong.refusal("10.0.0.8") is None  # another address is not held back
    clock.now_s += 39.5
    assert wrong.wait_s("10.0.0.7") == pytest.approx(0.5)
    clock.now_s += 0.5  # the first guess leaves the window
    assert wrong.refusal("10.0.0.7") is None


@pytest.fixture
def remote(tmp_path):
    clock = FakeClock()
    settings = ApiSettings.for_host("0.0.0.0", token=TOKEN, wrong_tokens=WrongTokens(clock=clock))
    session = session_in(tmp_path / "robot")
    yield session, TestClient(create_app(session, settings), BASE), clock
    session.servo.disconnect()


def test_the_api_refuses_every_token_from_a_guesser_then_lets_it_try_again(remote):
    session, client, clock = remote
    for _ in range(MAX_WRONG):
        reply = client.patch("/api/gait", json={"stride_m": 0.06}, headers=bearer("guess"))
        assert reply.status_code == 401
    held = client.patch("/api/gait", json={"stride_m": 0.06}, headers=bearer(TOKEN))
    assert held.status_code == 429 and held.headers["retry-after"] == "60"
    assert held.json()["detail"] == "too many wrong tokens from testclient: try again in 60 s"
    assert session.params.stride_m == 0.1  # even the right token changed nothing
    # No token is not a guess; the emergency stop stays open.
    assert client.patch("/api/gait", json={"stride_m": 0.06}).status_code == 401
    assert client.post("/api/servo-link/stop", json={"relax": False}).status_code == 200
    clock.now_s += 60.0
    assert client.patch("/api/gait", json={"stride_m": 0.06}, headers=bearer(TOKEN)).is_success
    assert session.params.stride_m == 0.06


def test_the_drive_websocket_counts_the_same_guesses(remote):
    _session, client, clock = remote
    for _ in range(MAX_WRONG):
        client.put("/api/drive", json={"forward_mps": 0.0}, headers=bearer("guess"))
    with (
        pytest.raises(WebSocketDisconnect) as refused,
        client.websocket_connect("/api/drive/ws", headers=bearer(TOKEN)),
    ):
        pass
    assert refused.value.code == 1008 and "too many wrong tokens" in refused.value.reason
    clock.now_s += 60.0
    with client.websocket_connect("/api/drive/ws", headers=bearer(TOKEN)) as ws:
        assert ws.receive_json()["type"] == "status"


def test_the_designer_unlock_refuses_a_guesser_and_the_handshake_too():
    clock = FakeClock()
    with remote_designer(Session(), token=TOKEN, wrong_tokens=WrongTokens(clock=clock)) as designer:
        base = f"http://127.0.0.1:{designer.server.get_port()}"
        unlock = f"{base}/trotter/unlock"
        for _ in range(MAX_WRONG):
            assert httpx.get(unlock, headers=bearer("guess")).status_code == 401
        held = httpx.get(unlock, headers=bearer(TOKEN))
        assert held.status_code == 429 and "set-cookie" not in held.headers
        assert held.text.startswith("too many wrong tokens from 127.0.0.1: try again in 60 s")
        ws = base.replace("http", "ws")
        attempt = try_to_set(ws, "Stride (cm)", 6.0, headers=bearer(TOKEN))
        assert attempt.status == 429 and attempt.messages == []
        clock.now_s += 60.0
        assert httpx.get(unlock, headers=bearer(TOKEN)).status_code == 204
        attempt = try_to_set(ws, "Stride (cm)", 6.0, headers=bearer(TOKEN))
        assert attempt.status is None and attempt.sent_update
