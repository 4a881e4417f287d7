"""Who may reach the servers (issue 18): loopback decided exactly, the Host rule (DNS rebinding)
and the Origin rule on the API, the drive websocket and the designer, the serial port rule, one
token per drive handshake, no proxy headers, and no framing of the API's pages.

The rules case by case, then through the test client, real uvicorn and a real designer."""

from __future__ import annotations

import base64
import os
import socket
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import httpx
import pytest
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketDenialResponse
from starlette.websockets import WebSocketDisconnect

from app.access.hosts import HostPolicy, is_loopback
from app.access.ports import serial_port_refusal
from app.access.wrong_tokens import MAX_WRONG
from app.api import ApiSettings, create_app
from app.api.server import ApiServer
from app.runtime.session import Session
from tests.support.api_helpers import bearer, session_in
from tests.support.browser_helpers import free_port, running_designer, wait_until
from tests.support.viser_client import SUBPROTOCOL, try_to_set

TOKEN = "the-right-token"
MACHINE = socket.gethostname().lower()
FOREIGN_NAMES = ("127.0.0.1.evil.example", "localhost.evil.example", "evil.example")
AT_8000 = ("127.0.0.1", 8000)
LAN = ("192.168.1.5", 8000)  # a connection that arrived at this machine's LAN address


# --- the rules --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("host", "loopback"),
    [
        ("127.0.0.1", True),
        ("127.0.0.2", True),  # all of 127.0.0.0/8, by ipaddress
        ("127.255.255.254", True),
        ("localhost", True),
        ("LocalHost", True),
        ("::1", True),
        ("[::1]", True),
        ("::ffff:127.0.0.1", True),  # IPv4-mapped: the same address
        ("127.0.0.1.evil.example", False),  # a name that starts like loopback (the old rule)
        ("localhost.evil.example", False),
        ("127.evil.example", False),
        ("localhost.", False),
        ("127.1", False),  # ipaddress reads only dotted quads: a name, so off loopback
        ("0x7f000001", False),  # likewise; binding to it gets a token, the safe side
        ("0.0.0.0", False),
        ("::", False),
        ("[::1", False),
        ("", False),
        ("10.127.0.1", False),
    ],
)
def test_loopback_is_an_exact_name_or_an_address_in_127_0_0_0_8_or_1(host, loopback):
    assert is_loopback(host) is loopback


@pytest.mark.parametrize(
    ("bind", "host", "local", "allowed"),
    [
        ("127.0.0.1", "127.0.0.1:8000", AT_8000, True),
        ("127.0.0.1", "localhost:8000", AT_8000, True),
        ("127.0.0.1", "LOCALHOST:8000", AT_8000, True),
        ("127.0.0.1", "[::1]:8000", AT_8000, True),
        ("127.0.0.1", "127.0.0.1.evil.example:8000", AT_8000, False),
        ("127.0.0.1", "localhost.evil.example:8000", AT_8000, False),
        ("127.0.0.1", "evil.example:8000", AT_8000, False),
        ("127.0.0.1", "evil.example", AT_8000, False),
        ("127.0.0.1", "127.0.0.1:8001", AT_8000, False),  # another port is another server
        ("127.0.0.1", "127.0.0.1", AT_8000, False),  # no port is port 80
        ("127.0.0.1", "127.0.0.1:8000.evil.example", AT_8000, False),
        ("127.0.0.1", "evil.example@127.0.0.1:8000", AT_8000, False),
        ("127.0.0.1", "127.0.0.1:8000/x", AT_8000, False),
        ("127.0.0.1", "127.0.0.1 :8000", AT_8000, False),
        ("127.0.0.1", "", AT_8000, False),
        ("127.0.0.1", "0x7f000001:8000", AT_8000, False),
        ("127.0.0.1", "127.0.0.1:8000", None, False),  # nowhere to compare the port with
        ("0.0.0.0", "192.168.1.5:8000", LAN, True),  # the address the connection arrived at
        ("0.0.0.0", "192.168.1.5:8000", ("::ffff:192.168.1.5", 8000), True),  # dual stack
        ("0.0.0.0", "192.168.1.6:8000", LAN, False),
        ("0.0.0.0", f"{MACHINE}:8000", LAN, True),  # this machine's name
        ("0.0.0.0", "127.0.0.1:8000", LAN, True),
        ("0.0.0.0", "0.0.0.0:8000", LAN, True),  # the --host given, as a browser may open it
        ("127.0.0.1", "0.0.0.0:8000", LAN, False),  # not given: no wildcard on a loopback bind
        ("::", "[::]:8000", LAN, True),
        ("0.0.0.0", "not-this-machine.example:8000", LAN, False),  # a name it cannot know
        ("::", f"{MACHINE.upper()}:8000", LAN, True),
        ("192.168.1.5", "192.168.1.5:8000", LAN, True),  # --host
        ("robot.lan", "ROBOT.lan:8000", LAN, True),  # --host by name
        ("robot.lan", "robot.lan.evil.example:8000", LAN, False),
    ],
)
def test_host_rule(bind, host, local, allowed):
    refusal = HostPolicy.for_bind(bind).host_refusal([host], local)
    assert (refusal is None) is allowed, refusal
    if not allowed:
        assert "does not answer to" in refusal and "\n" not in refusal


