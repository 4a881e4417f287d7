"""`trotter plan`: the real entry point, in a subprocess and in-process, for JSON, CSV, --output and
bad input (one line on stderr, exit code 2, no traceback, existing output left intact)."""

from __future__ import annotations

import csv
import io
import json
import os
import resource
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.model.kinematics import forward_kinematics
from app.model.robot import DEFAULT_ROBOT_DIR, JOINTS, LEGS, default_robot
from app.planning.gait import GaitParams

ROOT = Path(__file__).resolve().parents[3]


SCRIPT = shutil.which("trotter", path=str(Path(sys.executable).parent))

# Every subprocess run of the tests, started together: each pays a few seconds of imports.
# The installed console script; `python -m app` stands in should it be missing.
SCRIPT_COMMAND = [SCRIPT] if SCRIPT else [sys.executable, "-m", "app"]
SUBPROCESS_RUNS: dict[str, list[str]] = {
    "json": [sys.executable, "-m", "app", "plan"],
    "script csv output": [*SCRIPT_COMMAND, "plan", "--format", "csv", "--keyframes", "8"],
    "script negative period": [*SCRIPT_COMMAND, "plan", "--period", "-1"],
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, subprocess.CompletedProcess]:
    """Run every command of SUBPROCESS_RUNS at once, as a user would from a shell."""
    folder = tmp_path_factory.mktemp("runs")
    started = {}
    for name, command in SUBPROCESS_RUNS.items():
        if name == "script csv output":
            command = [*command, "--output", str(folder / "plan.csv")]
        started[name] = (
            command,
            subprocess.Popen(
                command,
                cwd=ROOT,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                env={**os.environ, "PYTHONWARNINGS": "error::RuntimeWarning"},
            ),
        )
    done = {}
    for name, (command, process) in started.items():
        out, err = process.communicate(timeout=300)
        done[name] = subprocess.CompletedProcess(command, process.returncode, out, err)
    done["output folder"] = folder
    return done


def run_main(capsys, *args: str) -> tuple[int, str, str]:
    """``app.cli.main([...])`` in this process; argparse errors exit through SystemExit."""
    try:
        code = main(list(args))
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_user_error(code, err: str, *needles: str) -> None:
    assert code == 2
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert err.endswith("\n")
    assert lines[0].startswith("trotter")
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


# --- JSON ---------------------------------------------------------------------------------------


def check_plan_json(data: dict, params: GaitParams) -> None:
    assert data["params"] == {**data["params"], **params.model_dump(mode="json")}
    for key in ("stride_m", "swing_height_m", "period_s", "duty", "body_height_m", "keyframes"):
        assert data["params"][key] == getattr(params, key)

    robot = default_robot()
    for key in ("b_m", "w_m", "h_m", "l1_m", "l2_m", "l3_m"):
        assert data["robot"][key] == getattr(robot, key)
    limits = data["robot"]["joint_limits"]
    assert set(limits) == {f"{leg}_{joint}" for leg in LEGS for joint in JOINTS}
    for i, leg in enumerate(LEGS):
        for j, joint in enumerate(JOINTS):
            assert limits[f"{leg}_{joint}"]["lower_rad"] == robot.joint_lower_rad[i, j]
            assert limits[f"{leg}_{joint}"]["upper_rad"] == robot.joint_upper_rad[i, j]

    assert data["legs"] == ["LF", "RF", "RH", "LH"]
    assert data["body_speed_mps"] == pytest.approx(params.stride_m / params.period_s, rel=1e-15)
    assert data["keyframe_interval_s"] == pytest.approx(params.period_s / params.keyframes)
    assert data["feasible"] is True
    assert data["problems"] == []

    frames = data["frames"]
    assert len(frames) == params.keyframes
    for k, frame in enumerate(frames):
        assert set(frame) >= {"t_s", "body_m", "feet_body_m", "joints_rad", "contact"}
        assert frame["t_s"] == pytest.approx(k * params.period_s / params.keyframes, abs=1e-12)
        assert len(frame["body_m"]) == 3
        assert frame["body_m"][0] == pytest.approx(frame["t_s"] * data["body_speed_mps"])
        assert frame["body_m"][2] == params.body_height_m
        for key in ("feet_body_m", "joints_rad", "contact"):
            assert list(frame[key]) == list(LEGS), key
        for leg in LEGS:
            assert len(frame["feet_body_m"][leg]) == 3
            assert len(frame["joints_rad"][leg]) == 3
            assert isinstance(frame["contact"][leg], bool)
    # The angles put the feet where the frames say they are (JSON keeps every float digit).
    angles = np.array([[f["joints_rad"][leg] for leg in LEGS] for f in frames])
    feet = np.array([[f["feet_body_m"][leg] for leg in LEGS] for f in frames])
    np.testing.assert_allclose(forward_kinematics(angles, default_robot()), feet, atol=1e-9)
    # A trot: the diagonal pairs share contact, and someone is always on the ground.
    contact = np.array([[f["contact"][leg] for leg in LEGS] for f in frames])
    np.testing.assert_array_equal(contact[:, 0], contact[:, 2])
    np.testing.assert_array_equal(contact[:, 1], contact[:, 3])
    assert contact.any(axis=1).all()


