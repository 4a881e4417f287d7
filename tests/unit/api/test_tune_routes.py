"""The tune routes: start a (tiny, real physics) tuning from the session's gait, follow it,
read its best gait and apply it; one at a time; bad setups get a one-line 422; the token and
Origin rules hold."""

from __future__ import annotations

import time

import pytest
from fastapi.testclient import TestClient

from app.api import ApiSettings, create_app
from app.planning.gait import GaitParams
from tests.support.api_helpers import bearer

TINY = {"trials": 2, "worlds": 1, "cycles": 1, "workers": 1, "free": ["swing_height", "duty"]}


@pytest.fixture
def tuning_client(session):
    yield TestClient(create_app(session, ApiSettings()))
    session.tuning.stop()


def _wait_done(client: TestClient, timeout_s: float = 240.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        status = client.get("/api/tune").json()
        if not status["running"]:
            return status
        time.sleep(0.2)
    raise AssertionError("the tuning did not finish")


def test_start_follow_best_and_apply(tuning_client, session):
    client = tuning_client
    assert client.get("/api/tune").status_code == 404
    assert client.get("/api/tune/best").status_code == 404
    session.update(keyframes=24)  # the start: the session's gait
    started = client.post("/api/tune/start", json=TINY)
    assert started.status_code == 202, started.text
    assert started.json()["trials_budget"] == 2
    busy = client.post("/api/tune/start", json=TINY)
    assert busy.status_code == 409 and "already running" in busy.json()["detail"]

    status = _wait_done(client)
    assert status["finished"] == 2 and status["error"] is None
    assert status["complete"] + status["pruned"] + status["fell"] + status["infeasible"] == 2
    history = client.get("/api/tune/history").json()["trials"]
    # The start, the first suggested setting; the other two wait for a next run.
    assert [(t["number"], t["state"] == "waiting") for t in history] == [
        (0, False), (1, False), (2, True), (3, True),
    ]  # fmt: skip
    assert history[0]["is_start"] and history[0]["values"]["swing_height_m"] == 0.03

    best = client.get("/api/tune/best")
    assert best.status_code == 200, best.text
    body = best.json()
    assert body["params"]["keyframes"] == 24 and body["target_speed_mps"] == pytest.approx(0.1)
    assert "speed_ratio" in body["figures"] and isinstance(body["targets_missed"], list)

    applied = client.post("/api/tune/apply")
    assert applied.status_code == 200 and applied.json()["trial"] == body["number"]
    assert session.params == GaitParams.model_validate(body["params"])
    stopped = client.post("/api/tune/stop")
    assert stopped.status_code == 200 and not stopped.json()["running"]


@pytest.mark.parametrize(
    ("body", "detail"),
    [
        ({"free": ["stride"]}, "stride: the stride is not free"),
        ({"free": ["duty"], "bounds": {"duty": [0.6, 0.7]}}, "duty: the start value 0.5"),
        ({"free": ["duty"], "bounds": {"duty": [0.0, 0.7]}}, "bound 0 is outside its limits"),
        ({"free": ["duty"], "bounds": {"period": [0.5, 1.5]}}, "period: bounds given for"),
    ],
)
def test_a_setup_that_cannot_run_gets_a_one_line_422(tuning_client, body, detail):
    answer = tuning_client.post("/api/tune/start", json={**TINY, **body})
    assert answer.status_code == 422
    assert detail in answer.json()["detail"] and "\n" not in answer.json()["detail"]
    assert tuning_client.get("/api/tune").status_code == 404  # nothing started


@pytest.mark.parametrize(
    "body", [{"trials": 0}, {"worlds": 100}, {"quantile": 0.1}, {"storage": "sqlite:///x"}]
)
def test_a_malformed_body_is_refused_field_by_field(tuning_client, body):
    answer = tuning_client.post("/api/tune/start", json=body)
    assert answer.status_code == 422
    assert answer.json()["errors"][0]["loc"][:2] == ["body", next(iter(body))]


def test_changes_need_the_token_off_loopback_and_no_other_site(session):
    settings = ApiSettings.for_host("0.0.0.0")
    client = TestClient(create_app(session, settings))
    for path in ("/api/tune/start", "/api/tune/stop", "/api/tune/apply"):
        assert client.post(path, json=TINY).status_code == 401
    page = {"Origin": "http://evil.example", **bearer(settings.token)}
    assert client.post("/api/tune/start", json=TINY, headers=page).status_code == 403
    assert session.tuning.current is None