def test_a_request_needs_exactly_one_host_header():
    policy = HostPolicy.for_bind("127.0.0.1")
    assert policy.host_refusal([], AT_8000) == "a request needs one Host header, not 0"
    two = ["127.0.0.1:8000", "127.0.0.1:8000"]
    assert policy.host_refusal(two, AT_8000) == "a request needs one Host header, not 2"


def test_wildcard_binds_know_this_machine_by_its_mdns_name_too():
    names = HostPolicy.for_bind("0.0.0.0").names
    assert MACHINE in names and "localhost" in names
    if "." not in MACHINE:
        assert f"{MACHINE}.local" in names
    assert HostPolicy.for_bind("127.0.0.1").names == {"localhost"}


AT_8080 = ("127.0.0.1", 8080)
LAN_8080 = ("192.168.1.5", 8080)


@pytest.mark.parametrize(
    ("origin", "local", "bind_host", "allowed"),
    [
        (None, AT_8080, "127.0.0.1", True),  # not a browser
        ("http://127.0.0.1:8080", AT_8080, "127.0.0.1", True),
        ("http://localhost:8080", AT_8080, "127.0.0.1", True),
        ("http://[::1]:8080", ("::1", 8080), "::1", True),
        ("https://LOCALHOST:8080", AT_8080, "127.0.0.1", True),
        ("http://127.0.0.1.evil.example:8080", AT_8080, "127.0.0.1", False),  # issue 18
        ("http://localhost.evil.example:8080", AT_8080, "127.0.0.1", False),
        ("http://localhost", AT_8080, "127.0.0.1", False),  # port 80
        ("http://localhost:8000", AT_8080, "127.0.0.1", False),  # the API's page
        ("http://evil.example:8080", AT_8080, "127.0.0.1", False),
        ("http://evil.example", AT_8080, "127.0.0.1", False),
        ("null", AT_8080, "127.0.0.1", False),
        ("file://", AT_8080, "127.0.0.1", False),
        ("ws://127.0.0.1:8080", AT_8080, "127.0.0.1", False),
        ("http://[::1", AT_8080, "127.0.0.1", False),
        ("http://127.0.0.1:8080/page", AT_8080, "127.0.0.1", False),  # not an Origin
        ("http://192.168.1.5:8080", LAN_8080, "192.168.1.5", True),  # --host
        ("http://192.168.1.5:8080", ("10.0.0.2", 8080), "192.168.1.5", True),
        ("http://192.168.1.5:8080", LAN_8080, "0.0.0.0", True),  # where it arrived
        (f"http://{MACHINE}:8080", LAN_8080, "0.0.0.0", True),
        ("http://robot.lan:8080", LAN_8080, "0.0.0.0", False),
        ("http://127.0.0.1:8080", LAN_8080, "0.0.0.0", True),
        ("http://evil.example", LAN_8080, "0.0.0.0", False),
        ("http://evil.example:8080", LAN_8080, "192.168.1.5", False),
    ],
)
def test_origin_rule(origin, local, bind_host, allowed):
    refusal = HostPolicy.for_bind(bind_host).origin_refusal(origin, local)
    assert (refusal is None) is allowed, refusal
    if not allowed:
        assert refusal == f"a page of another site ({origin}) is refused"


