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
from app.planning.gait import GaitParams
from app.runtime.session import Session
from tests.support.browser_helpers import free_port


def test_health(client: TestClient):
    reply = client.get("/api/health")
    assert reply.status_code == 200
    assert reply.json()["status"] == "ok"


def test_get_change_one_value_put_it_back(client: TestClient, session: Session):
    seen = []
    session.subscribe(lambda change: seen.append(change.source))
    gait = client.get("/api/gait").json()
    assert gait == GaitParams().model_dump(mode="json")  # exactly the parameters, nothing else
    gait["stride_m"] = 0.12
    reply = client.put("/api/gait", json=gait)
    assert reply.status_code == 200, reply.text
    assert reply.json() == gait
    assert client.get("/api/gait").json() == gait
    assert session.params == GaitParams(stride_m=0.12)
    assert seen == ["api"]
    gait["knee_sign"] = [1, -1, 1, 1]  # the tuples round-trip as lists too
    assert client.put("/api/gait", json=gait).json() == gait
    assert session.params.knee_sign == (1, -1, 1, 1)


def test_put_replaces_the_whole_set(client: TestClient, session: Session):
    session.update(duty=0.6, keyframes=30)
    wanted = GaitParams(stride_m=0.08, period_s=1.5)
    reply = client.put("/api/gait", json=wanted.model_dump(mode="json"))
    assert reply.status_code == 200, reply.text
    assert session.params == wanted  # duty and keyframes are the new set's, not the old ones


def test_put_with_fields_missing_is_422_naming_them(client: TestClient, session: Session):
    session.update(duty=0.6)
    before = session.params
    reply = client.put("/api/gait", json={"stride_m": 0.08, "duty": 0.7})
    assert reply.status_code == 422
    errors = reply.json()["errors"]
    missing = {error["loc"][-1] for error in errors if error["type"] == "missing"}
    assert missing == set(GaitParams.model_fields) - {"stride_m", "duty"}
    assert all("PATCH" in error["msg"] for error in errors)
    assert session.params == before


def test_patch_merges_a_subset(client: TestClient, session: Session):
    seen = []
    session.subscribe(lambda change: seen.append(change.source))
    reply = client.patch("/api/gait", json={"stride_m": 0.12, "keyframes": 30})
    assert reply.status_code == 200, reply.text
    assert reply.json() == {
        **GaitParams().model_dump(mode="json"),
        "stride_m": 0.12,
        "keyframes": 30,
    }
    assert session.params == GaitParams(stride_m=0.12, keyframes=30)
    reply = client.patch("/api/gait", json={"duty": 0.6})
    assert session.params == GaitParams(stride_m=0.12, keyframes=30, duty=0.6)  # earlier stay
    assert client.get("/api/gait").json() == reply.json()
    assert client.patch("/api/gait", json={}).json() == reply.json()  # nothing to change
    assert seen == ["api", "api"]


BAD_VALUES = [
    ({"period_s": -1}, "period_s"),
    ({"duty": 1.0}, "duty"),
    ({"keyframes": 1}, "keyframes"),
    ({"keyframes": 20.5}, "keyframes"),
    ({"stride_m": "far"}, "stride_m"),
    ({"stride_m": None}, "stride_m"),
    ({"warp": 9}, "warp"),
    ({"phase_offsets": [0, 0.5, 0, 1.5]}, "phase_offsets"),
    ({"knee_sign": [1, 1, 0, 1]}, "knee_sign"),
]


@pytest.mark.parametrize(("body", "field"), BAD_VALUES)
@pytest.mark.parametrize("method", ["PUT", "PATCH"])
def test_bad_values_get_422_naming_the_field(client, session, method, body, field):
    session.update(stride_m=0.09)
    before = session.params
    # PUT: the whole current set with the one bad value; PATCH: the bad value alone.
    whole = {**before.model_dump(mode="json"), **body} if method == "PUT" else body
    reply = client.request(method, "/api/gait", json=whole)
    assert reply.status_code == 422
    locations = [error["loc"] for error in reply.json()["errors"]]
    assert locations and all(loc == ["body", field] for loc in locations), locations
    detail = reply.json()["detail"]  # one line for the user, naming the field
    assert detail.startswith(f"{field}: ") and "\n" not in detail, detail
    assert session.params == before
    assert client.get("/api/gait").json() == before.model_dump(mode="json")


