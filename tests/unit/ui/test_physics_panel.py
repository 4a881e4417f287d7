"""The designer's physics check panel without a browser: a real viser server, a real Session and
real (short) MuJoCo runs in the panel's background thread."""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterator

import numpy as np
import pytest
import viser

from app.physics import SimulationSettings, simulate
from app.planning.gait import GaitParams, plan
from app.runtime.session import Session
from app.ui.panels.physics import (
    GHOST_OFFSET_M,
    STALE_TEXT,
    PhysicsPanel,
    chart_data,
    metrics_markdown,
    verdict_markdown,
)
from tests.support.browser_helpers import free_port, wait_until

RUN_TIMEOUT_S = 60.0


@pytest.fixture(scope="module")
def paper_result():
    return simulate(Session().plan, SimulationSettings(cycles=2))


@pytest.fixture
def panel() -> Iterator[PhysicsPanel]:
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    physics = PhysicsPanel(server, Session())
    try:
        yield physics
    finally:
        physics.stop()
        server.stop()


def _run(panel: PhysicsPanel, cycles: int = 2):
    panel.controls.cycles.value = cycles
    job = panel.run()
    assert job is not None
    assert job.wait(RUN_TIMEOUT_S), "the physics check did not finish"
    wait_until(lambda: panel.result is job.result, what="the panel to take the result")
    return job


def _table_rows(markdown: str) -> dict[str, tuple[str, str]]:
    rows = {}
    for line in markdown.splitlines()[2:]:
        label, simulated, planned = (cell.strip() for cell in line.strip("|").split("|"))
        rows[label] = (simulated, planned)
    return rows


def test_metrics_table_has_simulated_and_planned_values_with_units(paper_result):
    m = paper_result.metrics
    rows = _table_rows(metrics_markdown(paper_result))
    assert len(rows) >= 12
    for label in rows:
        assert re.search(r"\((cm/s|cm|°|°/s|mm|%|N·m|% of stall|% of samples)\)$", label), label
    speed, planned_speed = rows["Mean forward speed (cm/s)"]
    assert speed.startswith(f"{100 * m.mean_forward_speed_mps:.1f} (")
    assert f"{100 * m.speed_ratio:.0f} % of plan" in speed
    assert planned_speed == "10.0"  # the paper's a / T = 0.1 m/s
    assert rows["Lateral drift (cm)"][0] == f"{100 * m.lateral_drift_m:.1f}"
    assert rows["Roll RMS / max (°)"][0] == (
        f"{np.degrees(m.roll_rms_rad):.1f} / {np.degrees(m.roll_max_rad):.1f}"
    )
    height, planned_height = rows["Body height start / min (mm)"]
    assert height == f"{1e3 * m.start_body_height_m:.0f} / {1e3 * m.min_body_height_m:.0f}"
    assert planned_height == "140"
    slip = rows["Foot slip per step mean / max (mm)"][0]
    assert slip == f"{1e3 * m.foot_slip_mean_m:.1f} / {1e3 * m.foot_slip_max_m:.1f}"
    torque, stall = rows["Peak joint torque (N·m)"]
    assert torque.startswith(f"{m.peak_torque_max_nm:.2f} (")
    assert stall == f"stall {m.stall_torque_nm:.2f}"
    assert rows["Peak joint torque (% of stall)"][0] == f"{100 * m.torque_ratio:.0f}"


def test_verdict_names_a_fall_and_the_stale_mark(paper_result):
    assert not paper_result.metrics.fell
    standing = verdict_markdown(paper_result, stale=False)
    assert "stayed up" in standing and "2 cycles" in standing and STALE_TEXT not in standing
    fallen_metrics = dataclasses.replace(
        paper_result.metrics, fell=True, fell_at_s=1.234, fall_reason="roll beyond 45°"
    )
    fallen = dataclasses.replace(paper_result, metrics=fallen_metrics)
    text = verdict_markdown(fallen, stale=True)
    assert "FELL" in text and "1.23 s" in text and "roll beyond 45°" in text
    assert STALE_TEXT in text


def test_chart_speed_is_in_cm_per_second(paper_result):
    t, roll, pitch, speed, planned = chart_data(paper_result, max_points=300)
    assert len({t.size, roll.size, pitch.size, speed.size, planned.size}) == 1
    assert t.size <= 300
    np.testing.assert_allclose(planned, 10.0)
    series = paper_result.chart_series(300)
    np.testing.assert_allclose(speed, 100 * np.asarray(series["forward_speed_mps"]))


