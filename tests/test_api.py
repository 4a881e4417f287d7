"""The REST API: gait routes, plan downloads, validation, the token guard and the size limit."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from app.api import ApiSettings, create_app
from app.api.server import ApiServer
from app.gait import GaitParams
from app.session import Session
from tests.browser_helpers import free_port


def test_health(client: TestClient):
    reply = client.get("/api/health")
    assert reply.status_code == 200
    assert reply.json()["status"] == "ok"


def test_put_gait_changes_the_shared_session(client: TestClient, session: Session):
    seen = []
    session.subscribe(lambda change: seen.append(change.source))
    reply = client.put("/api/gait", json={"stride_m": 0.12, "keyframes": 30})
    assert reply.status_code == 200
    assert reply.json()["params"]["stride_m"] == 0.12
    assert session.params.stride_m == 0.12 and session.params.keyframes == 30
    assert session.params.period_s == 1.0  # untouched fields stay
    assert seen == ["api"]
    assert client.get("/api/gait").json()["params"]["keyframes"] == 30


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"period_s": -1}, "period_s"),
        ({"duty": 1.0}, "duty"),
        ({"keyframes": 1}, "keyframes"),
        ({"stride_m": "far"}, "stride_m"),
        ({"warp": 9}, "warp"),
        ({"phase_offsets": [0, 0.5, 0, 1.5]}, "phase_offsets"),
    ],
)
def test_bad_values_get_422_naming_the_field(client, session, body, field):
    before = session.params
    reply = client.put("/api/gait", json=body)
    assert reply.status_code == 422
    locations = [error["loc"] for error in reply.json()["detail"]]
    assert any(field in loc for loc in locations), locations
    assert session.params == before


def test_non_json_body_is_422(client):
    reply = client.put("/api/gait", content=b"{nope", headers={"content-type": "application/json"})
    assert reply.status_code == 422


def test_plan_matches_the_cli_json(client: TestClient, session: Session):
    session.update(stride_m=0.08)
    document = client.get("/api/plan").json()
    assert document == session.plan.to_dict()
    assert document["params"]["stride_m"] == 0.08
    csv = client.get("/api/plan.csv")
    assert csv.headers["content-type"].startswith("text/csv")
    lines = csv.text.strip().splitlines()
    assert len(lines) == 1 + session.params.keyframes
    assert "RH_knee_rad" in lines[0]


def test_infeasible_put_is_applied_but_reported(client: TestClient, session: Session):
    feasible = session.active_plan
    reply = client.put("/api/gait", json={"swing_height_m": 0.08}).json()
    assert reply["feasible"] is False and reply["problem_count"] > 0
    assert reply["problems"][0]["message"].startswith("frame ")
    assert session.active_plan is feasible


def test_landing_page_links_designer_docs_and_downloads(client: TestClient):
    page = client.get("/")
    assert page.status_code == 200
    for target in ('href="/docs"', "/api/plan", "/api/plan.csv", "/api/export/c-header"):
        assert target in page.text
    assert client.get("/docs").status_code == 200
    assert "/api/gait" in client.get("/openapi.json").json()["paths"]


def test_token_guards_changes_off_loopback(session: Session):
    settings = ApiSettings.for_host("0.0.0.0")
    assert settings.token
    client = TestClient(create_app(session, settings))
    assert client.get("/api/gait").status_code == 200  # reading needs no token
    assert client.put("/api/gait", json={"stride_m": 0.05}).status_code == 401
    wrong = {"Authorization": "Bearer nope"}
    assert client.put("/api/gait", json={"stride_m": 0.05}, headers=wrong).status_code == 401
    assert session.params == GaitParams()
    right = {"Authorization": f"Bearer {settings.token}"}
    assert client.put("/api/gait", json={"stride_m": 0.05}, headers=right).status_code == 200
    assert session.params.stride_m == 0.05


def test_loopback_needs_no_token():
    assert ApiSettings.for_host("127.0.0.1").token is None
    assert ApiSettings.for_host("0.0.0.0", token="given").token == "given"


def test_oversized_body_is_refused(client: TestClient, session: Session):
    big = b'{"stride_m": 0.1, "pad": "' + b"x" * 70_000 + b'"}'
    reply = client.put("/api/gait", content=big, headers={"content-type": "application/json"})
    assert reply.status_code == 413
    assert session.params == GaitParams()


def test_real_uvicorn_server_on_loopback(session: Session):
    server = ApiServer(create_app(session, ApiSettings()), "127.0.0.1", free_port())
    server.start()
    try:
        with httpx.Client(base_url=server.url, timeout=5) as http:
            assert http.get("/api/health").json()["status"] == "ok"
            assert http.put("/api/gait", json={"duty": 0.6}).status_code == 200
        assert session.params.duty == 0.6
    finally:
        server.stop()


def test_chunked_bodies_are_size_limited_too(session: Session):
    """A body without Content-Length (chunked) is counted as it arrives."""
    server = ApiServer(create_app(session, ApiSettings()), "127.0.0.1", free_port())
    server.start()

    def chunks(parts: list[bytes]):
        yield from parts

    try:
        with httpx.Client(base_url=server.url, timeout=10) as http:
            small = http.put(
                "/api/gait",
                content=chunks([b'{"stride_m":', b" 0.07}"]),
                headers={"content-type": "application/json"},
            )
            assert small.status_code == 200, small.text
            assert session.params.stride_m == 0.07
            big = http.put(
                "/api/gait",
                content=chunks([b'{"stride_m": 0.05, "pad": "'] + [b"x" * 8192] * 10 + [b'"}']),
                headers={"content-type": "application/json"},
            )
            assert big.status_code == 413 and "over 65536 bytes" in big.json()["detail"]
            assert session.params.stride_m == 0.07
            assert http.get("/api/health").status_code == 200  # the server is fine after it
    finally:
        server.stop()


def _listening_addresses(port: int) -> set[str]:
    """Local addresses in LISTEN state on ``port``, from /proc/net/tcp and tcp6 (Linux)."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            address, port_hex = local.split(":")
            if state == "0A" and int(port_hex, 16) == port:
                found.add(address)
    return found


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc/net/tcp")
def test_trotter_serve_listens_on_loopback_only_by_default():
    designer_port, api_port = free_port(), free_port()
    command = [sys.executable, "-m", "app", "serve", "--port", str(designer_port)]
    process = subprocess.Popen(
        [*command, "--api-port", str(api_port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        lines = []
        for line in process.stdout:
            lines.append(line)
            if line.lstrip().startswith("Trotter API:"):
                break
        output = "".join(lines)
        assert f"http://127.0.0.1:{designer_port}" in output, output
        assert f"http://127.0.0.1:{api_port}/docs" in output, output
        assert "token" not in output
        for port in (designer_port, api_port):
            addresses = _listening_addresses(port)
            assert addresses == {"0100007F"}, (port, addresses)  # 127.0.0.1, nothing else
        with httpx.Client(base_url=f"http://127.0.0.1:{api_port}", timeout=5) as http:
            assert http.put("/api/gait", json={"duty": 0.55}).status_code == 200  # no token
            assert http.get("/api/gait").json()["params"]["duty"] == 0.55
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5)


@pytest.mark.parametrize(
    ("content", "content_type"),
    [
        (b"Infinity", "application/json"),
        (b'{"stride_m": NaN}', "application/json"),
        (b'{"stride_m": -Infinity}', "application/json"),
        (b"\x9e\xf1 not utf-8", "text/plain"),
        (b"\x80", "application/json"),
    ],
)
def test_bodies_that_cannot_be_echoed_as_json_still_get_a_clear_error(
    client, content, content_type
):
    """Found by the fuzz test: a 422 that echoes Infinity or raw bytes used to be a 500."""
    reply = client.put("/api/gait", content=content, headers={"content-type": content_type})
    assert reply.status_code in (400, 422), reply.text
    assert reply.json()["detail"]
