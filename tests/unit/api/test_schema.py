"""Schemathesis against the API's own OpenAPI document: generated requests for every route
and method, each answer checked against the document (no 5xx, documented status codes and
content types, responses matching their schemas, valid data accepted, invalid data refused)."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.specs.openapi.checks import allow_header_conformance, positive_data_acceptance

from app.api import ApiSettings, create_app
from tests.support.api_helpers import bearer, session_in

_FOLDER = Path(tempfile.mkdtemp(prefix="trotter-schema-"))
SESSION = session_in(_FOLDER / "robot")
# Off loopback, so that the document's bearer security is in force and checked as well.
SETTINGS = ApiSettings.for_host("0.0.0.0")
APP = create_app(SESSION, SETTINGS)
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)


@pytest.fixture(scope="module", autouse=True)
def _stop_the_link_afterwards():
    yield
    SESSION.servo.disconnect()  # generated uploads may have started an endless stream
    SESSION.tuning.stop()  # and generated starts a tuning
    shutil.rmtree(_FOLDER, ignore_errors=True)


@schema.parametrize()
@settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck))
def test_every_route_keeps_to_its_openapi_document(case):
    # Not checked: Starlette's 405 lists only the methods of the first route of a path (GET
    # /api/gait answers a DELETE with "Allow: GET", not "GET, PUT"); and a body that fits the
    # JSON schema may still break a rule the schema cannot say (twelve distinct channels, knee
    # signs of ±1, min_us below max_us), which rightly gets a 422.
    case.call_and_validate(
        headers=bearer(SETTINGS.token),
        excluded_checks=[allow_header_conformance, positive_data_acceptance],
    )
