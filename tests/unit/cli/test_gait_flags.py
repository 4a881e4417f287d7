"""The velocity command and gait flags of ``trotter plan``, ``simulate`` and ``upload``."""

from __future__ import annotations

import json

import pytest

from app.cli import main
from app.planning.gait import GaitParams, plan
from app.planning.gait_library import GAITS


def run_main(capsys, *args: str) -> tuple[int, str, str]:
    try:
        code = main(list(args))
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_plan_takes_a_turn_a_sideways_stride_and_a_gait(capsys):
    code, out, err = run_main(
        capsys, "plan", "--yaw-rate", "0.5", "--lateral-stride", "0.02", "--gait", "pace"
    )
    assert code == 0, err
    data = json.loads(out)
    expected = GaitParams(yaw_rate_rad_s=0.5, lateral_stride_m=0.02, gait="pace")
    assert GaitParams.model_validate(data["params"]) == expected
    assert data["params"]["phase_offsets"] == list(GAITS["pace"].phase_offsets)
    reference = plan(expected)
    assert [f["body_yaw_rad"] for f in data["frames"]] == reference.body_yaw_rad.tolist()
    assert data["frames"][7]["feet_world_m"]["RH"] == reference.feet_world_m[7, 2].tolist()


def test_the_gait_brings_its_default_duty_unless_duty_is_given(capsys):
    code, out, err = run_main(capsys, "plan", "--gait", "walk", "--period", "2")
    assert code == 0, err
    assert json.loads(out)["params"]["duty"] == GAITS["walk"].default_duty
    code, out, err = run_main(capsys, "plan", "--gait", "walk", "--period", "2", "--duty", "0.76")
    assert code == 0, err
    assert json.loads(out)["params"]["duty"] == 0.76
    code, out, err = run_main(capsys, "plan", "--stride", "-0.1")
    assert code == 0, err
    assert json.loads(out)["body_speed_mps"] == -0.1


@pytest.mark.parametrize("command", ["plan", "simulate", "upload"])
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--gait", "walk", "--duty", "0.5"], "--duty: Value error, the walk gait needs a duty"),
        (["--yaw-rate", "9"], "--yaw-rate: Input should be less than or equal to 6"),
        (["--lateral-stride", "-1"], "--lateral-stride: Input should be greater than or equal"),
        (["--gait", "gallop"], "argument --gait: invalid choice: 'gallop'"),
        (["--yaw-rate", "left"], "argument --yaw-rate: invalid float value: 'left'"),
    ],
)
def test_bad_command_flags_are_one_line_with_exit_2(command, args, message, capsys):
    code, out, err = run_main(capsys, command, *args)
    assert code == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"trotter {command}: error: {message}")


@pytest.mark.parametrize("command", ["plan", "simulate", "upload"])
def test_help_names_the_new_flags(command, capsys):
    code, out, _ = run_main(capsys, command, "--help")
    assert code == 0
    for flag in ("--lateral-stride", "--yaw-rate", "--gait", "walk"):
        assert flag in out
