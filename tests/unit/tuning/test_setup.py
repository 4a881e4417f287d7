"""What a tuning is set up from: the tunable parameters (read from GaitParams), their bounds,
the perturbed worlds, the score and the targets, and the Pareto front."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import Field

import app.tuning.space as space
from app.model.robot import default_robot
from app.physics import SimulationSettings, simulate
from app.planning.gait import GaitParams, plan
from app.tuning.evaluate import Candidate, candidate_params, evaluate_gait
from app.tuning.score import (
    ScoreSettings,
    aggregate,
    combined_score,
    target_misses,
    world_figures,
    world_score,
)
from app.tuning.space import TuningError, resolve_name, search_space, tunables
from app.tuning.spec import make_spec
from app.tuning.study import TrialRecord, pareto_front
from app.tuning.worlds import PerturbationRanges, draw_worlds

ROBOT = default_robot()


def test_every_scalar_gait_field_but_the_command_is_tunable_and_the_knees_too():
    scalar = {n for n, f in GaitParams.model_fields.items() if f.annotation in (float, int)}
    command = {"stride_m", "lateral_stride_m", "yaw_rate_rad_s"}
    assert set(tunables()) == scalar - command | {"knee_sign", "speed_gain"}
    assert tunables()["duty"].lower_open and tunables()["keyframes"].kind == "int"
    assert tunables()["knee_sign"].kind == "categorical"
    for name in ("lateral_stride", "yaw_rate"):
        with pytest.raises(TuningError, match=r"is not free, it is (the )?target"):
            resolve_name(name)


def test_the_knee_branch_is_a_choice_and_free_by_default():
    ranges = {p.name: p for p in search_space(ROBOT)}
    assert set(ranges) == {"swing_height_m", "duty", "period_s", "body_height_m", "sway",
                           "knee_sign", "speed_gain"}  # fmt: skip
    knees = ranges["knee_sign"]
    assert knees.choices == ("as_built", "flipped", "front_flipped", "hind_flipped")
    assert knees.contains("flipped") and not knees.contains(0.5)
    # Narrowed on the command line, by name or by signs (named canonically).
    name, choices = space.parse_bounds("knees=-1|1,1,-1,-1")
    assert (name, choices) == ("knee_sign", ("-1", "1,1,-1,-1"))
    narrowed = search_space(ROBOT, ("knees",), {name: choices})[0]
    assert narrowed.choices == ("flipped", "hind_flipped")
    assert search_space(ROBOT, ("knee_sign",), {"knee_sign": ("1,-1,1,-1",)})[0].choices == (
        "1,-1,1,-1",
    )
    with pytest.raises(TuningError, match="knee_sign choice 'sideways'") as caught:
        search_space(ROBOT, ("knee_sign",), {"knee_sign": ("sideways",)})
    assert "\n" not in str(caught.value)
    with pytest.raises(TuningError, match="distinct choices"):
        search_space(ROBOT, ("knee_sign",), {"knee_sign": ("flipped", "-1")})
    # A trial's choice becomes the field's signs; the start's signs name their choice.
    params, reason = candidate_params(GaitParams(), {"knee_sign": "front_flipped"}, 0.1)
    assert reason is None and params.knee_sign == (-1, -1, 1, 1)
    spec = make_spec(ROBOT, GaitParams(knee_sign=(-1, -1, -1, -1)), free=("knees", "duty"))
    assert spec.start_values() == {"knee_sign": "flipped", "duty": 0.5}
    with pytest.raises(TuningError, match="start value flipped is outside the choices as_built"):
        make_spec(ROBOT, GaitParams(knee_sign=(-1, -1, -1, -1)), free=("knees",),
                  bounds={"knees": ("as_built",)})  # fmt: skip


def test_the_speed_gain_plans_faster_than_the_target_and_starts_at_one():
    spec = make_spec(ROBOT, GaitParams())
    gain = {p.name: p for p in spec.free}["speed_gain"]
    assert (gain.low, gain.high) == (0.9, 1.2) and spec.start_values()["speed_gain"] == 1.0
    params, reason = candidate_params(spec.start, {"speed_gain": 1.1, "period_s": 0.8}, 0.1)
    assert reason is None and params.stride_m == pytest.approx(1.1 * 0.1 * 0.8)
    assert "speed_gain" not in params.model_dump()
    # Left out of the free set, the stride is target speed × period exactly.
    fixed = make_spec(ROBOT, GaitParams(), free=("period",))
    assert [p.name for p in fixed.free] == ["period_s"]


def test_the_balance_settings_are_suggested_on_the_free_parameters_only():
    spec = make_spec(ROBOT, GaitParams())  # the default free set
    assert spec.suggested[0] == spec.start_values() | {
        "knee_sign": "flipped", "duty": 0.55, "swing_height_m": 0.01,
    }  # fmt: skip
    assert len(spec.suggested) == 3
    assert spec.suggested[2] == spec.start_values() | {
        "knee_sign": "flipped", "duty": 0.68, "period_s": 0.5, "swing_height_m": 0.01,
    }  # fmt: skip
    only_duty = make_spec(ROBOT, GaitParams(), free=("duty",))
    assert only_duty.suggested == ({"duty": 0.55}, {"duty": 0.68})  # the first two: one duty
    narrow = make_spec(ROBOT, GaitParams(), free=("knees", "duty"), bounds={"knees": ("as_built",)})
    assert narrow.suggested == ()  # flipped knees are not a choice
    assert make_spec(ROBOT, GaitParams(), suggest=False).suggested == ()


def test_a_turning_target_sets_the_command_and_scores_the_yaw_against_it(paper_metrics):
    spec = make_spec(ROBOT, GaitParams(), target_yaw_rate_rad_s=0.3,
                     target_lateral_speed_mps=0.02)  # fmt: skip
    assert spec.start.yaw_rate_rad_s == 0.3 and spec.start.lateral_stride_m == pytest.approx(0.02)
    params, reason = candidate_params(spec.start, {"period_s": 1.2}, 0.1, 0.02, 0.3)
    assert reason is None and params.yaw_rate_rad_s == 0.3
    assert params.lateral_stride_m == pytest.approx(0.024)
    assert params.stride_m == pytest.approx(0.12)
    # Defaults: the start gait's own command.
    turning = make_spec(ROBOT, GaitParams(yaw_rate_rad_s=-0.2, lateral_stride_m=0.01))
    assert (turning.target_yaw_rate_rad_s, turning.target_lateral_speed_mps) == (-0.2, 0.01)
    # The yaw term is the error against the target yaw rate.
    import dataclasses

    duration = paper_metrics.duration_s
    turned = dataclasses.replace(paper_metrics, yaw_change_rad=0.3 * duration + 0.01,
                                 yaw_rate_rad_s=0.3 + 0.01 / duration)  # fmt: skip
    walked = max(paper_metrics.distance_m, 0.1 * 0.1 * duration)
    figures = world_figures(turned, 0.1, 0.3)
    assert figures["yaw_deg_per_m"] == pytest.approx(math.degrees(0.01) / walked)
    assert figures["yaw_rate_deg_s"] == pytest.approx(math.degrees(0.3 + 0.01 / duration))
    assert world_figures(turned, 0.1)["yaw_deg_per_m"] > 10 * figures["yaw_deg_per_m"]
    with pytest.raises(TuningError, match="target yaw rate 7 rad/s"):
        make_spec(ROBOT, GaitParams(), target_yaw_rate_rad_s=7.0)


def test_a_new_gait_field_is_tunable_and_sway_free_by_default(monkeypatch):
    class SwayingParams(GaitParams):
        sway: float = Field(0.0, ge=0.0, le=1.0, description="Body sway gain")
        blend_s: float = Field(0.1, ge=0.0, description="No upper limit: no default bounds")

    monkeypatch.setattr(space, "GaitParams", SwayingParams)
    assert "sway" in tunables() and "blend_s" in tunables()
    assert "sway" in space.default_free()
    ranges = {p.name: p for p in search_space(ROBOT)}
    assert (ranges["sway"].low, ranges["sway"].high) == (0.0, 1.0)
    with pytest.raises(TuningError, match="blend: has no default bounds"):
        search_space(ROBOT, ("blend",))
    assert search_space(ROBOT, ("blend",), {"blend": (0.0, 0.3)})[0].high == 0.3


@pytest.mark.parametrize(
    ("name", "field"),
    [("swing_height_m", "swing_height_m"), ("swing_height", "swing_height_m"),
     ("swing-height", "swing_height_m"), ("period", "period_s"), ("duty", "duty")],
)  # fmt: skip
def test_names_as_field_short_name_or_flag(name, field):
    assert resolve_name(name) == field


@pytest.mark.parametrize(
    ("free", "bounds", "message"),
    [
        (("stride",), None, "the stride is not free"),
        (("wings",), None, "not a tunable gait parameter (choose from "),
        (("duty",), {"duty": (0.7, 0.5)}, "lower bound must be below the upper"),
        (("duty",), {"duty": (0.0, 0.5)}, "bound 0 is outside its limits (0, 1)"),
        (("keyframes",), {"keyframes": (10.5, 20)}, "whole-number bounds"),
        (("duty",), {"swing_height": (0.01, 0.02)}, "not free"),
        ((), None, "nothing to tune"),
    ],
)
def test_a_bad_search_space_is_refused_in_one_line(free, bounds, message):
    with pytest.raises(TuningError) as caught:
        search_space(ROBOT, free, bounds)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_a_start_outside_its_bounds_is_refused():
    with pytest.raises(TuningError, match=r"start value 0\.03 is outside the bounds 0\.005:0\.02"):
        make_spec(ROBOT, GaitParams(), bounds={"swing_height": (0.005, 0.02)})


def test_the_stride_follows_the_target_speed():
    spec = make_spec(ROBOT, GaitParams(stride_m=0.3), target_speed_mps=0.08)
    assert spec.start.stride_m == pytest.approx(0.08)  # 0.08 m/s × 1 s
    params, reason = candidate_params(spec.start, {"period_s": 1.25}, 0.08)
    assert reason is None and params.stride_m == pytest.approx(0.1)
    assert make_spec(ROBOT, GaitParams(stride_m=0.06, period_s=0.8)).target_speed_mps == 0.075


def test_worlds_are_reproducible_cover_their_ranges_and_start_with_the_model():
    ranges = PerturbationRanges()
    worlds = draw_worlds(9, seed=7, robot_mass_kg=1.36, ranges=ranges)
    assert worlds == draw_worlds(9, seed=7, robot_mass_kg=1.36, ranges=ranges)
    assert worlds != draw_worlds(9, seed=8, robot_mass_kg=1.36, ranges=ranges)
    assert worlds[0].label().startswith("as modelled")
    drawn = worlds[1:]
    friction = np.array([w.friction for w in drawn])
    assert friction.min() >= 0.5 and friction.max() <= 1.2
    # Latin hypercube: one world in each eighth of every range.
    slices = np.floor((friction - 0.5) / 0.7 * 8).astype(int)
    assert sorted(slices.tolist()) == list(range(8))
    latency = np.array([w.command_latency_s for w in drawn])
    assert sorted(np.floor(latency / 0.03 * 8).astype(int).tolist()) == list(range(8))
    payload = np.array([w.payload_kg for w in drawn])
    assert payload.min() >= 0 and payload.max() <= 0.2 * 1.36
    assert all(abs(c) <= 0.01 for w in drawn for c in w.com_offset_m[:2])
    assert all(w.com_offset_m[2] == 0 for w in drawn)
    # Each is a valid world for the physics check.
    assert drawn[0].settings(SimulationSettings(cycles=2)).cycles == 2


@pytest.fixture(scope="module")
def paper_metrics():
    return simulate(plan(GaitParams()), SimulationSettings(cycles=2)).metrics


def test_world_figures_come_from_the_physics_metrics(paper_metrics):
    m = paper_metrics
    figures = world_figures(m, 0.1)
    assert figures["speed_ratio"] == pytest.approx(m.mean_forward_speed_mps / 0.1)
    assert figures["roll_rms_deg"] == pytest.approx(math.degrees(m.roll_rms_rad))
    assert figures["drift_cm_per_m"] == pytest.approx(100 * abs(m.lateral_drift_m) / m.distance_m)
    assert figures["torque_ratio"] == m.torque_ratio
    assert world_score(figures, ScoreSettings()) > 10  # the paper's gait walks at a third


def test_the_worst_world_or_a_quantile_scores():
    a = dict.fromkeys(
        ("speed_mps", "roll_rms_deg", "pitch_rms_deg", "drift_cm_per_m", "yaw_deg_per_m",
         "slip_mm"), 0.0,
    ) | {"speed_ratio": 1.0, "torque_ratio": 0.5}  # fmt: skip
    b = a | {"speed_ratio": 0.9, "speed_mps": 0.09, "roll_rms_deg": 4.0}
    worst = aggregate([a, b], 1.0)
    assert worst["speed_ratio"] == 0.9 and worst["roll_rms_deg"] == 4.0
    assert combined_score([a, b], ScoreSettings()) == pytest.approx(0.1 / 0.05 + 4 / 2)
    assert combined_score([a, b], ScoreSettings(quantile=0.5)) == pytest.approx(2.0)
    assert target_misses(a) == []
    assert target_misses(worst) == ["speed_ratio 0.9 < 0.95", "roll_rms_deg 4 >= 2"]


def test_infeasible_and_invalid_candidates_are_not_simulated():
    spec = make_spec(ROBOT, GaitParams(), worlds=1, cycles=1)

    def candidate(values):
        params, reason = candidate_params(spec.start, values, 0.1)
        return Candidate(0, values, params, reason, ROBOT, spec.worlds, spec.simulation,
                         spec.score, 0.1)  # fmt: skip

    gap = evaluate_gait(candidate({"duty": 0.4}), lambda f: None)
    assert gap.outcome == "infeasible" and "no foot on the ground" in gap.failure
    invalid = evaluate_gait(candidate({"period_s": 6.0}), lambda f: None)  # stride 0.6 m
    assert invalid.outcome == "infeasible" and "stride_m" in invalid.failure
    walked = evaluate_gait(candidate({"swing_height_m": 0.01}), lambda f: None)
    assert walked.outcome == "complete" and walked.simulations == 1 and walked.score > 0


def test_a_candidate_worse_than_the_best_after_its_first_world_is_cut_short():
    spec = make_spec(ROBOT, GaitParams(), worlds=3, cycles=1)

    def candidate(prune_above, quantile=1.0):
        score = ScoreSettings(quantile=quantile)
        return Candidate(0, {}, spec.start, None, ROBOT, spec.worlds, spec.simulation, score,
                         0.1, prune_above=prune_above)  # fmt: skip

    full = evaluate_gait(candidate(None), lambda f: None)
    assert full.outcome == "complete" and full.simulations == 3
    first = world_score(full.world_figures[0], ScoreSettings())
    cut = evaluate_gait(candidate(first - 1e-6), lambda f: None)
    assert cut.outcome == "pruned" and cut.simulations == 1
    assert cut.score == pytest.approx(first) and cut.world_figures == full.world_figures[:1]
    assert "after 1 of 3 worlds" in cut.failure
    # Above the best it never is: the full score is at least every world's.
    kept = evaluate_gait(candidate(full.score), lambda f: None)
    assert kept.outcome == "complete" and kept.score == full.score
    # Scored by a quantile, the first worlds bound nothing: no cut.
    assert evaluate_gait(candidate(0.0, quantile=0.75), lambda f: None).outcome == "complete"


def test_the_pareto_front_keeps_the_trials_nothing_beats():
    def record(number, speed_ratio, roll):
        figures = {"speed_ratio": speed_ratio, "roll_rms_deg": roll, "pitch_rms_deg": 0.0}
        return TrialRecord(number, "complete", 1.0, {}, None, figures)

    records = [record(0, 0.9, 1.0), record(1, 0.8, 0.5), record(2, 0.8, 1.5), record(3, 0.95, 3)]
    front = pareto_front(records)
    assert [r.number for r in front] == [3, 0, 1]


@pytest.mark.parametrize("style", ["unitree", "anymal"])
def test_an_imported_robot_has_default_bounds_round_the_height_it_stands_at(tmp_path, style):
    """Not the paper's layout (no L1, L2, L3): the bounds come from its own leg lengths."""
    from app.tuning.space import default_bounds
    from tests.support.urdf_samples import Sample
    from tests.unit.robot_import.test_imported_robots import _import

    _, robot = _import(tmp_path, Sample(style=style))
    assert robot.paper is None
    low, high = default_bounds("body_height_m", robot)
    assert low < robot.default_body_height_m < high
    swing_low, swing_high = default_bounds("swing_height_m", robot)
    assert 0 < swing_low < swing_high < high - low + 0.1
