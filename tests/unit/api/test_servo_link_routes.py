"""The robot, ports and export routes: status, connect, upload, stop, relax, and their errors."""

from __future__ import annotations

import threading

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.api import ApiSettings, create_app
from app.api.deps import remote_hardware_refusal
from app.api.routers.servo_link import MAX_CYCLES, MAX_WAIT_AFTER_OPEN_S
from app.api.server import ApiServer
from app.model.robot import DEFAULT_ROBOT_DIR
from app.planning.gait import GaitParams
from app.runtime.session import Session
from app.servo.backends import list_ports
from app.servo.calibration import validate_plan
from app.servo.export import c_header
from app.servo.streamer import StreamState
from tests.support.api_helpers import bearer, session_in
from tests.support.browser_helpers import free_port, wait_until
from tests.support.servo_emulator import PtyEmulator

FAST = {"stride_m": 0.06, "period_s": 0.5, "keyframes": 10}  # 50 ms keyframes, feasible
SLOW = {"stride_m": 0.06, "period_s": 4.0, "keyframes": 2}  # 2 s between keyframes
MUTATING_ROUTES = [
    ("put", "/api/gait", GaitParams(duty=0.6).model_dump(mode="json")),
    ("patch", "/api/gait", {"duty": 0.6}),
    ("post", "/api/servo-link/connect", {"backend": "sim"}),
    ("post", "/api/servo-link/upload", {"cycles": 1}),
    ("put", "/api/calibration", "current map"),
    ("put", "/api/robot/model", {"name": "little_quadruped"}),
    ("post", "/api/robots/import", "built-in URDF"),
    ("put", "/api/drive", {"forward_mps": 0.05}),
    ("post", "/api/drive/start", None),
]
# Open to everyone (tests/unit/api/test_remote_guards.py): they cannot start a servo moving.
EMERGENCY_ROUTES = [
    ("post", "/api/servo-link/stop"),
    ("post", "/api/servo-link/relax"),
    ("post", "/api/drive/stop"),
]
# Token-guarded too, tested in tests/unit/api/test_tune_routes.py (a real tuning needs its own
# setup).
TUNE_ROUTES = [("post", "/api/tune/start"), ("post", "/api/tune/stop"), ("post", "/api/tune/apply")]


def test_status_of_the_default_sim_link(client: TestClient):
    status = client.get("/api/servo-link").json()
    assert status["backend"] == "sim" and status["connected"] is True
    assert status["streaming"] is False and status["state"] == "idle"
    assert status["frames_sent"] == 0 and status["last_error"] is None
    assert status["hardware_allowed"] is True


def test_upload_plays_the_current_plan_on_the_sim(client: TestClient, session: Session):
    client.patch("/api/gait", json=FAST)
    reply = client.post("/api/servo-link/upload", json={"cycles": 2})
    assert reply.status_code == 200, reply.text
    assert reply.json()["frames_total"] == 20
    final = session.servo.wait(10)
    assert final.state is StreamState.DONE and final.frames_sent == 20
    status = client.get("/api/servo-link").json()
    assert status["state"] == "done" and status["frames_sent"] == 20
    assert status["current_frame"] == 9
    # The virtual controller decoded the plan's last keyframe.
    expected = session.plan.joint_angles_rad[-1]
    assert np.allclose(session.servo.sim_pose().target_angles_rad, expected, atol=3e-3)


