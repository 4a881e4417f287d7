"""Fuzzing the API with hypothesis: random bodies, paths, queries and headers, in random order
against one live session. No answer may be a 500 (or a traceback); every error has a clear
``detail``; the saved servo map is never corrupted; the API always reports the session's state.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from urllib.parse import quote

import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, rule

from app.api import ApiSettings, create_app
from app.api.routers.servo_link import MAX_CYCLES, STANDARD_BAUD_RATES
from app.planning.gait import GaitParams
from app.runtime.session import Session
from app.servo.calibration import SERVO_MAP_FILE, ServoMap, load_servo_map
from app.servo.controller import BACKEND_KINDS
from tests.support.api_helpers import session_in

# Documented server-side failures: 502 the device failed, 503 the map file cannot be written.
DOCUMENTED_5XX = {502, 503}

scalars = (
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=20)
)
json_values = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=10,
)


def bodies(fields: dict[str, st.SearchStrategy]) -> st.SearchStrategy:
    """Objects with a random subset of the route's fields (plausible or random values), maybe
    an unknown key, or any JSON value at all."""
    plausible = st.fixed_dictionaries(
        {}, optional={name: values | json_values for name, values in fields.items()}
    )
    with_extra = st.builds(
        lambda body, key, value: {**body, key: value}, plausible, st.text(max_size=8), json_values
    )
    return plausible | with_extra | json_values


def _gait_values() -> dict[str, st.SearchStrategy]:
    out: dict[str, st.SearchStrategy] = {}
    for name, info in GaitParams.model_fields.items():
        if name in ("phase_offsets", "knee_sign"):
            out[name] = st.lists(
                st.sampled_from([-1, 0, 0.25, 0.5, 1, 1.5]), min_size=3, max_size=5
            )
        elif info.annotation is int:
            out[name] = st.integers(-5, 2100)
        else:
            out[name] = st.floats(-1.0, 25.0) | st.sampled_from([0.0, 0.01, 0.05, 0.1, 0.5, 1.0])
    return out


def _short_wait(value: float) -> float:
    # Waits of up to 3 s are valid but only slow the fuzz down: keep valid ones short.
    return value / 100.0 if math.isfinite(value) and 0.05 < value <= 3.0 else value


GAIT_BODIES = bodies(_gait_values())
CONNECT_BODIES = bodies(
    {
        "backend": st.sampled_from([*BACKEND_KINDS, "SIM", ""]),
        "port": st.sampled_from(
            ["loop://", "/nonexistent/ttyUSB0", "socket://127.0.0.1:1", "spy://x", "", "rfc2217://"]
        )
        | st.text(max_size=12),
        "baud": st.sampled_from([*STANDARD_BAUD_RATES, 0, -9600, 115201]),
        "wait_after_open_s": st.floats().map(_short_wait),
    }
)
UPLOAD_BODIES = bodies({"cycles": st.none() | st.integers(-2, MAX_CYCLES + 2)})
STOP_BODIES = bodies({"relax": st.booleans()})
PATHS = st.sampled_from(
    [
        "/",
        "/docs",
        "/openapi.json",
        "/api/health",
        "/api/gait",
        "/api/plan",
        "/api/plan.csv",
        "/api/servo-link",
        "/api/ports",
        "/api/calibration",
        "/api/export/c-header",
        "/api/export",
        "/static/index.html",
        "/static/",
        "/api/",
        "/api/servo-link/upload",
    ]
)
RANDOM_PATHS = PATHS | st.builds(lambda a, b: a + quote(b), PATHS, st.text(max_size=12))
QUERIES = st.dictionaries(
    st.sampled_from(["name", "cycles", "q", ""]) | st.text(max_size=6),
    st.text(max_size=12),
    max_size=3,
)


def encode(body) -> bytes:
    return json.dumps(body, allow_nan=True).encode()  # NaN and Infinity too: json.loads takes them


def check(reply) -> None:
    """The rules every answer keeps."""
    code = reply.status_code
    assert code != 500 and (code < 500 or code in DOCUMENTED_5XX), (code, reply.text[:500])
    assert "Traceback" not in reply.text
    if code >= 400 and reply.headers.get("content-type", "").startswith("application/json"):
        answer = reply.json()
        detail = answer.get("detail")
        assert isinstance(detail, str) and detail and "\n" not in detail, reply.text
        if code == 422 and "errors" in answer:  # pydantic's field-level errors beside it
            assert all("loc" in error and error.get("msg") for error in answer["errors"]), answer


def mutate_map(document: dict, data) -> object:
    """A servo map with one random change: a field's value, a dropped key or an extra one."""
    edited = json.loads(json.dumps(document))
    joint = data.draw(st.sampled_from([*edited["joints"], "robot", "servo"]))
    action = data.draw(st.sampled_from(["set", "drop", "add", "whole"]))
    if action == "whole":
        return data.draw(json_values)
    if joint in ("robot", "servo"):
        target, key = edited, joint
    else:
        target = edited["joints"][joint]
        key = data.draw(st.sampled_from([*target, "joints"]))
    if action == "drop":
        target.pop(key, None)
    elif action == "add":
        target[data.draw(st.text(max_size=8))] = data.draw(json_values)
    else:
        plausible = st.sampled_from([0, 1, -1, 11, 12, 253, 254, 500.0, 1500.0, 2500.0, 4999.0])
        target[key] = data.draw(plausible | json_values)
    return edited


