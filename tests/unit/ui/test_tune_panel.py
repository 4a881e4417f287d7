"""The designer's Tune panel without a browser: its setup in friendly units (the defaults are the
tuner's own), what it shows of a status and of trials, and the panel on a real viser server and
a real Session with tiny real physics tunings: one started through the API shows in the panel,
which refuses a second and applies and saves the first's best; one started in the panel is the
session's tuning that the API reports. Off loopback it is behind the designer's token gate."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator

import numpy as np
import pytest
import viser
from fastapi.testclient import TestClient

from app.api import ApiSettings, create_app
from app.model.robot import default_robot
from app.planning.gait import GaitParams
from app.planning.presets import list_presets, load_preset, presets_dir, save_preset
from app.robot_import.builder import build_robot
from app.robot_import.checked import save_checked
from app.runtime.session import Session
from app.tuning.space import TuningError, default_bounds, search_space
from app.tuning.spec import make_spec
from app.tuning.study import TrialRecord
from app.tuning.tuner import TuningStatus
from app.ui.panels.physics import PhysicsPanel
from app.ui.panels.tune import IDLE_TEXT, TunePanel, build_tune_controls
from app.ui.panels.tune_setup import YAW_RATE_SCALE, setup_from_display, setup_spec, tune_params
from app.ui.panels.tune_view import (
    GaitFigures,
    current_figures,
    figures_markdown,
    history_chart_data,
    progress_percent,
    progress_text,
    tradeoff_chart_data,
    values_markdown,
)
from tests.support.browser_helpers import free_port, wait_until
from tests.support.viser_client import try_to_set
from tests.unit.ui.test_designer_origin import remote_designer

ROBOT = default_robot()
PARAMS = tune_params(ROBOT)
BY_FIELD = {p.field: p for p in PARAMS}
PARAMS_KNEES = BY_FIELD["knee_sign"].choices
TINY_API = {"trials": 2, "worlds": 1, "cycles": 1, "workers": 1, "free": ["swing_height", "duty"]}
TUNING_TIMEOUT_S = 240.0


def _display_setup(**changes):
    values = {
        "start": GaitParams(),
        "target_speed_cm_s": 10.0,
        "free": {p.field: p.free_by_default for p in PARAMS},
        "bounds": {p.field: (p.default_low, p.default_high) for p in PARAMS},
        "trials": 100,
        "minutes": 0.0,
        "workers": 2,
    }
    return setup_from_display(PARAMS, **(values | changes))


# --- the setup --------------------------------------------------------------------------------


def test_the_panel_offers_every_tunable_with_the_tuners_default_bounds_in_friendly_units():
    labels = {p.field: p.label for p in PARAMS}
    assert labels["swing_height_m"] == "Swing height (cm)" and labels["duty"] == "Duty (% support)"
    assert {"keyframes", "sway_zmp", "knee_sign", "speed_gain"} <= set(labels)
    # The command follows the targets, never free.
    assert not {"stride_m", "lateral_stride_m", "yaw_rate_rad_s"} & set(labels)
    assert BY_FIELD["knee_sign"].is_choice and BY_FIELD["knee_sign"].choices[:2] == (
        "as_built", "flipped",
    )  # fmt: skip
    for p in PARAMS:
        if p.is_choice:
            continue
        low, high = default_bounds(p.field, ROBOT)
        assert p.to_si(p.default_low) == pytest.approx(low) and p.to_si(p.default_high) == (
            pytest.approx(high)
        )
        assert p.minimum <= p.default_low < p.default_high <= p.maximum
    swing = BY_FIELD["swing_height_m"]
    assert (swing.default_low, swing.default_high) == (0.5, 4.5)  # 5 mm to 0.3 (L2 + L3)
    assert swing.bounds_label == "Swing height bounds (cm)" and swing.free_label == (
        "Free: Swing height"
    )
    # The tuner's default free set comes first and is ticked.
    ticked = [p.field for p in PARAMS if p.free_by_default]
    assert ticked == ["swing_height_m", "duty", "period_s", "body_height_m", "sway", "knee_sign",
                      "speed_gain"]  # fmt: skip
    assert [p.field for p in PARAMS[: len(ticked)]] == ticked


def test_the_default_setup_is_the_tuners_default_search():
    setup = _display_setup()
    assert search_space(ROBOT, setup.free, setup.bounds) == search_space(ROBOT)
    assert setup.bounds["knee_sign"] == ("as_built", "flipped", "front_flipped", "hind_flipped")
    start = GaitParams()
    spec = setup_spec(ROBOT, start, setup)
    assert spec == make_spec(ROBOT, start)  # trotter tune's default spec, so its study
    assert spec.default_study_name() == make_spec(ROBOT, start).default_study_name()
    assert setup.target_speed_mps == pytest.approx(0.1)
    assert (setup.target_yaw_rate_rad_s, setup.target_lateral_speed_mps) == (0.0, 0.0)
    assert (setup.trials, setup.timeout_s, setup.workers) == (100, None, 2)
    assert (setup.worlds, setup.cycles, setup.seed) == (8, 4, 0)


def test_the_turning_and_sideways_targets_default_to_the_gaits_own_command_exactly():
    """A turning, sideways gait with flipped knees: the untouched setup is still the tuner's
    default study, though its yaw rate in °/s (6 decimals) is not the SI value exactly."""
    start = GaitParams(yaw_rate_rad_s=0.3, lateral_stride_m=0.0137, knee_sign=(-1, -1, -1, -1))
    yaw_deg_s = round(0.3 * YAW_RATE_SCALE, 6)
    assert yaw_deg_s / YAW_RATE_SCALE != 0.3  # so the panel must use the gait's own value
    for shown in (None, yaw_deg_s):  # the control left as the panel showed it
        setup = _display_setup(start=start, target_yaw_rate_deg_s=shown,
                               target_lateral_speed_cm_s=1.37, worlds=1)  # fmt: skip
        assert (setup.target_yaw_rate_rad_s, setup.target_lateral_speed_mps) == (0.3, 0.0137)
        assert setup_spec(ROBOT, start, setup).key() == make_spec(ROBOT, start, worlds=1).key()
    # Nor is a speed of 7.78 cm/s 0.07 m / 0.9 s: the untouched target speed is the gait's too.
    slow = start.updated(stride_m=0.07, period_s=0.9)
    setup = _display_setup(start=slow, target_speed_cm_s=7.78, worlds=1)
    assert setup.target_speed_mps == slow.body_speed_mps != 0.0778
    assert setup_spec(ROBOT, slow, setup).key() == make_spec(ROBOT, slow, worlds=1).key()
    # Edited: the shown values in SI, which set the start's command.
    setup = _display_setup(start=start, target_yaw_rate_deg_s=-20.0,
                           target_lateral_speed_cm_s=-2.5, worlds=1, cycles=1)  # fmt: skip
    assert setup.target_yaw_rate_rad_s == pytest.approx(math.radians(-20.0))
    assert setup.target_lateral_speed_mps == pytest.approx(-0.025)
    spec = setup_spec(ROBOT, start, setup)
    assert spec.target_yaw_rate_rad_s == setup.target_yaw_rate_rad_s
    assert spec.start.lateral_stride_m == pytest.approx(-0.025)  # × the 1 s period
    # The panel's extremes are inside the tuner's limits.
    edge = _display_setup(target_yaw_rate_deg_s=-343.77, worlds=1, cycles=1)
    assert setup_spec(ROBOT, GaitParams(), edge).target_yaw_rate_rad_s == pytest.approx(-6.0, 1e-4)


def test_the_knee_choices_ticked_are_the_choices_the_tuner_may_try():
    untick = {"knee_sign": {"front_flipped": False, "hind_flipped": False}}
    setup = _display_setup(choices=untick, worlds=1, cycles=1)
    assert setup.bounds["knee_sign"] == ("as_built", "flipped")
    spec = setup_spec(ROBOT, GaitParams(), setup)
    # The same spec as the API's bounds {"knee_sign": [...]} and --bounds knees=as_built|flipped.
    narrowed = make_spec(ROBOT, GaitParams(), bounds={"knees": ("as_built", "flipped")},
                         worlds=1, cycles=1)  # fmt: skip
    assert spec == narrowed and spec.key() != make_spec(ROBOT, GaitParams(), worlds=1).key()
    assert {p.name: p for p in spec.free}["knee_sign"].choices == ("as_built", "flipped")
    # Knees not free: its ticks do not matter.
    free = {p.field: p.field in ("duty",) for p in PARAMS}
    assert "knee_sign" not in _display_setup(free=free, choices=untick).bounds
    # The current gait's choice may be the only one.
    flipped = GaitParams(knee_sign=(-1, -1, -1, -1))
    only = {"knee_sign": {"as_built": False, "front_flipped": False, "hind_flipped": False}}
    assert _display_setup(start=flipped, choices=only).bounds["knee_sign"] == ("flipped",)


def test_friendly_units_become_si_and_zero_means_no_limit():
    free = {p.field: p.field in ("swing_height_m", "keyframes") for p in PARAMS}
    setup = _display_setup(
        target_speed_cm_s=12.5,
        free=free,
        bounds={"swing_height_m": (1.0, 2.0), "keyframes": (12.0, 30.0)},
        trials=0,
        minutes=1.5,
    )
    assert setup.target_speed_mps == pytest.approx(0.125)
    assert setup.free == ("swing_height_m", "keyframes")
    assert setup.bounds["swing_height_m"] == pytest.approx((0.01, 0.02))
    assert setup.bounds["keyframes"] == (12.0, 30.0)
    assert setup.trials is None and setup.timeout_s == pytest.approx(90.0)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"target_speed_cm_s": 0.0}, "target speed (cm/s): above 0"),
        ({"target_speed_cm_s": math.nan}, "target speed (cm/s): above 0"),
        ({"target_speed_cm_s": 250.0}, "at most 200"),
        ({"free": {}}, "free parameters: tick at least one"),
        ({"bounds": {"duty": (60.0, 60.0)}}, "Duty (% support): the lower bound must be below"),
        ({"trials": 2.5}, "budget: trials: a whole number of at least 0"),
        ({"trials": -1}, "budget: trials: a whole number"),
        ({"minutes": -1.0}, "budget: minutes must be 0 (no limit) or more"),
        ({"workers": 0}, "workers: a whole number of at least 1"),
        ({"worlds": None}, "worlds: a whole number of at least 1"),
        ({"target_yaw_rate_deg_s": 343.78}, "target yaw rate (°/s): from -343.77 to 343.77"),
        ({"target_yaw_rate_deg_s": math.inf}, "target yaw rate (°/s): a number from -343.77"),
        ({"target_lateral_speed_cm_s": -100.5}, "target lateral speed (cm/s): from -100 to 100"),
        ({"start": GaitParams(lateral_stride_m=0.3, period_s=0.2)}, "target lateral speed"),
        (
            {"choices": {"knee_sign": {"as_built": False}}},
            "Knees: the current gait's choice (as built) is not ticked: tick 'Try knees: as "
            "built', or change the gait's knees",
        ),
        (
            {"choices": {"knee_sign": dict.fromkeys(PARAMS_KNEES, False)}},
            "Knees: tick at least one choice to try",
        ),
        (
            {"start": GaitParams(knee_sign=(1, -1, 1, -1))},
            "Knees: the current gait's choice (1,-1,1,-1) is none of the choices: change the "
            "gait's knees, or untick 'Free: Knees'",
        ),
    ],
)
def test_a_bad_control_is_refused_in_one_line_naming_it(changes, message):
    with pytest.raises(TuningError) as refused:
        _display_setup(**changes)
    assert message in str(refused.value) and "\n" not in str(refused.value)


# --- what the panel shows -----------------------------------------------------------------


def _record(number, state="complete", score=None, speed=0.05, roll=2.0, params=None):
    figures = {}
    if state == "complete":
        figures = {
            "speed_mps": speed,
            "speed_ratio": speed / 0.1,
            "roll_rms_deg": roll,
            "pitch_rms_deg": 1.0,
            "drift_cm_per_m": 3.0,
            "yaw_deg_per_m": 10.0,
            "slip_mm": 4.0,
            "torque_ratio": 0.61,
        }
    return TrialRecord(number, state, score, {}, params, figures, failure=None)


def _status(**changes) -> TuningStatus:
    values = dict(
        study_name="little_quadruped-0.1mps-abcd1234",
        storage="sqlite:///tuning.db",
        running=True,
        stopping=False,
        workers=2,
        trials_budget=20,
        timeout_s=None,
        started=7,
        finished=5,
        complete=3,
        fell=1,
        infeasible=1,
        failed=0,
        elapsed_s=42.0,
        study_trials=5,
        best=_record(4, score=8.812),
        active={5: 0.4, 6: 0.1},
    )
    return TuningStatus(**(values | changes))


def test_progress_shows_trials_done_of_the_budget_and_the_best_score_so_far():
    status = _status()
    assert progress_percent(status) == 25.0
    text = progress_text(status)
    assert "**Tuning** study `little_quadruped-0.1mps-abcd1234` on 2 worker(s)" in text
    done = "done (3 complete, 0 cut short, 1 fell, 1 infeasible, 0 failed) in 42 s"
    assert f"Trials: **5 of 20** {done}" in text
    assert "Best score so far: **8.81** (trial 4; lower is better)" in text
    assert "Running: trial 5 (40 %), trial 6 (10 %)." in text
    # A time budget that is used faster than the trials.
    timed = _status(timeout_s=60.0, elapsed_s=45.0)
    assert progress_percent(timed) == 75.0 and "in 45 s of 60 s" in progress_text(timed)


@pytest.mark.parametrize(
    ("changes", "head", "percent"),
    [
        ({"started": 20, "finished": 20}, "**Done:** the budget of 20 trials is used.", 100.0),
        ({"timeout_s": 600.0, "elapsed_s": 601.0}, "the time limit of 10.0 min is reached", 100.0),
        ({}, "**Stopped:** every finished trial is kept", 25.0),
        ({"error": "OperationalError: database is locked"}, "**Ended early:** Operational", 25.0),
        ({"trials_budget": None}, "**Stopped:**", 100.0),
    ],
)
def test_how_a_run_ended_is_said(changes, head, percent):
    status = _status(running=False, active={}, **changes)
    text = progress_text(status)
    assert text.startswith(head) or head in text.splitlines()[0]
    assert "Running:" not in text
    assert progress_percent(status) == percent


def test_no_complete_trial_yet_and_stopping_are_said():
    text = progress_text(_status(best=None, stopping=True))
    assert text.startswith("**Stopping:**") and "none yet (no complete trial)" in text
    assert progress_percent(_status(trials_budget=None)) == 0.0  # no budget, running


def test_the_history_chart_has_the_score_of_complete_trials_and_the_best_so_far():
    records = [
        _record(0, score=40.0),
        _record(1, "failed"),
        _record(2, score=24.0),
        _record(3, "fell"),
        _record(4, score=30.0),
        _record(5, score=9.0),
    ]
    numbers, scores, best = history_chart_data(records)
    np.testing.assert_array_equal(numbers, [0, 2, 4, 5])
    np.testing.assert_array_equal(scores, [40.0, 24.0, 30.0, 9.0])
    np.testing.assert_array_equal(best, [40.0, 24.0, 24.0, 9.0])
    assert all(a.size == 0 for a in history_chart_data([_record(0, "failed")]))


def test_the_tradeoff_chart_has_every_trial_and_the_front_nothing_beats():
    records = [
        _record(0, score=1.0, speed=0.05, roll=1.0),
        _record(1, score=1.0, speed=0.08, roll=3.0),  # beaten by 3: slower and rolls more
        _record(2, score=1.0, speed=0.04, roll=2.0),  # beaten by 0
        _record(3, score=1.0, speed=0.09, roll=2.5),
        _record(4, "infeasible"),
    ]
    speed, roll, front = tradeoff_chart_data(records)
    np.testing.assert_allclose(speed, [4.0, 5.0, 8.0, 9.0])  # cm/s, ascending
    np.testing.assert_allclose(roll, [2.0, 1.0, 3.0, 2.5])
    np.testing.assert_allclose(front, [1.0, 1.0, 2.5, 2.5])  # least roll this fast or faster
    # The front touches exactly the trials no other beats on both speed and roll.
    unbeaten = [
        k
        for k in range(speed.size)
        if not any(
            speed[j] >= speed[k]
            and roll[j] <= roll[k]
            and (speed[j], roll[j]) != (speed[k], roll[k])
            for j in range(speed.size)
        )
    ]
    assert unbeaten == [k for k in range(speed.size) if roll[k] == front[k]] == [1, 3]
    assert all(a.size == 0 for a in tradeoff_chart_data([_record(0, "failed")]))


def test_the_figures_table_puts_the_best_beside_the_current_gait_with_the_targets():
    best = GaitFigures("Best: trial 4", _record(4, score=8.8, speed=0.074).figures, 8.8)
    current = GaitFigures("Current: trial 0", _record(0, score=40.0, speed=0.032).figures, 40.0)
    text = figures_markdown(best, current, 0.1, "worst of 8 worlds", ["speed_ratio 0.74 < 0.95"])
    rows = {
        line.split("|")[1].strip(): [cell.strip() for cell in line.split("|")[2:5]]
        for line in text.splitlines()
        if line.startswith("| ") and "---" not in line
    }
    assert rows["Figure"] == ["Best: trial 4", "Current: trial 0", "Target"]
    assert rows["Speed (cm/s)"] == ["7.4 (74 %)", "3.2 (32 %)", "≥ 9.5"]
    assert rows["Roll RMS (°)"] == ["2.00", "2.00", "< 2"]
    assert rows["Lateral drift (cm per m walked)"][2] == "< 2"
    assert rows["Peak torque (% of stall)"] == ["61", "61", "< 80"]
    assert rows["Score (lower is better)"][:2] == ["8.8", "40"]
    assert "the worst of 8 worlds" in text and "The best misses: speed_ratio 0.74" in text
    empty = figures_markdown(best, None, 0.1, "worst of 8 worlds", [])
    assert "Run the physics check, or Apply" in empty and "meets every target" in empty


def test_the_current_gait_is_a_trial_of_the_study_or_its_physics_check():
    gait = GaitParams(swing_height_m=0.02)
    trial = _record(3, score=5.0, params=gait)
    found = current_figures(gait, {gait: trial}, None, 0.1)
    assert found is not None and found.where == "Current: trial 3" and found.score == 5.0
    assert current_figures(GaitParams(), {gait: trial}, None, 0.1) is None


def test_the_values_table_shows_the_free_parameters_in_slider_units():
    best = GaitParams(swing_height_m=0.0052, duty=0.65, period_s=1.31, stride_m=0.131)
    text = values_markdown([BY_FIELD[f] for f in ("swing_height_m", "duty", "period_s")],
                           best, GaitParams())  # fmt: skip
    assert "| Swing height (cm) | 0.52 | 3.00 |" in text
    assert "| Duty (% support) | 65.0 | 50.0 |" in text
    assert "| Period (s) | 1.310 | 1.000 |" in text
    assert "| Stride (cm), speed gain × target speed × period | 13.10 | 10.00 |" in text
    assert values_markdown([], None, GaitParams()) == ""
    # The knee choice by name, the speed gain as planned speed over the target.
    flipped = best.updated(knee_sign=(-1, -1, -1, -1))
    text = values_markdown([BY_FIELD["knee_sign"], BY_FIELD["speed_gain"]], flipped,
                           GaitParams(), 0.08)  # fmt: skip
    assert "| Knees (flipped, as built, front or hind flipped) | flipped | as built |" in text
    assert "| Speed gain (planned / target) | 1.250 | 1.250 |" in text


# --- the panel on a real server, a real session and real (tiny) physics tunings ---------------


@pytest.fixture
def panel(session) -> Iterator[TunePanel]:
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    physics = PhysicsPanel(server, session)
    saved: list[str] = []
    tune = TunePanel(server, session, physics, lambda: "little_quadruped", saved.append)
    tune.saved = saved  # type: ignore[attr-defined]  # what the designer would list
    try:
        yield tune
    finally:
        tune.stop()
        physics.stop()
        server.stop()


def _tiny(panel: TunePanel, trials: int) -> None:
    c = panel.controls
    c.trials.value, c.workers.value, c.worlds.value, c.cycles.value = trials, 1, 1, 1
    for name, box in c.free.items():
        box.value = name in ("swing_height_m", "duty")


def test_a_tuning_started_through_the_api_shows_and_is_applied_and_saved_in_the_panel(
    panel, session
):
    c = panel.controls
    assert c.status.content == IDLE_TEXT and c.apply.disabled and c.save.disabled
    assert session.loaded_tuning is None  # the panel alone does not load Optuna
    client = TestClient(create_app(session, ApiSettings()))
    # Ten trials, so that it still runs when the panel's Start is pressed below.
    assert client.post("/api/tune/start", json=TINY_API | {"trials": 10}).status_code == 202
    run = session.tuning.current
    wait_until(lambda: "**Tuning** study" in c.status.content, what="the API's run in the panel")
    assert run.study_name in c.status.content and c.start.disabled and not c.stop.disabled
    _tiny(panel, 1)
    assert panel.start() is None  # one tuning at a time, whoever started it
    assert c.message.content == "**Not started:** a tuning is already running: stop it first"
    assert session.tuning.current is run

    wait_until(lambda: not run.running, timeout_s=TUNING_TIMEOUT_S, what="the tuning's end")
    wait_until(lambda: "**Done:**" in c.status.content, what="the end in the panel")
    assert c.progress.value == 100.0 and not c.apply.disabled and not c.save.disabled
    assert c.history.visible and c.history.data[0].size == run.status().complete
    best = run.best()
    assert f"Best score so far: **{best.score:.3g}** (trial {best.number}" in c.status.content
    assert f"Best: trial {best.number}" in c.figures.content
    assert "Current: trial 0" in c.figures.content  # the session's gait was the start

    assert panel.apply() == best
    assert session.params == best.params
    assert c.message.content.startswith(f"Applied trial {best.number}: the sliders hold")
    assert panel.physics.job is not None and panel.physics.controls.show_robot.value
    assert panel.physics.job.wait(120)
    wait_until(lambda: f"Current: trial {best.number}" in c.figures.content, what="current")

    # Saved with its figures; a bad or taken name is one visible line and writes nothing.
    assert c.preset_name.value.startswith("tuned little_quadruped-0.1mps-")
    save_preset("kept", GaitParams(duty=0.6))
    kept = (presets_dir() / "kept.json").read_bytes()
    for name, refusal in (("bad/name", "preset name 'bad/name'"), ("kept", "'kept' exists")):
        c.preset_name.value = name
        panel.save()
        assert c.message.content.startswith("**Not saved:**") and refusal in c.message.content
        assert "\n" not in c.message.content
    assert (presets_dir() / "kept.json").read_bytes() == kept
    assert list_presets() == ["kept"] and panel.saved == []
    c.preset_name.value = "tuned trot 1"
    panel.save()
    assert c.message.content == "Saved the best gait as preset **tuned trot 1**, with its figures."
    assert panel.saved == ["tuned trot 1"] and load_preset("tuned trot 1") == best.params
    document = json.loads((presets_dir() / "tuned trot 1.json").read_text())
    assert document["figures"]["worst_world"] == best.figures
    assert document["figures"]["worlds"] == 1 and document["figures"]["score"] == best.score
    assert document["source"]["study"] == run.study_name
    assert document["source"]["trial"] == best.number


def test_the_turning_and_sideways_targets_follow_the_gaits_command_until_edited(panel, session):
    c = panel.controls
    assert (c.target_yaw_rate.value, c.target_lateral_speed.value) == (0.0, 0.0)
    assert c.target_yaw_rate.label == "Target yaw rate (°/s)"
    assert c.target_lateral_speed.label == "Target lateral speed (cm/s)"
    session.update(yaw_rate_rad_s=0.2, lateral_stride_m=0.02)
    assert c.target_yaw_rate.value == round(math.degrees(0.2), 6)
    assert c.target_lateral_speed.value == 2.0
    c.target_yaw_rate.value = 5.0  # edited: it stays
    session.update(yaw_rate_rad_s=0.3, lateral_stride_m=0.03)
    assert (c.target_yaw_rate.value, c.target_lateral_speed.value) == (5.0, 3.0)
    setup = panel.setup()
    assert setup.target_yaw_rate_rad_s == pytest.approx(math.radians(5.0))
    assert setup.target_lateral_speed_mps == 0.03  # the gait's own, exactly
    assert [b.label for b in c.choices["knee_sign"].values()] == [
        "Try knees: as built", "Try knees: flipped", "Try knees: front flipped",
        "Try knees: hind flipped",
    ]  # fmt: skip
    assert all(b.value and b.visible for b in c.choices["knee_sign"].values())


def test_a_gait_beyond_the_tuners_targets_starts_the_panel_at_their_nearest():
    """A backward gait, sideways faster than 1 m/s: the designer still starts (viser refuses
    an input's first value outside its range)."""
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        gait = GaitParams(stride_m=-0.05, lateral_stride_m=0.3, period_s=0.2, yaw_rate_rad_s=-6)
        c = build_tune_controls(server, PARAMS, gait)
        assert c.target_speed.value == 0.1 and c.target_lateral_speed.value == 100.0
        assert c.target_yaw_rate.value == -343.77
    finally:
        server.stop()


def test_a_tuning_started_in_the_panel_is_the_sessions_that_the_api_reports(panel, session):
    c = panel.controls
    c.free["duty"].value = True
    c.bounds["duty"].value = (60.0, 70.0)  # the start's 50 % is outside: refused, not started
    assert panel.start() is None
    assert "**Not started:** duty: the start value 0.5 is outside the bounds" in c.message.content
    c.bounds["duty"].value = (50.0, 70.0)
    c.choices["knee_sign"]["as_built"].value = False  # the start's knees: refused too
    assert panel.start() is None
    assert c.message.content.startswith(
        "**Not started:** Knees: the current gait's choice (as built) is not ticked"
    )
    assert session.loaded_tuning is None or session.tuning.current is None
    assert not c.start.disabled and c.status.content == IDLE_TEXT

    _tiny(panel, 1)
    c.free["knee_sign"].value = True
    c.choices["knee_sign"]["as_built"].value = True
    c.choices["knee_sign"]["hind_flipped"].value = False
    c.target_speed.value = 8.0
    c.target_yaw_rate.value = 3.0
    c.target_lateral_speed.value = -0.5
    run = panel.start()
    assert run is not None and session.tuning.current is run and c.message.content == ""
    assert run.spec.target_speed_mps == pytest.approx(0.08)
    assert run.spec.target_yaw_rate_rad_s == pytest.approx(math.radians(3.0))
    assert run.spec.target_lateral_speed_mps == pytest.approx(-0.005)
    assert [p.name for p in run.spec.free] == ["swing_height_m", "duty", "knee_sign"]
    assert run.spec.free[2].choices == ("as_built", "flipped", "front_flipped")
    assert (len(run.spec.worlds), run.spec.simulation.cycles, run.workers) == (1, 1, 1)
    client = TestClient(create_app(session, ApiSettings()))
    assert client.get("/api/tune").json()["study"] == run.study_name
    wait_until(lambda: not run.running, timeout_s=TUNING_TIMEOUT_S, what="the tuning's end")
    wait_until(lambda: "**Done:**" in c.status.content, what="the end in the panel")
    assert "Target speed 8.0 cm/s" in c.figures.content


def test_after_a_robot_switch_a_tuning_is_for_the_new_robot():
    session = Session()
    manager = session.tuning
    _path, robot = save_checked(build_robot("long_legs", 0.1, 0.08, 0.02, 0.02, 0.09, 0.09))
    session.set_robot(robot)
    assert manager.robot is robot  # else its start would refuse the spec made for the new one
    height = {p.field: p for p in tune_params(robot)}["body_height_m"]
    assert height.default_high > BY_FIELD["body_height_m"].default_high  # longer legs


def test_off_loopback_the_panel_is_behind_the_token():
    session = Session()
    with remote_designer(session, token="right-token") as designer:
        ws = f"ws://127.0.0.1:{designer.server.get_port()}"
        refused = try_to_set(ws, "Target speed (cm/s)", 5.0, origin=designer.url)
        assert refused.status == 401 and refused.messages == []
        assert designer.tune.controls.target_speed.value == 10.0
        allowed = try_to_set(
            ws, "Target speed (cm/s)", 5.0, headers={"Authorization": "Bearer right-token"}
        )
        assert allowed.status is None and allowed.sent_update
        wait_until(lambda: designer.tune.controls.target_speed.value == 5.0, what="5 cm/s")
        assert session.loaded_tuning is None