def test_stop_returns_before_the_next_keyframe(session: Session):
    """The stop request is answered while the stream waits 2 s for its next keyframe, over a
    real uvicorn server with another client polling at the same time."""
    session.update(**SLOW)
    server = ApiServer(create_app(session, ApiSettings()), "127.0.0.1", free_port())
    server.start()
    polling = threading.Event()
    polls: list[int] = []

    def poll() -> None:
        with httpx.Client(base_url=server.url, timeout=5) as http:
            while not polling.is_set():
                polls.append(http.get("/api/servo-link").status_code)

    poller = threading.Thread(target=poll)
    try:
        with httpx.Client(base_url=server.url, timeout=5) as http:
            started = http.post("/api/servo-link/upload", json={"cycles": None}).json()
            assert started["streaming"] is True and started["frames_total"] is None
            poller.start()
            wait_until(lambda: session.servo.status().stream.frames_sent == 1, what="frame 0")
            wait_until(lambda: len(polls) > 2, what="the other client polling")
            stopped = http.post("/api/servo-link/stop", json={}).json()
            # One keyframe sent, the second was due 2 s after it: the stop did not wait for it.
            assert stopped["state"] == "stopped" and stopped["frames_sent"] == 1
            assert stopped["streaming"] is False
            assert stopped["stream"]["stop_latency_s"] < 2.0
            again = http.post("/api/servo-link/upload", json={"cycles": 1})
            assert again.status_code == 200  # the link is free again at once
            http.post("/api/servo-link/stop")
    finally:
        polling.set()
        if poller.is_alive():
            poller.join(5)
        server.stop()
    assert polls and set(polls) == {200}


def test_stop_and_status_answer_while_a_connect_waits(tmp_path, session: Session):
    """A connect waiting for a board to boot holds the link, not the API: status and stop
    answer meanwhile (stop takes no lock a connect holds)."""
    server = ApiServer(create_app(session, ApiSettings()), "127.0.0.1", free_port())
    server.start()
    replies: dict[str, int] = {}
    with PtyEmulator("ssc32", range(12)) as emulator:
        body = {"backend": "ssc32", "port": emulator.path, "wait_after_open_s": 2.0}

        def connect() -> None:
            with httpx.Client(base_url=server.url, timeout=10) as http:
                replies["connect"] = http.post("/api/servo-link/connect", json=body).status_code

        connecting = threading.Thread(target=connect)
        try:
            connecting.start()
            wait_until(lambda: session.servo.connecting is not None, what="the connect to begin")
            with httpx.Client(base_url=server.url, timeout=10) as http:
                assert http.get("/api/servo-link").status_code == 200
                assert http.post("/api/servo-link/stop").status_code == 200
                assert connecting.is_alive(), "the connect should still be waiting"
            connecting.join(10)
            assert replies["connect"] == 200
            assert session.servo.connection().port == emulator.path
        finally:
            connecting.join(10)
            session.servo.disconnect()
            server.stop()


def test_upload_through_a_serial_controller_on_a_pty(client: TestClient, session: Session):
    client.patch("/api/gait", json=FAST)
    with PtyEmulator("ssc32", range(12)) as emulator:
        reply = client.post(
            "/api/servo-link/connect",
            json={"backend": "ssc32", "port": emulator.path, "baud": 115200},
        )
        assert reply.status_code == 200, reply.text
        status = reply.json()
        assert status["backend"] == "ssc32" and status["port"] == emulator.path
        assert status["baud"] == 115200 and status["connected"] is True
        assert client.post("/api/servo-link/upload", json={"cycles": 1}).status_code == 200
        assert session.servo.wait(10).state is StreamState.DONE
        assert emulator.wait_frames(10)
        expected = validate_plan(session.plan, session.servo.servo_map).pulses_us
        received = np.array([[f.pulses_us[c] for c in range(12)] for f in emulator.frames])
        assert np.abs(received - expected).max() <= 0.5  # SSC-32 carries whole µs
        assert client.post("/api/servo-link/relax").status_code == 200
        assert emulator.wait_for(lambda emu: len(emu.relaxes) == 1)
        assert client.post("/api/servo-link/connect", json={}).json()["backend"] == "sim"


