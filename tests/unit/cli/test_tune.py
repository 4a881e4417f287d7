"""``trotter tune`` end to end: a real short physics tune writing a preset that ``trotter plan
--preset`` reads, resuming, Ctrl-C keeping every finished trial, and one-line user errors."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from app.cli import main
from app.planning.gait import GaitParams
from app.planning.presets import PRESET_FORMAT, load_preset_file, save_preset

TINY = ("--worlds", "1", "--cycles", "1")


def _trotter(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "app", *args], capture_output=True, text=True, timeout=timeout
    )


def _study_trials(db: Path) -> list[optuna.trial.FrozenTrial]:
    storage = f"sqlite:///{db}"
    names = optuna.study.get_all_study_names(storage)
    return [t for name in names for t in optuna.load_study(study_name=name, storage=storage).trials]


def _complete_trials(db: Path) -> int:
    """Read the study file without Optuna, so the test never races the tuner creating it."""
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as connection:
            query = "SELECT count(*) FROM trials WHERE state = 'COMPLETE'"
            return connection.execute(query).fetchone()[0]
    except sqlite3.Error:  # not there yet, or its tables not yet made
        return 0


def test_a_short_physics_tune_writes_a_preset_that_plan_reads(tmp_path, _isolated_data_dir):
    best = tmp_path / "best.json"
    done = _trotter("tune", "--trials", "2", "--workers", "2", *TINY, "--output", str(best))
    assert done.returncode == 0, done.stderr
    assert "trotter tune: study 'little_quadruped-0.1mps-" in done.stdout
    assert "2 trials" in done.stdout and "the study has 2" in done.stdout
    assert f"as a preset: {best}" in done.stderr
    document = json.loads(best.read_text())
    assert document["format"] == PRESET_FORMAT
    assert set(document["figures"]["worst_world"]) >= {"speed_ratio", "roll_rms_deg"}
    assert document["source"]["tool"] == "trotter tune" and document["figures"]["worlds"] == 1
    tuned = load_preset_file(best)
    gain = document["source"]["values"]["speed_gain"]  # free by default
    assert tuned.stride_m == pytest.approx(gain * 0.1 * tuned.period_s)

    planned = _trotter("plan", "--preset", str(best))
    assert planned.returncode == 0, planned.stderr
    assert GaitParams.model_validate(json.loads(planned.stdout)["params"]) == tuned
    overridden = _trotter("plan", "--preset", str(best), "--keyframes", "30")
    params = json.loads(overridden.stdout)["params"]
    assert params["keyframes"] == 30 and params["swing_height_m"] == tuned.swing_height_m

    # The same command again continues the same study in the data folder's SQLite file.
    again = _trotter("tune", "--trials", "1", "--workers", "1", *TINY, "--output", str(best))
    assert again.returncode == 0, again.stderr
    assert "the study has 3" in again.stdout
    trials = _study_trials(_isolated_data_dir / "tuning.db")
    assert [t.number for t in trials if t.state.is_finished()] == [0, 1, 2]


def test_without_output_the_best_gait_is_saved_as_a_named_preset(_isolated_data_dir):
    done = _trotter("tune", "--trials", "1", "--workers", "1", *TINY, "--study", "my tune")
    assert done.returncode == 0, done.stderr
    saved = _isolated_data_dir / "presets" / "my tune.json"
    assert saved.is_file() and f"as a preset: {saved}" in done.stderr
    assert _trotter("plan", "--preset", "my tune").returncode == 0  # by name, too


def test_ctrl_c_stops_cleanly_and_keeps_every_finished_trial(tmp_path, _isolated_data_dir):
    best = tmp_path / "best.json"
    process = subprocess.Popen(
        [sys.executable, "-m", "app", "tune", "--trials", "200", "--workers", "2", *TINY,
         "--output", str(best)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    db = _isolated_data_dir / "tuning.db"
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline:
            time.sleep(0.5)
            if _complete_trials(db) >= 1:
                break
        os.killpg(process.pid, signal.SIGINT)  # the terminal's Ctrl-C: the whole group
        out, err = process.communicate(timeout=240)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 130, out + err
    assert "every finished trial is kept" in err and "Traceback" not in err
    trials = _study_trials(db)
    assert TrialState.RUNNING not in {t.state for t in trials}, out + err
    assert len([t for t in trials if t.state == TrialState.COMPLETE]) >= 1
    assert best.is_file() and "best: trial" in out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--free", "stride"), "stride: the stride is not free"),
        (("--free", "wings"), "wings: not a tunable gait parameter"),
        (("--free", " , "), "--free: give at least one parameter name"),
        (("--bounds", "swing_height=0.01"), "--bounds swing_height=0.01: bounds are name=low:high"),
        (("--bounds", "duty=a:b"), "low and high must be numbers"),
        (("--bounds", "duty=0.55:0.6"), "duty: the start value 0.5 is outside the bounds"),
        (
            ("--bounds", "keyframes=10:20"),
            "keyframes: bounds given for a parameter that is not free",
        ),
        (("--trials", "0"), "--trials 0: at least 1"),
        (("--workers", "0"), "--workers 0: at least 1"),
        (("--timeout", "-1"), "--timeout -1: must be above 0"),
        (("--quantile", "0.2"), "--quantile 0.2: must be 0.5-1"),
        (("--target-speed", "-0.1"), "target speed -0.1 m/s"),
        (("--output", "best.txt"), "--output best.txt: use a .json file name"),
        (("--storage", "nosuchdb://x"), "storage nosuchdb://x:"),
        (("--preset", "/no/such/preset.json"), "preset file /no/such/preset.json does not exist"),
        (("--duty", "1.5"), "--duty: Input should be less than 1"),
    ],
)
def test_bad_flags_get_one_line_and_exit_code_2(args, message, capsys):
    code = main(["tune", *TINY, *args])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and err.count("\n") == 1, err


def test_bounds_on_a_start_inside_them_are_taken(capsys):
    assert main(["tune", "--trials", "1", "--workers", "1", *TINY, "--free", "swing_height",
                 "--bounds", "swing_height=0.01:0.035", "--quiet"]) == 0  # fmt: skip
    assert "swing_height" in capsys.readouterr().out


def test_joining_a_study_with_another_setup_is_refused(capsys):
    assert main(["tune", "--trials", "1", "--workers", "1", *TINY, "--study", "shared"]) == 0
    capsys.readouterr()
    assert (
        main(["tune", "--trials", "1", *TINY, "--study", "shared", "--target-speed", "0.05"]) == 2
    )
    err = capsys.readouterr().err
    assert "study 'shared' already exists with another target speed" in err
    assert err.count("\n") == 1
    # Without the differing flag the same command joins it.
    assert main(["tune", "--trials", "1", "--workers", "1", *TINY, "--study", "shared"]) == 0
    assert "the study has 2" in capsys.readouterr().out


def test_a_saved_preset_starts_every_gait_command(capsys):
    save_preset("low", GaitParams(swing_height_m=0.012, duty=0.55))
    assert main(["plan", "--preset", "low", "--period", "0.8"]) == 0
    params = json.loads(capsys.readouterr().out)["params"]
    assert params["swing_height_m"] == 0.012 and params["duty"] == 0.55
    assert params["period_s"] == 0.8
    assert main(["plan", "--preset", "nope"]) == 2
    assert "preset 'nope' does not exist" in capsys.readouterr().err