@pytest.mark.parametrize(
    ("port", "allowed", "with_flag"),
    [
        ("/dev/ttyUSB0", True, True),
        ("COM3", True, True),
        ("loop://", True, True),
        ("loop://?logging=debug", True, True),
        ("socket://127.0.0.1:18481", True, True),
        ("socket://127.0.0.2:18481", True, True),
        ("socket://localhost:5000", True, True),
        ("SOCKET://LOCALHOST:5000", True, True),
        ("socket://[::1]:5000", True, True),
        ("rfc2217://localhost:2217?timeout=1", True, True),
        ("spy:///dev/ttyUSB0", True, True),
        ("spy://socket://127.0.0.1:5000?color", True, True),
        ("socket://10.0.0.7:4000", False, True),
        ("socket://127.0.0.1.evil.example:4000", False, True),
        ("rfc2217://evil.example:2217", False, True),
        ("spy://socket://10.0.0.7:4000", False, True),
        ("socket://:4000", False, False),  # no host at all
        ("spy:///dev/ttyUSB0?file=/tmp/x", False, False),  # writes a file on the server
        ("spy:///dev/ttyUSB0?FILE=/tmp/x", False, False),
        ("hwgrep://.*", False, False),
        ("alt:///dev/ttyUSB0?class=PosixPollSerial", False, False),
        ("http://evil.example/", False, False),
        ("socket://[::1:5000", False, False),
    ],
)
def test_serial_port_rule(port, allowed, with_flag):
    refusal = serial_port_refusal(port)
    assert (refusal is None) is allowed, refusal
    assert (serial_port_refusal(port, allow_network_ports=True) is None) is with_flag
    if refusal is not None:
        assert "\n" not in refusal and len(refusal) < 300
    if not allowed and with_flag:
        assert "--allow-network-ports" in refusal


# --- the API, through the test client ---------------------------------------------------------

BASE = "http://127.0.0.1:8000"
READS = ("/api/gait", "/api/calibration", "/api/plan", "/api/servo-link", "/api/robots", "/")


@pytest.fixture
def loopback(tmp_path) -> Iterator[tuple[Session, TestClient]]:
    session = session_in(tmp_path / "robot")
    yield session, TestClient(create_app(session, ApiSettings()), BASE)
    session.servo.disconnect()


@pytest.mark.parametrize("name", FOREIGN_NAMES)
def test_the_api_answers_no_foreign_host_on_any_route(loopback, name):
    session, client = loopback
    for host in (f"{name}:8000", name):
        for path in READS:
            reply = client.get(path, headers={"Host": host})
            assert reply.status_code == 421, (host, path)
            assert "does not answer to" in reply.json()["detail"]
        rebound = {"Host": host, "Origin": f"http://{host}"}
        assert client.patch("/api/gait", json={"stride_m": 0.06}, headers=rebound).status_code == (
            421
        )
    assert session.params.stride_m == 0.1


def test_the_api_answers_its_real_names(loopback):
    session, client = loopback
    for host in ("127.0.0.1:8000", "localhost:8000", "LOCALHOST:8000", "[::1]:8000"):
        for path in READS:
            assert client.get(path, headers={"Host": host}).status_code == 200, (host, path)
        own = {"Host": host, "Origin": f"http://{host}"}
        assert client.patch("/api/gait", json={"stride_m": 0.07}, headers=own).status_code == 200
    assert session.params.stride_m == 0.07


@pytest.mark.parametrize("name", FOREIGN_NAMES[:2])
def test_a_page_of_a_name_that_starts_like_loopback_changes_nothing(loopback, name):
    session, client = loopback
    reply = client.patch(
        "/api/gait", json={"stride_m": 0.06}, headers={"Origin": f"http://{name}:8000"}
    )
    assert reply.status_code == 403
    assert reply.json()["detail"] == f"a page of another site (http://{name}:8000) is refused"
    assert session.params.stride_m == 0.1


