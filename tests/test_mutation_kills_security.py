"""The API's guards at their edges, found untested by a mutation run (tests/mutation): the
Origin rule for odd origins, the body limit exactly at its size and for a malformed length, the
401's challenge header, the loopback range, the token's length, and the documented errors."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.access.hosts import HostPolicy, is_loopback
from app.api import ApiSettings, create_app
from app.api.deps import EMERGENCY_PATHS
from app.planning.gait import GaitParams
from app.runtime.session import Session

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
