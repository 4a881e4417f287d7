"""Every robot's default gait (app.planning.default_gait): the built-in robot's is the paper's
experiment exactly; every imported or built robot gets one of its own at import, kept in its
robot.json, feasible by construction; the front ends (CLI flags, session, sliders, tuner, stand
pose) start from it."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.core.paths import user_robots_dir
from app.model.robot import DEFAULT_ROBOT_DIR, default_robot, load_robot
from app.planning.default_gait import (
    DefaultGaitError,
    derive_default_gait,
    leg_length_m,
    robot_default_gait,
    stored_default_gait,
)
from app.planning.gait import GaitParams, plan
from app.robot_import import import_urdf
from app.robot_import.builder import build_robot
from app.robot_import.checked import check_loads, save_checked
from app.runtime.session import Session
from app.servo.poses import stand_pose
from tests.unit.cli.test_plan import assert_one_line_user_error, run_main
from tests.unit.robot_import.test_imported_robots import SAMPLES

# A Mini Pupper's size (legs about 0.11 m) and a SpotMicro's (CHAMP's spotmicro description:
# its shoulders 5.5 cm outboard of the hip axes, in w here, as the paper's layout has no
# sideways offset).
PUPPER = ("--b", "0.059", "--w", "0.05", "--h", "0", "--l1", "0", "--l2", "0.05", "--l3", "0.06")
SPOT = ("--b", "0.093", "--w", "0.094", "--h", "0", "--l1", "0", "--l2", "0.1075",
        "--l3", "0.13")  # fmt: skip


def _new(capsys, name: str, dims: tuple[str, ...], *extra: str) -> str:
    code, out, err = run_main(capsys, "robot", "new", name, *dims, *extra)
    assert code == 0, err
    return out


def test_the_built_in_robots_default_is_the_papers_experiment_exactly():
    robot = default_robot()
    assert robot_default_gait(robot) == GaitParams()
    assert json.loads((DEFAULT_ROBOT_DIR / "robot.json").read_text())["default_gait"] == {}
    assert Session(robot).params == GaitParams()


@pytest.mark.parametrize("sample", SAMPLES.values(), ids=SAMPLES.keys())
def test_every_imported_robot_gets_a_feasible_default_kept_in_its_folder(tmp_path, sample):
    source = tmp_path / f"{sample.robot}.urdf"
    source.write_text(sample.urdf())
    path, robot = save_checked(import_urdf(source).folder)
    stored = json.loads((path / "robot.json").read_text())["default_gait"]
    default = robot_default_gait(robot)
    assert GaitParams.model_validate(stored) == default == stored_default_gait(robot)
    result = plan(default, robot)
    assert result.feasible, result.problems[:2]
    # A gait, not a stand: it walks, lifts its feet, at a body height its legs reach.
    legs = leg_length_m(robot)
    assert 0.05 * legs < default.stride_m < 2.0 * legs
    assert 0.0 < default.swing_height_m <= 0.3 * default.stride_m + 1e-9
    assert default.keyframe_interval_s >= 0.02
    assert result.peak_joint_speed_rad_s <= 0.7 * robot.max_joint_speed_rad_s + 1e-9
    # Derived again from the loaded robot: the same, the search is deterministic.
    assert derive_default_gait(robot) == default
    # The robot still pickles (into the tuner's worker processes) with its default.
    assert robot_default_gait(pickle.loads(pickle.dumps(robot))) == default


def test_an_older_folder_without_a_default_derives_it_on_the_fly():
    folder = build_robot("old", 0.06, 0.05, 0.01, 0.02, 0.06, 0.06)
    robot = load_robot(folder.save())  # saved as before: no default_gait in robot.json
    assert robot.default_gait is None
    default = robot_default_gait(robot)
    assert plan(default, robot).feasible
    # What an import would have kept in its folder.
    kept = json.loads(check_loads(folder).text("robot.json"))["default_gait"]
    assert GaitParams.model_validate(kept) == default


@pytest.mark.parametrize(("name", "dims"), [("pupper", PUPPER), ("spot", SPOT)])
def test_robot_new_shows_the_default_and_plan_uses_it_with_no_flags(capsys, name, dims):
    out = _new(capsys, name, dims)
    assert "default gait: stride" in out
    code, out, err = run_main(capsys, "plan", "--robot", name)
    assert code == 0, err
    data = json.loads(out)
    robot = load_robot(user_robots_dir() / name)
    assert data["feasible"] and GaitParams.model_validate(data["params"]) == robot_default_gait(
        robot
    )
    # Not the paper's experiment, the old default, which does not even fit the pupper's legs.
    assert robot_default_gait(robot) != GaitParams()
    assert plan(GaitParams(), robot).feasible == (name == "spot")
    code, out, _ = run_main(capsys, "robot", "show", name)
    assert code == 0
    gait = robot_default_gait(robot)
    line = next(line for line in out.splitlines() if "default gait:" in line)
    assert f"stride {100 * gait.stride_m:.1f} cm" in line
    assert f"body height {100 * gait.body_height_m:.1f} cm" in line
    code, out, _ = run_main(capsys, "robot", "show", name, "--format", "json")
    assert GaitParams.model_validate(json.loads(out)["default_gait"]) == gait
    # A flag given still overrides the default, and only its own field.
    code, out, _ = run_main(capsys, "plan", "--robot", name, "--duty", "0.6")
    params = json.loads(out)["params"]
    assert params["duty"] == 0.6 and params["stride_m"] == gait.stride_m


def test_a_robot_without_a_feasible_trot_is_saved_with_a_warning_and_commands_refuse(capsys):
    # Knees that barely bend: no body height lets the feet step.
    stiff = build_robot(
        "stiff", 0.06, 0.05, 0.01, 0.02, 0.06, 0.06, limits_rad={"knee": (-0.02, 0.02)}
    )
    path, robot = save_checked(stiff)
    assert "default_gait" not in json.loads((path / "robot.json").read_text())
    with pytest.raises(DefaultGaitError, match="no feasible default trot"):
        robot_default_gait(robot)
    code, out, _ = run_main(capsys, "robot", "show", "stiff")
    assert code == 0 and "default gait: none" in out
    code, _, err = run_main(capsys, "plan", "--robot", "stiff")
    assert_one_line_user_error(code, err, "--robot stiff", "no feasible default trot", "flags")
    # Flags given start from the paper's experiment: planned, and refused for what they are.
    code, _, err = run_main(capsys, "plan", "--robot", "stiff", "--stride", "0.02")
    assert_one_line_user_error(code, err, "infeasible gait", "joint")


def test_a_stored_default_that_is_not_a_gait_is_refused_in_one_line(capsys):
    path, _ = save_checked(build_robot("broken", 0.06, 0.05, 0.01, 0.02, 0.06, 0.06))
    settings_path = path / "robot.json"
    data = json.loads(settings_path.read_text())
    data["default_gait"]["stride_m"] = 7.0
    settings_path.write_text(json.dumps(data))
    code, _, err = run_main(capsys, "plan", "--robot", "broken")
    assert_one_line_user_error(code, err, "default_gait.stride_m")


@settings(
    max_examples=12,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    b=st.floats(0.03, 0.5),
    w=st.floats(0.03, 0.3),
    h=st.floats(-0.1, 0.2),
    l1=st.floats(0.0, 0.15),
    l2=st.floats(0.02, 0.4),
    l3=st.floats(0.02, 0.4),
    servo=st.sampled_from(["DS3218MG", "MG996R", "SG90"]),
)
def test_a_default_gait_is_feasible_by_construction_on_fuzzed_dimensions(
    b, w, h, l1, l2, l3, servo
):
    """``trotter robot new``'s dimensions, drawn in its ranges: the folder it saves holds a
    default that plans feasibly, or none, and then derivation says why in one line."""
    folder = check_loads(build_robot("fuzz", b, w, h, l1, l2, l3, servo=servo))
    settings_json = json.loads(folder.text("robot.json"))
    robot = load_robot(folder.save(overwrite=True))
    if "default_gait" not in settings_json:
        with pytest.raises(DefaultGaitError) as refused:
            robot_default_gait(robot)
        assert "\n" not in str(refused.value)
        return
    default = GaitParams.model_validate(settings_json["default_gait"])
    result = plan(default, robot)
    assert result.feasible, (default, result.problems[:2])
    assert default.stride_m > 0 and default.keyframe_interval_s >= 0.02


def test_sliders_scale_to_a_small_robot(capsys):
    from app.ui.controls import GAIT_FIELDS, gait_fields

    _new(capsys, "pupper", PUPPER)
    robot = load_robot(user_robots_dir() / "pupper")
    default = robot_default_gait(robot)
    fields = {spec.field: spec for spec in gait_fields(robot)}
    stride = fields["stride_m"]
    assert stride.maximum < 15.0  # cm: not the built-in robot's 30
    assert stride.minimum == -stride.maximum
    assert stride.maximum >= 100 * default.stride_m
    height = fields["body_height_m"]
    reach = 100 * (leg_length_m(robot) + robot.hip_positions_m[0, 2] * -1)
    assert height.minimum < 100 * default.body_height_m < height.maximum <= reach + 0.1
    assert fields["swing_height_m"].maximum >= 100 * default.swing_height_m
    # The built-in robot's are unchanged.
    assert gait_fields(default_robot()) == GAIT_FIELDS


def test_tuner_bounds_and_start_scale_to_the_robots_default(capsys):
    from app.tuning.space import DEFAULT_BOUNDS, default_bounds
    from app.tuning.spec import make_spec

    _new(capsys, "spot", SPOT)
    robot = load_robot(user_robots_dir() / "spot")
    default = robot_default_gait(robot)
    for field in ("period_s", "body_height_m", "swing_height_m"):
        low, high = default_bounds(field, robot)
        assert low < getattr(default, field) < high, field
    assert default_bounds("period_s", robot) != DEFAULT_BOUNDS["period_s"]
    assert default_bounds("period_s", default_robot()) == DEFAULT_BOUNDS["period_s"]
    spec = make_spec(robot, default, worlds=1)  # the default lies inside every bound
    assert spec.target_speed_mps == pytest.approx(default.body_speed_mps)
    assert spec.start == default


def test_the_session_stand_pose_and_reset_start_from_the_robots_default(capsys):
    _new(capsys, "pupper", PUPPER)
    robot = load_robot(user_robots_dir() / "pupper")
    default = robot_default_gait(robot)
    session = Session(robot)
    try:
        assert session.params == default and session.plan.feasible
        session.update(stride_m=0.01)
        session.reset()
        assert session.params == default
        # Switching robots from one's default takes the other's; Reset is that robot's.
        session.set_robot(default_robot())
        assert session.params == GaitParams()
        session.set_robot(robot)
        assert session.params == default
    finally:
        session.servo.disconnect()
    from app.model.kinematics import forward_kinematics

    feet = forward_kinematics(stand_pose(robot), robot)
    np.testing.assert_allclose(feet[:, 2], -default.body_height_m, atol=1e-9)


def test_the_folder_keeps_a_default_it_brings():
    folder = build_robot("kept", 0.06, 0.05, 0.01, 0.02, 0.06, 0.06)
    checked = check_loads(folder)
    mine = GaitParams.model_validate(json.loads(checked.text("robot.json"))["default_gait"])
    mine = mine.updated(stride_m=round(mine.stride_m / 2, 3))
    data = json.loads(checked.text("robot.json")) | {"default_gait": mine.model_dump(mode="json")}
    again = check_loads(type(folder)(folder.name, {**folder.files, "robot.json": json.dumps(data)}))
    assert json.loads(again.text("robot.json"))["default_gait"] == mine.model_dump(mode="json")