@pytest.mark.parametrize("name", FOREIGN_NAMES[:2])
def test_the_drive_websocket_refuses_such_a_page_and_such_a_host(loopback, name):
    session, client = loopback
    # The test client's websockets arrive at testserver:80, whatever its base URL.
    with (
        pytest.raises(WebSocketDisconnect) as refused,
        client.websocket_connect("/api/drive/ws", headers={"Origin": f"http://{name}"}),
    ):
        pass
    assert refused.value.code == 1008 and "another site" in refused.value.reason
    with (
        pytest.raises(WebSocketDenialResponse) as denied,
        client.websocket_connect("/api/drive/ws", headers={"Host": name}),
    ):
        pass
    assert denied.value.status_code == 421
    assert "does not answer to" in denied.value.json()["detail"]
    for own in ("http://127.0.0.1", "http://localhost", "http://testserver"):
        with client.websocket_connect("/api/drive/ws", headers={"Origin": own}) as ws:
            assert ws.receive_json()["type"] == "status"
    assert session.drive.status().command.forward_mps == 0.0


def test_no_page_of_the_api_may_be_framed(loopback):
    _, client = loopback
    for path in ("/", "/drive", "/docs", "/api/health", "/openapi.json"):
        reply = client.get(path)
        assert reply.status_code == 200, path
        assert reply.headers["x-frame-options"] == "DENY", path
        assert reply.headers["content-security-policy"] == "frame-ancestors 'none'", path
    refused = client.get("/", headers={"Host": "evil.example"})
    assert refused.status_code == 421 and refused.headers["x-frame-options"] == "DENY"
    assert client.get("/drive").headers["content-type"].startswith("text/html")


# --- one token per drive handshake ------------------------------------------------------------


@pytest.fixture
def remote(tmp_path) -> Iterator[tuple[ApiSettings, TestClient]]:
    session = session_in(tmp_path / "robot")
    settings = ApiSettings.for_host("0.0.0.0", token=TOKEN)
    yield settings, TestClient(create_app(session, settings))
    session.servo.disconnect()


def _drive_refusal(client: TestClient, protocols: list[str], headers=None) -> str:
    with (
        pytest.raises(WebSocketDisconnect) as refused,
        client.websocket_connect("/api/drive/ws", protocols, headers=headers or {}),
    ):
        pass
    assert refused.value.code == 1008
    return refused.value.reason


def test_a_drive_handshake_offering_many_tokens_is_refused_unseen(remote):
    """Issue 18: three handshakes of 50 wrong tokens each once counted three guesses."""
    settings, client = remote
    for _ in range(3):
        many = ["trotter-drive", *(f"bearer.guess-{n}" for n in range(50))]
        assert "offer one token" in _drive_refusal(client, many)
    # The right one among others is refused too: many tokens never tell which one was right.
    assert "offer one token" in _drive_refusal(client, ["bearer.wrong", f"bearer.{TOKEN}"])
    assert "offer one token" in _drive_refusal(client, [f"bearer.{TOKEN}"], bearer("wrong"))
    assert settings.wrong_tokens.wait_s("testclient") == 0.0
    for _ in range(MAX_WRONG):  # one guess per handshake, each counted
        assert "needs" in _drive_refusal(client, ["trotter-drive", "bearer.guess"])
    reason = _drive_refusal(client, ["trotter-drive", f"bearer.{TOKEN}"])
    assert reason.startswith("too many wrong tokens from testclient")


# --- real servers -----------------------------------------------------------------------------


def raw_request(port: int, path: str, headers: dict[str, str]) -> tuple[int, bytes]:
    """Send one GET with exactly these headers (a browser's Host, a websocket upgrade) and read
    the status and the body (up to 64 KiB)."""
    head = [f"GET {path} HTTP/1.1", *(f"{name}: {value}" for name, value in headers.items())]
    with socket.create_connection(("127.0.0.1", port), timeout=20) as sock:
        sock.sendall(("\r\n".join(head) + "\r\n\r\n").encode())
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = sock.recv(65536)
            if not chunk:
                break
            data += chunk
        header_bytes, _, body = data.partition(b"\r\n\r\n")
        status = int(header_bytes.split(b" ", 2)[1])
        length = next(
            (
                int(line.split(b":", 1)[1])
                for line in header_bytes.split(b"\r\n")
                if line.lower().startswith(b"content-length:")
            ),
            0,
        )
        while status != 101 and len(body) < min(length, 65536):
            chunk = sock.recv(65536)
            if not chunk:
                break
            body += chunk
    return status, body


def upgrade(host: str, origin: str | None = None, protocol: str | None = None) -> dict[str, str]:
    headers = {
        "Host": host,
        "Upgrade": "websocket",
        "Connection": "Upgrade",
        "Sec-WebSocket-Key": base64.b64encode(os.urandom(16)).decode(),
        "Sec-WebSocket-Version": "13",
    }
    if origin is not None:
        headers["Origin"] = origin
    if protocol is not None:
        headers["Sec-WebSocket-Protocol"] = protocol
    return headers