def test_plan_json_from_a_subprocess(runs):
    result = runs["json"]
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    check_plan_json(json.loads(result.stdout), GaitParams())


def test_the_trotter_console_script_runs(runs):
    result = runs["script csv output"]
    assert result.returncode == 0, result.stderr
    assert result.stdout == "" and result.stderr.startswith("wrote ")
    lines = (runs["output folder"] / "plan.csv").read_text().splitlines()
    assert len(lines) == 9  # a header and one row per keyframe
    assert all(len(line.split(",")) == len(lines[0].split(",")) for line in lines)
    bad = runs["script negative period"]
    assert_one_line_user_error(bad.returncode, bad.stderr, "--period")
    assert bad.stdout == ""


def test_plan_json_in_process_with_flags(capsys):
    code, out, err = run_main(
        capsys,
        "plan",
        "--stride", "0.08",
        "--swing-height", "0.025",
        "--period", "1.2",
        "--duty", "0.6",
        "--body-height", "0.13",
        "--keyframes", "30",
    )  # fmt: skip
    assert code == 0, err
    assert err == ""
    params = GaitParams(
        stride_m=0.08,
        swing_height_m=0.025,
        period_s=1.2,
        duty=0.6,
        body_height_m=0.13,
        keyframes=30,
    )
    check_plan_json(json.loads(out), params)


def test_defaults_are_the_papers_experiment(capsys):
    code, out, _ = run_main(capsys, "plan")
    assert code == 0
    data = json.loads(out)
    assert data["params"]["stride_m"] == 0.1
    assert data["params"]["period_s"] == 1.0
    assert data["params"]["duty"] == 0.5
    assert data["body_speed_mps"] == pytest.approx(0.1)


def test_allow_infeasible_writes_the_problems(capsys):
    code, out, err = run_main(
        capsys, "plan", "--stride", "0.4", "--period", "3", "--allow-infeasible"
    )
    assert code == 0, err
    data = json.loads(out)
    assert data["feasible"] is False and data["problems"]
    for problem in data["problems"]:
        assert set(problem) == {"frame", "leg", "joint", "kind", "message"}
        assert 0 <= problem["frame"] < data["params"]["keyframes"]
        assert problem["leg"] in LEGS
        assert problem["kind"] in ("out_of_reach", "joint_limit")
        assert problem["joint"] in (None, *(f"{problem['leg']}_{joint}" for joint in JOINTS))
        assert f"frame {problem['frame']}" in problem["message"]
    assert "out_of_reach" in {problem["kind"] for problem in data["problems"]}


# --- CSV ----------------------------------------------------------------------------------------


def test_plan_csv_has_a_row_per_frame_and_a_column_per_joint(capsys):
    code, out, err = run_main(capsys, "plan", "--format", "csv", "--keyframes", "25")
    assert code == 0, err
    rows = list(csv.DictReader(io.StringIO(out)))
    assert len(rows) == 25
    header = out.splitlines()[0].split(",")
    joints = [f"{leg}_{joint}" for leg in LEGS for joint in JOINTS]
    joint_columns = [c for c in header if c.endswith("_rad") and c != "body_yaw_rad"]
    assert [c.removesuffix("_rad") for c in joint_columns] == joints
    assert len(set(header)) == len(header)
    # The same numbers as the JSON.
    code, out, _ = run_main(capsys, "plan", "--keyframes", "25")
    frames = json.loads(out)["frames"]
    for row, frame in zip(rows, frames, strict=True):
        assert float(row["t_s"]) == pytest.approx(frame["t_s"], abs=1e-6)
        for leg in LEGS:
            for j, joint in enumerate(JOINTS):
                value = float(row[f"{leg}_{joint}_rad"])
                assert value == pytest.approx(frame["joints_rad"][leg][j], abs=1e-9)
            assert row[f"{leg}_contact"] == str(int(frame["contact"][leg]))