class ApiMachine(RuleBasedStateMachine):
    def __init__(self) -> None:
        super().__init__()
        self.folder = Path(tempfile.mkdtemp(prefix="trotter-fuzz-"))
        self.cwd = os.getcwd()
        os.chdir(self.folder)  # a random port name is a path relative to here
        self.session = session_in(self.folder / "robot")
        self.client = TestClient(create_app(self.session, ApiSettings()))
        self.map_file = self.session.servo.robot_dir / SERVO_MAP_FILE
        self.requests = 0

    def send(self, method: str, path: str, body=None, **kwargs):
        if body is not None:
            kwargs["content"] = encode(body)
            kwargs.setdefault("headers", {})["content-type"] = "application/json"
        reply = self.client.request(method, path, **kwargs)
        self.requests += 1
        check(reply)
        return reply

    @rule(body=GAIT_BODIES)
    def patch_gait(self, body):
        before = self.session.params
        reply = self.send("PATCH", "/api/gait", body)
        if reply.status_code != 200:
            assert self.session.params == before
        else:
            assert isinstance(body, dict) and set(body) <= set(GaitParams.model_fields)
            # A patch is ``updated``: new offsets without a gait name their gait (or custom).
            assert self.session.params == before.updated(**body)

    @rule(body=GAIT_BODIES, whole=st.booleans())
    def put_gait(self, body, whole):
        """PUT replaces the set: a subset is refused, unless ``whole`` fills in the rest."""
        before = self.session.params
        if whole and isinstance(body, dict):
            body = {**before.model_dump(mode="json"), **body}
        reply = self.send("PUT", "/api/gait", body)
        if reply.status_code != 200:
            assert self.session.params == before
        else:
            assert isinstance(body, dict) and set(body) == set(GaitParams.model_fields)
            assert self.session.params == GaitParams(**body)

    @rule(body=CONNECT_BODIES)
    def connect(self, body):
        self.send("POST", "/api/servo-link/connect", body)

    @rule(body=UPLOAD_BODIES)
    def upload(self, body):
        self.send("POST", "/api/servo-link/upload", body)

    @rule(body=STOP_BODIES | st.none())
    def stop(self, body):
        reply = self.send("POST", "/api/servo-link/stop", body)
        if reply.status_code == 200:
            assert reply.json()["streaming"] is False

    @rule()
    def relax(self):
        self.send("POST", "/api/servo-link/relax")

    @rule(data=st.data())
    def put_calibration(self, data):
        saved, in_use = self.map_file.read_bytes(), self.session.servo.servo_map
        body = mutate_map(self.client.get("/api/calibration").json(), data)
        reply = self.send("PUT", "/api/calibration", body)
        if reply.status_code != 200:
            assert self.map_file.read_bytes() == saved
            assert self.session.servo.servo_map is in_use

    @rule(
        method=st.sampled_from(["PUT", "POST", "PATCH", "DELETE"]),
        path=RANDOM_PATHS,
        content=st.binary(max_size=200),
        content_type=st.sampled_from(["application/json", "text/plain", "", "multipart/form-data"]),
    )
    def raw_change(self, method, path, content, content_type):
        self.send(method, path, content=content, headers={"content-type": content_type})

    @rule(
        path=RANDOM_PATHS,
        query=QUERIES,
        origin=st.none() | st.sampled_from(["null", "http://127.0.0.1", "http://testserver"]),
        auth=st.none() | st.text(max_size=12),
    )
    def get(self, path, query, origin, auth):
        headers = {}
        if origin is not None:
            headers["origin"] = origin
        if auth is not None:
            headers["authorization"] = "".join(ch for ch in auth if 32 <= ord(ch) < 127)
        self.send("GET", path, params=query, headers=headers)

    @invariant()
    def api_reports_the_session_and_the_saved_map_is_valid(self):
        gait = self.client.get("/api/gait").json()
        assert gait == self.session.params.model_dump(mode="json")
        assert isinstance(load_servo_map(self.map_file), ServoMap)

    @rule()
    def status(self):
        robot = self.send("GET", "/api/servo-link").json()
        assert robot["backend"] == self.session.servo.connection().kind

    def teardown(self) -> None:
        with contextlib.suppress(Exception):
            self.session.servo.disconnect()
        os.chdir(self.cwd)
        shutil.rmtree(self.folder, ignore_errors=True)


ApiMachine.TestCase.settings = settings(
    max_examples=30,
    stateful_step_count=30,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
test_api_state_machine = ApiMachine.TestCase


@pytest.fixture(scope="module")
def guarded(tmp_path_factory) -> tuple[Session, TestClient]:
    session = session_in(tmp_path_factory.mktemp("guarded") / "robot")
    yield session, TestClient(create_app(session, ApiSettings.for_host("0.0.0.0")))
    session.servo.disconnect()


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    method_path=st.sampled_from(
        [
            ("PUT", "/api/gait"),
            ("PATCH", "/api/gait"),
            ("POST", "/api/servo-link/connect"),
            ("POST", "/api/servo-link/upload"),
            ("PUT", "/api/calibration"),
        ]
    ),
    content=st.binary(max_size=300) | json_values.map(encode),
)
def test_random_bodies_on_a_token_guarded_server(guarded, method_path, content):
    """Off loopback, an unauthenticated change is refused whatever its body: a 401, or a 400 or
    422 when the body is not even JSON (FastAPI decodes it before the token check); no body
    crashes, none changes anything."""
    session, client = guarded
    version, state = session.version, session.servo.status().stream.state
    method, path = method_path
    reply = client.request(
        method, path, content=content, headers={"content-type": "application/json"}
    )
    check(reply)
    if reply.status_code == 422:
        assert {error["type"] for error in reply.json()["errors"]} == {"json_invalid"}
    elif reply.status_code == 400:
        assert reply.json()["detail"] == "There was an error parsing the body"
    else:
        assert reply.status_code == 401, reply.text
    assert (session.version, session.servo.status().stream.state) == (version, state)
