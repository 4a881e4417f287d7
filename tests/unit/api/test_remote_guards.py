"""Off loopback: the emergency stop and relax are open to everyone (no token, any Origin), and
every other change from a page of another site is refused even when it carries the token."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.access.hosts import HostPolicy, is_loopback
from app.api import ApiSettings, create_app
from app.api.deps import EMERGENCY_PATHS
from app.planning.gait import GaitParams
from app.runtime.session import Session
from app.servo.streamer import StreamState
from tests.support.api_helpers import bearer, session_in
from tests.support.browser_helpers import wait_until
from tests.support.servo_emulator import PtyEmulator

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
@pytest.mark.parametrize("stop", ["/api/servo-link/stop", "/api/robot/stop"])  # and its first name
def test_stop_ends_a_stream_without_the_token(remote, headers, stop):
    session, client = remote
    assert client.post(
        "/api/servo-link/upload", json={"cycles": None}, headers=bearer(TOKEN)
    ).is_success
    wait_until(lambda: session.servo.status().stream.frames_sent > 0, what="streaming")
    reply = client.post(stop, json={"relax": False}, headers=headers)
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


def test_the_first_names_are_aliases_out_of_the_schema(remote):
    _, client = remote
    assert client.get("/api/robot").json() == client.get("/api/servo-link").json()
    paths = client.get("/openapi.json").json()["paths"]
    assert {"/api/servo-link", "/api/servo-link/stop", "/api/servo-link/relax"} <= set(paths)
    assert not [
        path
        for path in paths
        if path == "/api/robot" or (path.startswith("/api/robot/") and path != "/api/robot/model")
    ]


# --- found untested by a mutation run -------------------------------------------------------------
# The API's guards at their edges, found untested by a mutation run (tests/mutation): the
# Origin rule for odd origins, the body limit exactly at its size and for a malformed length, the
# 401's challenge header, the loopback range, the token's length, and the documented errors.


REMOTE = ApiSettings(host="0.0.0.0", token="T" * 32)


LOOPBACK = HostPolicy.for_bind("127.0.0.1")
AT_8000 = ("127.0.0.1", 8000)


def test_an_origin_or_a_host_in_capitals_is_the_same_site():
    assert LOOPBACK.origin_refusal("http://LOCALHOST:8000", AT_8000) is None
    assert LOOPBACK.host_refusal(["LocalHost:8000"], AT_8000) is None
    named = HostPolicy.for_bind("robot.lan")
    assert named.origin_refusal("http://ROBOT.lan:8000", ("192.168.1.5", 8000)) is None
    assert named.host_refusal(["ROBOT.LAN:8000"], ("192.168.1.5", 8000)) is None


@pytest.mark.parametrize("origin", ["null", "file://", "http://[::1"])
@pytest.mark.parametrize("local", [None, ("0.0.0.0", 8000), AT_8000])
def test_an_origin_with_no_site_in_it_is_refused_off_loopback_too(origin, local):
    assert HostPolicy.for_bind("0.0.0.0").origin_refusal(origin, local) == (
        f"a page of another site ({origin}) is refused"
    )


def test_the_refusal_quotes_at_most_100_characters_of_the_origin():
    origin = "http://" + "a" * 200 + ".example"
    message = LOOPBACK.origin_refusal(origin, AT_8000)
    assert message == f"a page of another site ({origin[:100]}) is refused"
    host = "a" * 200 + ".example:8000"
    assert repr(host[:100]) in (LOOPBACK.host_refusal([host], AT_8000) or "")


def _gait_patch(client: TestClient, size: int, **headers: str):
    body = b'{"stride_m": 0.09}'
    body += b" " * (size - len(body))  # JSON allows trailing white space
    return client.patch(
        "/api/gait", content=body, headers={"content-type": "application/json", **headers}
    )


def test_a_body_of_exactly_the_limit_is_accepted_one_byte_more_is_not(session: Session):
    client = TestClient(create_app(session, ApiSettings(max_body_bytes=1000)))
    assert _gait_patch(client, 1000).status_code == 200
    assert session.params.stride_m == 0.09
    over = _gait_patch(client, 1001)
    assert over.status_code == 413
    assert over.json() == {"detail": "request body over 1000 bytes"}


def test_a_chunked_body_of_exactly_the_limit_is_accepted(session: Session):
    client = TestClient(create_app(session, ApiSettings(max_body_bytes=1000)))
    body = b'{"stride_m": 0.08}' + b" " * (1000 - 18)

    def chunks(data: bytes):
        for start in range(0, len(data), 300):
            yield data[start : start + 300]

    headers = {"content-type": "application/json"}
    reply = client.patch("/api/gait", content=chunks(body), headers=headers)
    assert reply.status_code == 200 and session.params.stride_m == 0.08
    reply = client.patch("/api/gait", content=chunks(body + b" "), headers=headers)
    assert reply.status_code == 413
    assert reply.json() == {"detail": "request body over 1000 bytes"}


# b"\xb2" reaches the app as "²": a digit to str.isdigit, but not one int() reads.
@pytest.mark.parametrize("length", [b"12a", b"-1", b"\xb2", b"1e3"])
def test_a_malformed_content_length_is_413_not_a_crash(client: TestClient, length: bytes):
    reply = client.patch(
        "/api/gait",
        content=b'{"stride_m": 0.09}',
        headers={"content-type": "application/json", "content-length": length},
    )
    assert reply.status_code == 413
    assert reply.json() == {"detail": f"request body over {64 * 1024} bytes"}


def test_a_read_with_a_declared_body_over_the_limit_is_refused_too(client: TestClient):
    reply = client.request("GET", "/api/health", headers={"content-length": str(10**6)})
    assert reply.status_code == 413


def test_a_missing_or_wrong_token_gets_the_bearer_challenge(session: Session):
    client = TestClient(create_app(session, REMOTE))
    for headers in ({}, {"Authorization": "Bearer wrong"}, {"Authorization": "Basic T"}):
        reply = client.patch("/api/gait", json={"stride_m": 0.05}, headers=headers)
        assert reply.status_code == 401
        assert reply.headers["www-authenticate"] == "Bearer"
        assert reply.json() == {
            "detail": "this server needs 'Authorization: Bearer <token>' for changes"
        }
    assert session.params == GaitParams()


def test_all_of_127_0_0_0_8_is_loopback_and_nothing_else_is():
    for host in ("127.0.0.1", "127.0.0.2", "127.255.255.254", "localhost", "::1"):
        assert is_loopback(host), host
    for host in ("0.0.0.0", "128.0.0.1", "10.127.0.1", "localhost.example", "::", "127.0.0.1.x"):
        assert not is_loopback(host), host
    assert ApiSettings.for_host("127.1.2.3").token is None


def test_a_generated_token_is_24_random_bytes_url_safe():
    tokens = {ApiSettings.for_host("0.0.0.0").token for _ in range(5)}
    assert len(tokens) == 5
    for token in tokens:
        assert token is not None and len(token) == 32  # base64 of 24 bytes
        assert set(token) <= set("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_")


def test_the_schema_documents_the_guards_errors_on_every_change(client: TestClient):
    paths = client.get("/openapi.json").json()["paths"]
    changes = [
        (path, method, operation)
        for path, item in paths.items()
        for method, operation in item.items()
        if method in ("post", "put", "patch", "delete")
    ]
    assert changes
    for path, method, operation in changes:
        # The emergency stop and relax need neither the token nor the Origin (deps.py).
        codes = ("413", "421") if path in EMERGENCY_PATHS else ("401", "403", "413", "421")
        for code in codes:
            documented = operation["responses"].get(code)
            assert documented is not None, (path, method, code)
            assert documented["description"], (path, method, code)
            schema = documented["content"]["application/json"]["schema"]
            assert schema == {"$ref": "#/components/schemas/ErrorDetail"}, (path, method, code)