# --- --output -----------------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["json", "csv"])
def test_output_writes_the_file_and_keeps_stdout_clean(capsys, tmp_path, fmt):
    target = tmp_path / "out" / f"plan.{fmt}"
    code, out, err = run_main(capsys, "plan", "--format", fmt, "--output", str(target))
    assert code == 0, err
    assert out == ""
    assert err.startswith(f"wrote {target}") and len(err.splitlines()) == 1
    code, expected, _ = run_main(capsys, "plan", "--format", fmt)
    assert target.read_text() == expected
    assert [p.name for p in target.parent.iterdir()] == [target.name]  # no temporary left


BAD_RUNS = {
    "bad value": (["--period", "-1"], "--period"),
    "infeasible": (["--stride", "0.4", "--period", "3"], "out of reach"),
    "non-numeric": (["--duty", "half"], "--duty"),
}


@pytest.mark.parametrize("args, needle", BAD_RUNS.values(), ids=BAD_RUNS.keys())
def test_a_failing_run_leaves_an_existing_output_file_intact(capsys, tmp_path, args, needle):
    target = tmp_path / "plan.json"
    target.write_text("precious\n")
    code, out, err = run_main(capsys, "plan", *args, "--output", str(target))
    assert_one_line_user_error(code, err, needle)
    assert out == ""
    assert target.read_text() == "precious\n"
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]


def test_an_unwritable_output_is_a_one_line_error(capsys, tmp_path):
    folder = tmp_path / "a-folder"
    folder.mkdir()
    (folder / "keep").write_text("x")
    code, _, err = run_main(capsys, "plan", "--output", str(folder))
    assert_one_line_user_error(code, err, "--output")
    assert (folder / "keep").read_text() == "x"


# --- bad input ----------------------------------------------------------------------------------


BAD_INPUT = {
    "negative period": (["--period", "-1"], "--period"),
    "zero period": (["--period", "0"], "--period"),
    "duty zero": (["--duty", "0"], "--duty"),
    "duty one": (["--duty", "1"], "--duty"),
    "duty above one": (["--duty", "1.5"], "--duty"),
    "duty negative": (["--duty", "-0.2"], "--duty"),
    "one keyframe": (["--keyframes", "1"], "--keyframes"),
    "zero keyframes": (["--keyframes", "0"], "--keyframes"),
    "unreachable stride": (["--stride", "0.4", "--period", "3"], "infeasible gait"),
    "unreachable body height": (["--body-height", "0.3"], "out of reach"),
    "too fast": (["--period", "0.2"], "rad/s"),
    "no support": (["--duty", "0.4"], "no foot on the ground"),
    "stride too long": (["--stride", "0.6"], "--stride"),
    "negative swing height": (["--swing-height", "-0.01"], "--swing-height"),
    "nan stride": (["--stride", "nan"], "--stride"),
    "infinite period": (["--period", "inf"], "--period"),
    "non-numeric stride": (["--stride", "abc"], "--stride"),
    "non-numeric period": (["--period", "1s"], "--period"),
    "fractional keyframes": (["--keyframes", "2.5"], "--keyframes"),
    "unknown format": (["--format", "xml"], "--format"),
    "unknown flag": (["--speed", "3"], "--speed"),
    "missing value": (["--stride"], "--stride"),
    "sway above one": (["--sway", "1.5"], "--sway"),
    "negative sway": (["--sway", "-0.1"], "--sway"),
    "nan sway": (["--sway", "nan"], "--sway"),
    "sway zmp above one": (["--sway-zmp", "2"], "--sway-zmp"),
    "knee sign of 2": (["--knee-sign", "2"], "--knee-sign"),
    "three knee signs": (["--knee-sign", "1,1,-1"], "--knee-sign"),
    "non-numeric knee sign": (["--knee-sign", "back"], "--knee-sign"),
}


@pytest.mark.parametrize("args, needle", BAD_INPUT.values(), ids=BAD_INPUT.keys())
def test_bad_input_is_one_line_and_exit_code_2(capsys, args, needle):
    code, out, err = run_main(capsys, "plan", *args)
    assert_one_line_user_error(code, err, needle)
    assert out == ""


