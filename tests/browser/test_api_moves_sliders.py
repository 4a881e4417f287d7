"""The API and the browser agree: a change through the REST API moves the sliders live."""

from __future__ import annotations

import httpx
import pytest

from app.api import ApiSettings, create_app
from app.api.server import ApiServer
from app.runtime.session import Session
from tests.support.browser_helpers import (
    free_port,
    open_designer,
    running_designer,
    slider_value,
    wait_until,
)

pytestmark = pytest.mark.browser


@pytest.fixture
def served():
    session = Session()
    with running_designer(session, playing=False) as designer:
        api = ApiServer(create_app(session, ApiSettings()), "127.0.0.1", free_port())
        api.start()
        try:
            yield session, designer, api
        finally:
            api.stop()


def test_an_api_change_moves_the_sliders(chromium, served):
    session, designer, api = served
    page = open_designer(chromium, designer)
    reply = httpx.patch(f"{api.url}/api/gait", json={"stride_m": 0.125, "keyframes": 32})
    assert reply.status_code == 200 and session.params.keyframes == 32
    wait_until(lambda: slider_value(page, "Stride (cm)") == 12.5, what="stride slider at 12.5")
    assert slider_value(page, "Keyframes per cycle") == 32
    page.get_by_text("12.5 cm/s").wait_for()
    page.close()


def test_a_value_beyond_the_slider_range_shows_as_it_is(chromium, served):
    session, designer, api = served
    page = open_designer(chromium, designer)
    gait = httpx.get(f"{api.url}/api/gait").json()
    reply = httpx.put(f"{api.url}/api/gait", json={**gait, "stride_m": 0.4})
    assert reply.status_code == 200 and session.params.stride_m == 0.4
    wait_until(lambda: designer.gait.sliders["stride_m"].value == 40.0, what="server handle")
    try:
        wait_until(lambda: slider_value(page, "Stride (cm)") == 40.0, what="40 cm")
    finally:
        page.close()


def test_landing_page_shows_the_gait_and_whether_it_is_feasible(chromium):
    session = Session()
    api = ApiServer(create_app(session, ApiSettings()), "127.0.0.1", free_port())
    api.start()
    page = chromium.new_page()
    try:
        page.goto(f"{api.url}/")
        stride = page.locator('td[data-field="stride_m"]')
        wait_until(lambda: stride.inner_text() == "10 cm", what="the paper's 10 cm stride")
        assert page.locator("#status").inner_text() == "Feasible"
        assert page.locator('td[data-field="keyframes"]').inner_text().strip() == "20"
        page.get_by_text("10.0 cm/s").wait_for()  # the plan's body speed

        assert httpx.patch(f"{api.url}/api/gait", json={"stride_m": 0.125}).status_code == 200
        wait_until(lambda: stride.inner_text() == "12.5 cm", what="12.5 cm after the PATCH")
        page.get_by_text("12.5 cm/s").wait_for()

        assert httpx.patch(f"{api.url}/api/gait", json={"swing_height_m": 0.08}).status_code == 200
        status = page.locator("#status")
        wait_until(lambda: status.inner_text().startswith("Infeasible:"), what="infeasible")
        assert session.plan.problems[0].message in status.inner_text()
        assert page.locator('td[data-field="swing_height_m"]').inner_text() == "8 cm"
    finally:
        page.close()
        api.stop()
