"""The API takes the velocity command and the gait through GaitParams."""

from __future__ import annotations

import pytest

from app.planning.gait_library import GAITS


def test_put_gait_takes_the_command_and_the_gait(client, session):
    reply = client.patch(
        "/api/gait", json={"yaw_rate_rad_s": 0.4, "lateral_stride_m": -0.03, "gait": "bound"}
    )
    assert reply.status_code == 200, reply.text
    params = reply.json()
    assert (params["yaw_rate_rad_s"], params["lateral_stride_m"], params["gait"]) == (
        0.4,
        -0.03,
        "bound",
    )
    assert session.params.phase_offsets == GAITS["bound"].phase_offsets
    plan = client.get("/api/plan").json()
    assert plan["frames"][3]["body_yaw_rad"] == pytest.approx(0.4 * 3 / 20)
    assert set(plan["frames"][3]["feet_world_m"]) == {"LF", "RF", "RH", "LH"}
    assert "body_yaw_rad" in client.get("/api/plan.csv").text.splitlines()[0]
    # Changing the gait brings its default duty; the walk with a low duty is refused.
    reply = client.patch("/api/gait", json={"gait": "walk", "period_s": 2.0})
    assert reply.status_code == 200 and reply.json()["duty"] == 0.8
    # PUT replaces the whole set: it must be consistent (the walk's offsets with the walk).
    whole = {**client.get("/api/gait").json(), "gait": "pace"}
    reply = client.put("/api/gait", json=whole)
    assert reply.status_code == 422
    assert any("phase_offsets" in e["loc"] for e in reply.json()["errors"])
    reply = client.put("/api/gait", json={**whole, "phase_offsets": [0, 0.5, 0.5, 0], "duty": 0.5})
    assert reply.status_code == 200 and session.params.gait == "pace"


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"gait": "gallop"}, "gait"),
        ({"gait": "walk", "duty": 0.5}, "duty"),
        ({"gait": "pace", "phase_offsets": [0, 0.5, 0, 0.5]}, "phase_offsets"),
        ({"yaw_rate_rad_s": 7.0}, "yaw_rate_rad_s"),
        ({"lateral_stride_m": "left"}, "lateral_stride_m"),
    ],
)
def test_bad_commands_get_422_naming_the_field(client, session, body, field):
    before = session.params
    reply = client.patch("/api/gait", json=body)
    assert reply.status_code == 422
    locations = [error["loc"] for error in reply.json()["errors"]]
    assert any(field in loc for loc in locations), locations
    assert session.params == before


def test_a_patch_of_offsets_alone_names_their_gait(client, session):
    """Found by the API fuzz: the trot's session patched with the pronk's offsets only."""
    reply = client.patch("/api/gait", json={"phase_offsets": [0, 0, 0, 0]})
    assert reply.status_code == 200, reply.text
    assert reply.json()["gait"] == "pronk" == session.params.gait
    assert session.params.phase_offsets == GAITS["pronk"].phase_offsets
    reply = client.patch("/api/gait", json={"phase_offsets": [0, 0.25, 0.5, 0.75]})
    assert reply.status_code == 200 and session.params.gait == "custom"