def test_a_field_name_with_a_newline_is_quoted_in_the_one_line_detail(client):
    """Found by the fuzz test: the detail names the field, and stays one line."""
    reply = client.patch("/api/gait", json={"stride\nm": 0.1})
    assert reply.status_code == 422
    assert reply.json()["detail"] == '"stride\\nm": Extra inputs are not permitted'
    assert reply.json()["errors"][0]["loc"] == ["body", "stride\nm"]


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


def test_infeasible_change_is_applied_and_the_plan_says_why(client: TestClient, session: Session):
    feasible = session.active_plan
    reply = client.patch("/api/gait", json={"swing_height_m": 0.08})
    assert reply.status_code == 200 and reply.json()["swing_height_m"] == 0.08
    plan = client.get("/api/plan").json()
    assert plan["feasible"] is False and plan["problems"]
    assert plan["problems"][0]["message"].startswith("frame ")
    assert session.active_plan is feasible


def test_landing_page_links_designer_docs_and_downloads(client: TestClient):
    page = client.get("/")
    assert page.status_code == 200
    for target in ('href="/docs"', "/api/plan", "/api/plan.csv", "/api/export/c-header"):
        assert target in page.text
    assert client.get("/docs").status_code == 200
    gait = client.get("/openapi.json").json()["paths"]["/api/gait"]
    assert {"get", "put", "patch"} <= set(gait)
    for method in ("put", "patch"):  # the documented semantics
        assert "PATCH" in gait["put"]["description"] and "422" in gait[method]["description"]


def test_token_guards_changes_off_loopback(session: Session):
    settings = ApiSettings.for_host("0.0.0.0")
    assert settings.token
    client = TestClient(create_app(session, settings))
    assert client.get("/api/gait").status_code == 200  # reading needs no token
    whole = GaitParams(stride_m=0.05).model_dump(mode="json")
    for method, body in (("PUT", whole), ("PATCH", {"stride_m": 0.05})):
        assert client.request(method, "/api/gait", json=body).status_code == 401
        wrong = {"Authorization": "Bearer nope"}
        assert client.request(method, "/api/gait", json=body, headers=wrong).status_code == 401
    assert session.params == GaitParams()
    right = {"Authorization": f"Bearer {settings.token}"}
    assert client.put("/api/gait", json=whole, headers=right).status_code == 200
    assert session.params.stride_m == 0.05
    body = {"stride_m": 0.06}
    assert client.patch("/api/gait", json=body, headers=right).status_code == 200
    assert session.params.stride_m == 0.06


def test_loopback_needs_no_token():
    assert ApiSettings.for_host("127.0.0.1").token is None
    assert ApiSettings.for_host("0.0.0.0", token="given").token == "given"


def test_oversized_body_is_refused(client: TestClient, session: Session):
    big = b'{"stride_m": 0.1, "pad": "' + b"x" * 70_000 + b'"}'
    reply = client.patch("/api/gait", content=big, headers={"content-type": "application/json"})
    assert reply.status_code == 413
    assert session.params == GaitParams()


def test_real_uvicorn_server_on_loopback(session: Session):
    server = ApiServer(create_app(session, ApiSettings()), "127.0.0.1", free_port())
    server.start()
    try:
        with httpx.Client(base_url=server.url, timeout=5) as http:
            assert http.get("/api/health").json()["status"] == "ok"
            assert http.patch("/api/gait", json={"duty": 0.6}).status_code == 200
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
            small = http.patch(
                "/api/gait",
                content=chunks([b'{"stride_m":', b" 0.07}"]),
                headers={"content-type": "application/json"},
            )
            assert small.status_code == 200, small.text
            assert session.params.stride_m == 0.07
            big = http.patch(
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
            assert http.patch("/api/gait", json={"duty": 0.55}).status_code == 200  # no token
            assert http.get("/api/gait").json()["duty"] == 0.55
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
    assert isinstance(reply.json()["detail"], str) and "\n" not in reply.json()["detail"]