def test_errors_are_one_line_4xx(client: TestClient, session: Session):
    # Infeasible current plan: 409 naming the frame and joint; nothing is sent.
    client.patch("/api/gait", json={"swing_height_m": 0.08})
    refused = client.post("/api/servo-link/upload", json={"cycles": 1})
    assert refused.status_code == 409
    body = refused.json()
    assert body["detail"].startswith("refused before sending: infeasible plan: frame ")
    assert body["frame"] is not None and body["joint"] in session.robot.joint_names
    first = session.plan.problems[0]
    assert (body["frame"], body["leg"], body["joint"]) == (first.frame, first.leg, first.joint)
    assert body["joint"] == f"{body['leg']}_knee"  # one name for a joint, the leg on its own
    assert session.servo.status().stream.frames_sent == 0
    client.patch("/api/gait", json={"swing_height_m": 0.03})

    # Busy: a second upload or a connect while streaming.
    assert client.post("/api/servo-link/upload", json={"cycles": None}).status_code == 200
    busy = client.post("/api/servo-link/upload", json={"cycles": 1})
    assert busy.status_code == 409 and "stop first" in busy.json()["detail"]
    assert client.post("/api/servo-link/connect", json={}).status_code == 409
    assert client.post("/api/servo-link/stop", json={"relax": True}).json()["state"] == "stopped"

    # A port that cannot be opened: 502, and the sim link is kept
    # (tests/unit/api/test_connect_failure.py).
    gone = client.post(
        "/api/servo-link/connect", json={"backend": "maestro", "port": "/nonexistent"}
    )
    assert gone.status_code == 502 and "cannot open" in gone.json()["detail"]
    assert "\n" not in gone.json()["detail"]
    assert client.post("/api/servo-link/relax").status_code == 200
    client.post("/api/servo-link/stop")
    session.servo.disconnect()
    not_connected = client.post("/api/servo-link/upload", json={"cycles": 1})
    assert not_connected.status_code == 409 and not_connected.json()["detail"] == "not connected"
    assert client.post("/api/servo-link/relax").status_code == 409
    assert client.get("/api/servo-link").json()["connected"] is False
    assert client.post("/api/servo-link/connect").json()["connected"] is True


@pytest.mark.parametrize(
    ("path", "body", "field"),
    [
        ("/api/servo-link/connect", {"backend": "arduino"}, "backend"),
        ("/api/servo-link/connect", {"backend": "ssc32"}, "port"),
        ("/api/servo-link/connect", {"backend": "ssc32", "port": ""}, "port"),
        (
            "/api/servo-link/connect",
            {"backend": "ssc32", "port": "spy:///dev/ttyUSB0?file=x"},
            "port",
        ),
        ("/api/servo-link/connect", {"backend": "ssc32", "port": "a\nb"}, "port"),
        ("/api/servo-link/connect", {"baud": 115201}, "baud"),
        (
            "/api/servo-link/connect",
            {"wait_after_open_s": MAX_WAIT_AFTER_OPEN_S + 0.1},
            "wait_after",
        ),
        ("/api/servo-link/connect", {"wait_after_open_s": -1}, "wait_after_open_s"),
        ("/api/servo-link/connect", {"speed": 3}, "speed"),
        ("/api/servo-link/upload", {"cycles": 0}, "cycles"),
        ("/api/servo-link/upload", {"cycles": MAX_CYCLES + 1}, "cycles"),
        ("/api/servo-link/upload", {"cycles": 1.5}, "cycles"),
        ("/api/servo-link/upload", {"cycles": "2"}, "cycles"),
        ("/api/servo-link/upload", {"cycles": True}, "cycles"),
        ("/api/servo-link/stop", {"relax": "yes"}, "relax"),
        ("/api/servo-link/stop", [1], "body"),
    ],
)
def test_bad_bodies_get_422_naming_the_field(client, session, path, body, field):
    before = session.servo.status()
    reply = client.post(path, json=body)
    assert reply.status_code == 422, reply.text
    locations = [".".join(map(str, e["loc"])) for e in reply.json()["errors"]]
    assert any(field in loc for loc in locations), locations
    detail = reply.json()["detail"]  # one line for the user, naming the field
    assert isinstance(detail, str) and field in detail and "\n" not in detail, detail
    after = session.servo.status()
    assert after.connection == before.connection and after.stream.state == before.stream.state