def test_run_shows_metrics_and_a_gait_change_marks_them_stale(panel):
    job = _run(panel)
    assert job.result.settings.cycles == 2
    assert panel.controls.status.content.startswith("Done: 2 cycles")
    assert "Mean forward speed (cm/s)" in panel.controls.metrics.content
    assert panel.controls.chart.visible
    assert panel.controls.progress.value == 100.0
    assert not panel.stale and STALE_TEXT not in panel.controls.verdict.content
    original = panel.session.params.stride_m
    panel.session.update(source="ui", stride_m=0.12)
    assert panel.stale
    assert STALE_TEXT in panel.controls.verdict.content
    panel.session.update(source="ui", stride_m=original)  # back to what was simulated
    assert not panel.stale
    assert STALE_TEXT not in panel.controls.verdict.content


def test_run_refuses_an_infeasible_gait_in_one_line(panel):
    panel.session.update(source="ui", swing_height_m=0.08)  # beyond the joint limits
    assert not panel.session.plan.feasible
    assert panel.run() is None
    assert panel.job is None
    status = panel.controls.status.content
    assert status.startswith("**Not run:**") and "\n" not in status
    assert panel.session.plan.problems[0].message in status


def test_a_second_run_cancels_the_first(panel):
    panel.controls.cycles.value = 20
    first = panel.run()
    wait_until(lambda: first.progress > 0.0, what="the first run to start")
    second = _run(panel, cycles=2)
    assert first.wait(RUN_TIMEOUT_S)
    assert first.cancelled and first.result is None
    assert panel.result is second.result
    assert panel.controls.status.content.startswith("Done: 2 cycles")


def test_cancel_stops_the_run_and_keeps_the_panel_usable(panel):
    panel.controls.cycles.value = 20
    job = panel.run()
    wait_until(lambda: job.progress > 0.0, what="the run to start")
    panel.cancel()
    assert job.wait(RUN_TIMEOUT_S)
    assert job.cancelled and panel.result is None
    wait_until(lambda: panel.controls.status.content == "Cancelled.", what="Cancelled.")
    assert _run(panel).result is panel.result


def test_simulated_robot_follows_the_playback_clock(panel):
    result = _run(panel).result  # 2 cycles of 1 s
    panel.on_tick(0.3, 1.0)
    assert panel.ghost is None  # not built until asked for
    panel.controls.show_robot.value = True
    panel._on_show_robot()  # what the checkbox's on_update does
    ghost = panel.ghost
    assert ghost is not None and ghost.frame.visible

    def shown_at(t_run: float) -> None:
        body, quat, _ = result.pose_at(t_run)
        np.testing.assert_allclose(ghost.frame.position, body + GHOST_OFFSET_M, atol=1e-6)
        np.testing.assert_allclose(ghost.frame.wxyz, quat, atol=1e-6)

    panel.on_tick(0.3, 1.0)
    shown_at(0.3)
    panel.on_tick(0.9, 1.0)
    shown_at(0.9)
    panel.on_tick(0.2, 1.0)  # the designer's 1 s loop wrapped: the 2 s run goes on
    shown_at(1.2)
    panel.on_tick(0.95, 1.0)
    panel.on_tick(0.1, 1.0)  # wrapped again: 2.1 s is past the run, which starts over
    shown_at(0.1)
    assert not np.allclose(result.pose_at(0.3)[0], result.pose_at(1.2)[0])

    panel.controls.show_robot.value = False
    panel._on_show_robot()
    assert not ghost.frame.visible
    before = np.array(ghost.frame.position)
    panel.on_tick(0.6, 1.0)
    np.testing.assert_array_equal(ghost.frame.position, before)  # hidden: left alone


def test_run_refuses_out_of_range_settings_in_one_line(panel):
    panel.controls.cycles.value = 0  # typed into the number box past the slider's range
    assert panel.run() is None and panel.job is None
    status = panel.controls.status.content
    assert status.startswith("**Not run:** cycles:") and "1" in status and "\n" not in status


def test_metrics_table_shows_the_turn_and_the_sideways_speed_against_the_command():
    command = GaitParams(stride_m=0.0, lateral_stride_m=0.04, yaw_rate_rad_s=0.5)
    result = simulate(plan(command), SimulationSettings(cycles=2))
    m = result.metrics
    rows = _table_rows(metrics_markdown(result))
    assert rows["Yaw rate (°/s)"] == (f"{np.degrees(m.yaw_rate_rad_s):.1f}", "28.6")
    assert rows["Lateral speed (cm/s)"] == (f"{100 * m.lateral_speed_mps:.1f}", "4.0")
    assert rows["Yaw change (°)"][1] == f"{np.degrees(0.5 * m.duration_s):.1f}"