@contextmanager
def api_server(tmp_path, settings: ApiSettings) -> Iterator[tuple[Session, int]]:
    session = session_in(tmp_path / "robot")
    port = free_port()
    settings.port = port
    server = ApiServer(create_app(session, settings), "127.0.0.1", port)
    server.start()
    try:
        yield session, port
    finally:
        server.stop()
        session.servo.disconnect()


def test_real_uvicorn_refuses_foreign_hosts_on_routes_and_the_drive_websocket(tmp_path):
    with api_server(tmp_path, ApiSettings()) as (session, port):
        for name in FOREIGN_NAMES:
            for path in READS:
                status, body = raw_request(port, path, {"Host": f"{name}:{port}"})
                assert status == 421 and b"does not answer to" in body, (name, path)
            status, body = raw_request(port, "/api/drive/ws", upgrade(f"{name}:{port}"))
            assert status == 421 and b"does not answer to" in body, name
            own_host = upgrade(f"127.0.0.1:{port}", origin=f"http://{name}:{port}")
            assert raw_request(port, "/api/drive/ws", own_host)[0] == 403, name
        for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}"):
            assert raw_request(port, "/api/robots", {"Host": host})[0] == 200, host
            own = upgrade(host, origin=f"http://{host}")
            assert raw_request(port, "/api/drive/ws", own)[0] == 101, host
        assert raw_request(port, "/api/gait", {"Host": f"127.0.0.1:{port + 1}"})[0] == 421
        assert session.params.stride_m == 0.1


def test_forwarded_addresses_do_not_reset_the_wrong_token_count(tmp_path):
    """Issue 18: uvicorn's default proxy headers let each guess come from a new address."""
    settings = ApiSettings.for_host("127.0.0.1", token=TOKEN)
    with (
        api_server(tmp_path, settings) as (session, port),
        httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as http,
    ):
        codes = []
        for n in range(30):
            headers = {**bearer(f"guess-{n}"), "X-Forwarded-For": f"203.0.113.{n + 1}"}
            codes.append(http.patch("/api/gait", json={"stride_m": 0.06}, headers=headers))
        assert [reply.status_code for reply in codes[:MAX_WRONG]] == [401] * MAX_WRONG
        assert {reply.status_code for reply in codes[MAX_WRONG:]} == {429}
        assert "too many wrong tokens from 127.0.0.1" in codes[-1].json()["detail"]
        forwarded = {**bearer(TOKEN), "X-Forwarded-For": "203.0.113.200"}
        assert http.patch("/api/gait", json={"stride_m": 0.06}, headers=forwarded).status_code == (
            429
        )
        assert session.params.stride_m == 0.1


STRIDE = "Stride (cm)"


@pytest.mark.parametrize("name", FOREIGN_NAMES[:2])
def test_the_designer_websocket_refuses_a_page_of_a_name_that_starts_like_loopback(name):
    """Issue 18: such a page once read the scene, changed the stride and uploaded."""
    session = Session()
    with running_designer(session, realtime=False) as designer:
        port = designer.server.get_port()
        attempt = try_to_set(f"ws://127.0.0.1:{port}", STRIDE, 6.0, origin=f"http://{name}:{port}")
        assert attempt.status == 403 and attempt.messages == [], attempt
        assert "another site" in attempt.refusal
        assert session.params.stride_m == 0.1
        attempt = try_to_set(
            f"ws://127.0.0.1:{port}", STRIDE, 6.0, origin=f"http://127.0.0.1:{port}"
        )
        assert attempt.status is None and attempt.sent_update
        wait_until(lambda: session.params.stride_m == pytest.approx(0.06), what="stride 6 cm")