def test_a_broken_robot_folder_is_a_one_line_error(capsys, tmp_path):
    folder = tmp_path / "robot"
    folder.mkdir()
    shutil.copy(DEFAULT_ROBOT_DIR / "robot.json", folder / "robot.json")
    urdf = (DEFAULT_ROBOT_DIR / "little_quadruped.urdf").read_text()
    (folder / "little_quadruped.urdf").write_text(
        urdf.replace(
            '<joint name="RH_knee" type="revolute">', '<joint name="RH_knee" type="continuous">'
        )
    )
    code, _, err = run_main(capsys, "plan", "--robot", str(folder))
    assert_one_line_user_error(code, err, "RH_knee")
    code, _, err = run_main(capsys, "plan", "--robot", str(tmp_path / "missing"))
    assert_one_line_user_error(code, err, "robot.json")
    (folder / "robot.json").write_text("[1, 2]")
    code, _, err = run_main(capsys, "plan", "--robot", str(folder))
    assert_one_line_user_error(code, err, "robot.json")


def test_plan_help_lists_the_gait_flags(capsys):
    code, out, _ = run_main(capsys, "plan", "--help")
    assert code == 0
    for flag in (
        "--stride",
        "--swing-height",
        "--period",
        "--duty",
        "--body-height",
        "--keyframes",
        "--knee-sign",
        "--sway",
        "--sway-zmp",
    ):
        assert flag in out
    for flag in ("--format", "--output"):
        assert flag in out


# --- a write that fails half-way ----------------------------------------------------------------

WRITE_LIMIT_BYTES = 4096  # every output below is larger: the write itself fails part-way
FAILING_WRITES = {
    "plan --output": (["plan", "--output"], "--output"),
    "plan csv --output": (["plan", "--format", "csv", "--output"], "--output"),
    "export --output": (["export", "--keyframes", "200", "--output"], "--output"),
    "simulate --record": (["simulate", "--cycles", "1", "--quiet", "--record"], "--record"),
}


def _limit_file_size() -> None:
    # Python ignores SIGXFSZ, so a write past the limit fails with EFBIG ("File too large").
    resource.setrlimit(resource.RLIMIT_FSIZE, (WRITE_LIMIT_BYTES, WRITE_LIMIT_BYTES))


@pytest.mark.parametrize(("args", "flag"), FAILING_WRITES.values(), ids=FAILING_WRITES)
def test_a_write_that_fails_leaves_the_old_file_and_no_temporary(tmp_path, args, flag):
    """Under a file size limit the write of the new content really fails, after it began: the
    old file must be untouched (it is replaced only by a rename) and the temporary removed."""
    target = tmp_path / ("run.csv" if flag == "--record" else "out.txt")
    target.write_text("precious\n")
    done = subprocess.run(
        [sys.executable, "-m", "app", *args, str(target)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=_limit_file_size,
        env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"},
    )
    assert_one_line_user_error(done.returncode, done.stderr, f"{flag} {target}", "File too large")
    assert target.read_text() == "precious\n"
    assert [p.name for p in tmp_path.iterdir()] == [target.name]  # no temporary left


# --- a malformed robot file ---------------------------------------------------------------------


def test_a_malformed_urdf_is_one_line_naming_the_xml_error(tmp_path):
    folder = tmp_path / "robot"
    folder.mkdir()
    shutil.copy(DEFAULT_ROBOT_DIR / "robot.json", folder / "robot.json")
    urdf = (DEFAULT_ROBOT_DIR / "little_quadruped.urdf").read_text()
    (folder / "little_quadruped.urdf").write_text(urdf[: len(urdf) // 2])  # cut off mid-file
    done = subprocess.run(
        [sys.executable, "-m", "app", "plan", "--robot", str(folder)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert_one_line_user_error(
        done.returncode, done.stderr, "little_quadruped.urdf: cannot read the URDF ("
    )
    assert "parsing approach" not in done.stderr
    assert "line" in done.stderr  # the XML parser's own account of where it broke
    assert done.stdout == ""


def test_sway_and_knee_flags_reach_the_plan(capsys):
    code, out, err = run_main(capsys, "plan", "--sway", "1", "--sway-zmp", "0", "--knee-sign", "-1")
    assert code == 0, err
    data = json.loads(out)
    assert data["params"]["sway"] == 1.0 and data["params"]["sway_zmp"] == 0.0
    assert data["params"]["knee_sign"] == [-1, -1, -1, -1]
    lateral = [frame["body_m"][1] for frame in data["frames"]]
    assert max(map(abs, lateral)) > 0.01  # the body sways: it left the paper's straight line
    code, out, _ = run_main(capsys, "plan", "--knee-sign", "1,1,-1,-1")
    assert code == 0
    assert json.loads(out)["params"]["knee_sign"] == [1, 1, -1, -1]