def test_keyframes_too_close_for_a_stream_are_refused(client: TestClient, session: Session):
    client.patch("/api/gait", json={"stride_m": 0.0, "swing_height_m": 0.0, "period_s": 0.01,
                                  "keyframes": 100})  # fmt: skip
    assert session.plan.feasible  # standing still is feasible, but 0.1 ms apart is no stream
    reply = client.post("/api/servo-link/upload", json={"cycles": 1})
    assert reply.status_code == 409 and "minimum" in reply.json()["detail"]
    assert session.servo.status().stream.frames_sent == 0


def test_a_pulse_outside_the_calibration_is_refused_naming_the_joint(client, session):
    servo_map = client.get("/api/calibration").json()
    servo_map["joints"]["RH_knee"].update(min_us=1400.0, max_us=1600.0)
    assert client.put("/api/calibration", json=servo_map).status_code == 200
    refused = client.post("/api/servo-link/upload", json={"cycles": 1})
    assert refused.status_code == 409
    assert refused.json()["joint"] == "RH_knee" and "calibrated" in refused.json()["detail"]
    assert refused.json()["leg"] == "RH"
    export = client.get("/api/export/c-header")
    assert export.status_code == 409 and export.json()["joint"] == "RH_knee"


def test_a_refused_leg_without_one_joint_is_named_by_leg(client, session):
    """An unreachable foot is a leg's problem, not one joint's: the 409 says which leg."""
    client.patch("/api/gait", json={"body_height_m": 0.2})  # the legs cannot reach the ground
    first = session.plan.problems[0]
    assert first.kind == "out_of_reach" and first.joint is None
    refused = client.post("/api/servo-link/upload", json={"cycles": 1})
    assert refused.status_code == 409
    assert (refused.json()["leg"], refused.json()["joint"]) == (first.leg, None)
    assert f"leg {first.leg}" in refused.json()["detail"]


def test_remote_hardware_refusal_rule():
    loopback = ApiSettings(host="127.0.0.1")
    remote = ApiSettings(host="0.0.0.0", token="t")
    allowed = ApiSettings(host="192.168.1.5", token="t", allow_remote_hardware=True)
    for kind in ("sim", "ssc32", "maestro", "lx16a"):
        assert remote_hardware_refusal(loopback, kind) is None
        assert remote_hardware_refusal(allowed, kind) is None
    assert remote_hardware_refusal(remote, "sim") is None
    message = remote_hardware_refusal(remote, "lx16a")
    assert "--allow-remote-hardware" in message and "lx16a" in message and "\n" not in message
    assert remote_hardware_refusal(ApiSettings(host="localhost"), "ssc32") is None


def test_remote_server_refuses_real_hardware_without_the_flag(tmp_path):
    session = session_in(tmp_path / "robot")
    settings = ApiSettings.for_host("0.0.0.0")
    client = TestClient(create_app(session, settings))
    auth = bearer(settings.token)
    assert client.get("/api/servo-link").json()["hardware_allowed"] is False
    with PtyEmulator("ssc32", range(12)) as emulator:
        body = {"backend": "ssc32", "port": emulator.path}
        refused = client.post("/api/servo-link/connect", json=body, headers=auth)
        assert refused.status_code == 403
        assert "--allow-remote-hardware" in refused.json()["detail"]
        assert session.servo.connection().kind == "sim"  # untouched
        assert client.post("/api/servo-link/connect", json={}, headers=auth).status_code == 200

        flagged = ApiSettings.for_host("0.0.0.0", allow_remote_hardware=True)
        client = TestClient(create_app(session, flagged))
        reply = client.post("/api/servo-link/connect", json=body, headers=bearer(flagged.token))
        assert reply.status_code == 200 and reply.json()["backend"] == "ssc32"
        session.servo.disconnect()