def test_the_designer_answers_no_foreign_host_on_its_page_websocket_or_stop():
    session = Session()
    with running_designer(session, realtime=False) as designer:
        port = designer.server.get_port()
        for name in FOREIGN_NAMES:
            host = f"{name}:{port}"
            for path in ("/", "/trotter/stop", "/trotter/unlock"):
                status, body = raw_request(port, path, {"Host": host, "X-Trotter-Stop": "1"})
                assert status == 421 and b"does not answer to" in body, (host, path)
            rebound = upgrade(host, origin=f"http://{host}", protocol=SUBPROTOCOL)
            status, body = raw_request(port, "/", rebound)
            assert status == 421 and b"does not answer to" in body, host
        for host in (f"127.0.0.1:{port}", f"localhost:{port}"):
            status, body = raw_request(port, "/", {"Host": host})
            assert status == 200 and b"<html" in body.lower(), host
            own = upgrade(host, origin=f"http://{host}", protocol=SUBPROTOCOL)
            assert raw_request(port, "/", own)[0] == 101, host
        assert session.params.stride_m == 0.1


# --- the serial port rule, at the API and in the Servo link panel ---------------------------------


@contextmanager
def listener() -> Iterator[tuple[int, list[bytes]]]:
    """A TCP listener on 127.0.0.1 that keeps what each connection sends."""
    server = socket.create_server(("127.0.0.1", 0))
    received: list[bytes] = []

    def serve() -> None:
        while True:
            try:
                connection, _ = server.accept()
            except OSError:
                return
            with connection:
                while chunk := connection.recv(4096):
                    received.append(chunk)

    threading.Thread(target=serve, daemon=True).start()
    try:
        yield server.getsockname()[1], received
    finally:
        server.close()


def test_the_api_opens_no_network_port_without_the_flag(tmp_path):
    session = session_in(tmp_path / "robot")
    try:
        client = TestClient(create_app(session, ApiSettings()), BASE)
        for port in (
            "socket://10.0.0.7:4000",
            "rfc2217://evil.example:2217",
            "spy://socket://10.0.0.7:1",
        ):
            reply = client.post("/api/servo-link/connect", json={"backend": "ssc32", "port": port})
            assert reply.status_code == 403, reply.text
            detail = reply.json()["detail"]
            assert "--allow-network-ports" in detail and "\n" not in detail
            assert session.servo.connection().kind == "sim"
        for port in ("http://evil.example/", "spy:///dev/null?file=/tmp/x"):
            reply = client.post("/api/servo-link/connect", json={"backend": "ssc32", "port": port})
            assert reply.status_code == 422, reply.text
        with listener() as (tcp_port, _received):
            loop = {"backend": "ssc32", "port": f"socket://127.0.0.1:{tcp_port}"}
            reply = client.post("/api/servo-link/connect", json=loop)
            assert reply.status_code == 200 and reply.json()["connected"] is True, reply.text
            client.post("/api/servo-link/connect", json={})
    finally:
        session.servo.disconnect()


@pytest.mark.skipif(sys.platform != "linux", reason="0.0.0.0 reaches this machine on Linux")
def test_the_flag_lets_the_api_open_a_port_on_another_host(tmp_path):
    """0.0.0.0 is not a loopback address, yet on Linux it reaches the listener here: a network
    host that this test can serve."""
    session = session_in(tmp_path / "robot")
    try:
        with listener() as (tcp_port, _received):
            body = {"backend": "ssc32", "port": f"socket://0.0.0.0:{tcp_port}"}
            plain = TestClient(create_app(session, ApiSettings()), BASE)
            assert plain.post("/api/servo-link/connect", json=body).status_code == 403
            flagged = TestClient(create_app(session, ApiSettings(allow_network_ports=True)), BASE)
            reply = flagged.post("/api/servo-link/connect", json=body)
            assert reply.status_code == 200 and reply.json()["connected"] is True, reply.text
            flagged.post("/api/servo-link/connect", json={})
    finally:
        session.servo.disconnect()


def test_the_robot_panel_refuses_a_network_port_in_its_notice():
    session = Session()
    with running_designer(session) as designer:
        panel = designer.servo_link_panel
        panel.robot.backend.value = "ssc32"
        panel.robot.port.value = "socket://10.0.0.7:4000"
        assert panel.connect() is False
        notice = panel.robot.notice.content
        assert notice.startswith("**Not connected:**") and "--allow-network-ports" in notice
        assert session.servo.connection().kind == "sim" and session.servo.connected
        with listener() as (tcp_port, _received):
            panel.robot.port.value = f"socket://localhost:{tcp_port}"
            assert panel.connect() is True, panel.robot.notice.content
            assert session.servo.connection().kind == "ssc32"
        session.servo.connect("sim")
