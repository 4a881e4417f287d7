"""Presets belong to the robot they name: loaded for another robot (CLI --preset by file or by
name, the designer) they are refused in one line naming both; a preset from before presets
named their robot is the built-in robot's."""

from __future__ import annotations

import json
import shutil

import pytest

from app.core.paths import user_robots_dir
from app.model.robot import load_robot
from app.planning.default_gait import robot_default_gait
from app.planning.gait import GaitParams
from app.planning.presets import (
    PRESET_FORMAT,
    PresetError,
    load_preset,
    load_preset_file,
    presets_dir,
    save_preset,
)
from app.runtime.session import Session
from tests.support.browser_helpers import running_designer
from tests.unit.cli.test_plan import assert_one_line_user_error, run_main
from tests.unit.planning.test_default_gait import PUPPER


@pytest.fixture
def pupper(capsys):
    code, _, err = run_main(capsys, "robot", "new", "pupper", *PUPPER)
    assert code == 0, err
    return load_robot(user_robots_dir() / "pupper")


def test_a_preset_names_its_robot_and_loads_only_for_it(pupper, tmp_path):
    gait = robot_default_gait(pupper).updated(duty=0.6)
    path = save_preset("mine", gait, "pupper")
    assert json.loads(path.read_text())["robot"] == "pupper"
    assert load_preset("mine", "pupper") == gait
    assert load_preset_file(path, "pupper") == gait
    with pytest.raises(PresetError) as refused:
        load_preset_file(path, "little_quadruped")
    message = str(refused.value)
    assert "'pupper'" in message and "'little_quadruped'" in message and "\n" not in message
    # Copied into another robot's presets, it is still the pupper's.
    shutil.copy(path, presets_dir() / "mine.json")
    with pytest.raises(PresetError, match="made for robot 'pupper', not for robot"):
        load_preset("mine")


def test_the_cli_refuses_a_preset_of_another_robot_naming_both(capsys, pupper):
    path = save_preset("pup trot", robot_default_gait(pupper), "pupper")
    code, out, err = run_main(capsys, "plan", "--robot", "pupper", "--preset", str(path))
    assert code == 0, err
    assert GaitParams.model_validate(json.loads(out)["params"]) == robot_default_gait(pupper)
    code, _, err = run_main(capsys, "plan", "--preset", str(path))  # the built-in robot
    assert_one_line_user_error(code, err, "--preset", "'pupper'", "'little_quadruped'")
    code, _, err = run_main(capsys, "simulate", "--preset", str(path), "--cycles", "1")
    assert_one_line_user_error(code, err, "'pupper'", "'little_quadruped'")


def test_a_preset_without_a_robot_is_the_built_in_robots(capsys, pupper, tmp_path):
    old = tmp_path / "old.json"
    params = GaitParams(stride_m=0.08)
    old.write_text(
        json.dumps(
            {"format": PRESET_FORMAT, "name": "old", "params": params.model_dump(mode="json")}
        )
    )
    assert load_preset_file(old) == params
    assert load_preset_file(old, "little_quadruped") == params
    code, _, err = run_main(capsys, "plan", "--robot", "pupper", "--preset", str(old))
    assert_one_line_user_error(code, err, "'little_quadruped'", "'pupper'")


def test_the_designer_refuses_a_preset_of_another_robot_and_changes_nothing(pupper):
    path = save_preset("theirs", robot_default_gait(pupper), "pupper")
    presets_dir().mkdir(parents=True, exist_ok=True)
    shutil.copy(path, presets_dir() / "theirs.json")  # among the built-in robot's presets
    session = Session()
    with running_designer(session) as designer:
        before = session.params
        designer.presets.saved.options = ["theirs"]
        designer.presets.saved.value = "theirs"
        designer._on_load_preset(None)
        shown = designer.presets.message.content
        assert "Not loaded" in shown and "'pupper'" in shown and "'little_quadruped'" in shown
        assert session.params == before