@pytest.mark.parametrize(("method", "path", "body"), MUTATING_ROUTES)
def test_every_change_needs_the_token_off_loopback(tmp_path, method, path, body):
    session = session_in(tmp_path / "robot")
    settings = ApiSettings.for_host("0.0.0.0")
    client = TestClient(create_app(session, settings))
    if body == "current map":
        body = client.get("/api/calibration").json()
    if body == "built-in URDF":
        body = {"urdf": (DEFAULT_ROBOT_DIR / "little_quadruped.urdf").read_text(), "name": "up"}
    before = (session.params, session.servo.status().stream.state, session.version)
    for headers in ({}, bearer("wrong")):
        reply = client.request(method, path, json=body, headers=headers)
        assert reply.status_code == 401, (path, reply.text)
        assert "Bearer" in reply.json()["detail"]
    assert (session.params, session.servo.status().stream.state, session.version) == before
    reply = client.request(method, path, json=body, headers=bearer(settings.token))
    assert reply.status_code == (201 if path == "/api/robots/import" else 200), reply.text
    session.servo.disconnect()


def test_every_change_route_is_guarded(client: TestClient):
    """No mutating route slips past the token list above, or the two open emergency routes."""
    schema = client.get("/openapi.json").json()
    changes = {
        (method, path)
        for path, item in schema["paths"].items()
        for method in item
        if method in ("post", "put", "patch", "delete")
    }
    listed = {(m, p) for m, p, _ in MUTATING_ROUTES} | set(EMERGENCY_ROUTES) | set(TUNE_ROUTES)
    assert changes == listed


def test_c_header_is_the_current_plan_through_the_calibration(client, session):
    client.patch("/api/gait", json=FAST)
    reply = client.get("/api/export/c-header")
    assert reply.status_code == 200
    assert reply.headers["content-type"].startswith("text/x-c")
    assert 'filename="trotter_gait.h"' in reply.headers["content-disposition"]
    expected = c_header(validate_plan(session.plan, session.servo.servo_map), session.plan)
    assert reply.text == expected
    assert "#define TROTTER_GAIT_FRAMES 10" in reply.text
    named = client.get("/api/export/c-header", params={"name": "walk"})
    assert "#define WALK_FRAMES 10" in named.text
    for bad in ("9lives", "a-b", "x\n", "a" * 65):
        assert client.get("/api/export/c-header", params={"name": bad}).status_code == 422
    client.patch("/api/gait", json={"swing_height_m": 0.08})
    infeasible = client.get("/api/export/c-header")
    assert infeasible.status_code == 409 and "infeasible" in infeasible.json()["detail"]


def test_ports_lists_what_pyserial_sees(client: TestClient):
    ports = client.get("/api/ports").json()
    assert ports == [port.to_dict() for port in list_ports()]


def test_cross_site_changes_are_refused(client: TestClient, session: Session):
    base = "http://127.0.0.1:8000"
    client = TestClient(create_app(session, ApiSettings()), base_url=base)
    for origin in ("https://evil.example", "http://evil.example:8000", "null", "http://[::1"):
        reply = client.patch("/api/gait", json={"duty": 0.6}, headers={"Origin": origin})
        assert reply.status_code == 403, origin
        assert "another site" in reply.json()["detail"]
    assert session.params == GaitParams()
    # DNS rebinding: a foreign name that resolves to this machine, Host and Origin agreeing.
    rebound = {"Host": "evil.example:8000", "Origin": "http://evil.example:8000"}
    reply = client.post("/api/servo-link/upload", headers=rebound)
    assert reply.status_code == 421
    # The API's own pages (the /docs "Try it out") and non-browser clients are fine.
    assert (
        client.patch("/api/gait", json={"duty": 0.6}, headers={"Origin": base}).status_code == 200
    )
    assert client.get("/api/gait", headers={"Origin": "https://evil.example"}).status_code == 200
    assert session.params.duty == 0.6
