"""``trotter simulate`` end to end: the real command, its output files and its user errors."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from app.cli import main
from app.model.robot import DEFAULT_ROBOT_DIR
from app.physics import SimulationSettings, start_simulation
from app.planning.gait import GaitParams, plan

REPO = Path(__file__).resolve().parents[3]


def _trotter(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "app", *args], capture_output=True, text=True, timeout=120
    )


def test_simulate_prints_a_metrics_table_from_the_real_command():
    done = _trotter("simulate", "--cycles", "1")
    assert done.returncode == 0, done.stderr
    assert "mean forward speed" in done.stdout
    assert "peak joint torque" in done.stdout
    assert done.stderr == ""


def test_simulate_json_has_the_metrics_next_to_the_plan(capsys):
    assert main(["simulate", "--cycles", "2", "--format", "json", "--stride", "0.08"]) == 0
    data = json.loads(capsys.readouterr().out)
    metrics = data["metrics"]
    assert metrics["planned_speed_mps"] == pytest.approx(0.08)
    assert metrics["duration_s"] == pytest.approx(2.0)
    assert data["settings"]["cycles"] == 2 and data["settings"]["interpolation"] == "linear"
    assert set(metrics["peak_torque_nm"]) == {
        f"{leg}_{joint}"
        for leg in ("LF", "RF", "RH", "LH")
        for joint in ("hip", "shoulder", "knee")
    }


def test_record_csv_and_json(tmp_path, capsys):
    record = tmp_path / "run.csv"
    assert (
        main(["simulate", "--cycles", "1", "--interpolation", "step", "--record", str(record)]) == 0
    )
    assert f"wrote {record}" in capsys.readouterr().err
    rows = list(csv.DictReader(record.open()))
    assert len(rows) == 201  # 1 s at 5 ms, both ends
    assert float(rows[-1]["t_s"]) == pytest.approx(1.0)
    assert {"body_x_m", "roll_rad", "LF_knee_rad", "LF_knee_cmd_rad", "RH_contact"} <= set(rows[0])

    record = tmp_path / "run.json"
    assert main(["simulate", "--cycles", "1", "--record", str(record), "--format", "json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    saved = json.loads(record.read_text())
    assert saved["metrics"] == printed["metrics"]
    assert len(saved["series"]["t_s"]) == 201
    assert len(saved["series"]["joint_angles_rad"][0]) == 12


def test_an_infeasible_plan_is_refused_in_one_line(capsys):
    assert main(["simulate", "--period", "0.3"]) == 2
    out = capsys.readouterr()
    assert out.out == ""
    lines = out.err.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("trotter simulate: error: infeasible gait: frame")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--cycles", "0"], "--cycles: Input should be greater than or equal to 1"),
        (["--friction", "0"], "--friction: Input should be greater than 0"),
        (["--record", "run.txt"], "--record run.txt: use a .csv or .json file name"),
        (["--stride", "-1"], "--stride: Input should be greater than or equal to -0.5"),
    ],
)
def test_user_errors_are_one_line_with_exit_2(args, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", *args]) == 2
    out = capsys.readouterr()
    assert out.out == ""
    assert out.err == f"trotter simulate: error: {message}\n"
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_record_is_a_one_line_error(tmp_path, capsys):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("a file\n")
    record = blocker / "run.csv"
    assert main(["simulate", "--cycles", "1", "--record", str(record)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"trotter simulate: error: --record {record}: ")
    assert len(err.splitlines()) == 1
    assert blocker.read_text() == "a file\n"


def test_a_nan_friction_must_be_a_finite_number():
    done = _trotter("simulate", "--friction", "nan")
    assert done.returncode == 2
    assert done.stderr == "trotter simulate: error: --friction: Input should be a finite number\n"
    assert done.stdout == ""


def test_the_command_line_and_the_designers_child_process_give_identical_numbers(tmp_path):
    """The same gait and settings, once through ``trotter simulate`` and once through
    ``app.physics.job`` (the designer's fork-server child): every metric and sample equal."""
    record = tmp_path / "run.json"
    flags = ["--stride", "0.08", "--swing-height", "0.02", "--cycles", "2"]
    command = [sys.executable, "-m", "app", "simulate", *flags, "--interpolation", "step"]
    cli = subprocess.Popen(
        [*command, "--format", "json", "--record", str(record)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    settings = SimulationSettings(cycles=2, interpolation="step")
    job = start_simulation(plan(GaitParams(stride_m=0.08, swing_height_m=0.02)), settings)
    out, err = cli.communicate(timeout=300)
    assert cli.returncode == 0, err
    assert job.wait(300) and job.error is None, job.error
    # Through JSON, as the command prints it: floats keep every digit.
    child = json.loads(json.dumps(job.result.to_dict(series=True)))
    printed, saved = json.loads(out), json.loads(record.read_text())
    assert printed["metrics"] == child["metrics"] == saved["metrics"]
    assert saved["series"] == child["series"]
    for key in ("params", "settings", "servo", "robot"):
        assert saved[key] == child[key]
    assert len(child["series"]["t_s"]) == 401


def _unstable_robot(folder: Path) -> Path:
    """The built-in robot with a servo so stiff and undamped that MuJoCo's integration blows up
    at the default time step."""
    shutil.copytree(DEFAULT_ROBOT_DIR, folder)
    settings = json.loads((folder / "robot.json").read_text())
    settings["servo"].update(
        stall_torque_nm=1e5,
        full_torque_error_deg=1e-6,
        armature_kg_m2=0.0,
        damping_nm_s_per_rad=0.0,
    )
    (folder / "robot.json").write_text(json.dumps(settings))
    return folder


def test_mujoco_warnings_leave_no_file_in_the_working_folder(tmp_path):
    """MuJoCo's own handler appends to MUJOCO_LOG.TXT in the current folder on a warning. An
    unstable run warns, and the command still says it in one line and writes nothing here."""
    robot = _unstable_robot(tmp_path / "robot")
    work = tmp_path / "work"
    work.mkdir()
    done = subprocess.run(
        [sys.executable, "-m", "app", "simulate", "--cycles", "1", "--robot", str(robot)],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert done.returncode == 2
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("trotter simulate: error: the simulation became unstable near t = ")
    assert done.stdout == ""
    assert list(work.iterdir()) == []
