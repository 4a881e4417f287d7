"""The tuner on cheap synthetic objectives: it finds a known optimum; a killed worker, a NaN or
a broken objective costs one trial; resuming continues the study; the same seed and storage
give the same study; stopping keeps every finished trial."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from app.model.robot import default_robot
from app.planning.gait import GaitParams
from app.tuning.spec import make_spec
from app.tuning.study import make_storage
from app.tuning.tuner import TuningManager, TuningRun
from tests.support import tuning_objectives
from tests.support.tuning_objectives import (
    OPTIMUM,
    bowl,
    bowl_in_worlds,
    bowl_with_accidents,
    slow_bowl,
)

ROBOT = default_robot()
FREE = ("swing_height", "duty")


def _spec(**options):
    return make_spec(ROBOT, GaitParams(), free=FREE, worlds=1, cycles=1, **options)


def _storage(tmp_path: Path, name: str = "study.db") -> str:
    return f"sqlite:///{tmp_path / name}"


def _trials(url: str, study: str) -> list[optuna.trial.FrozenTrial]:
    return optuna.load_study(study_name=study, storage=url).get_trials()


def test_the_tuner_finds_the_optimum_of_a_synthetic_objective(tmp_path):
    run = TuningRun(_spec(), ROBOT, storage=_storage(tmp_path), trials=60, workers=2, evaluate=bowl)
    status = run.run()
    assert status.finished == 60 and status.complete == 60 and status.error is None
    best = run.best()
    assert best is not None and best.params is not None
    assert abs(best.values["swing_height_m"] - OPTIMUM["swing_height_m"]) < 0.004
    assert abs(best.values["duty"] - OPTIMUM["duty"]) < 0.03
    # The tuned gait keeps the start's other values, and its stride is target speed × period.
    assert best.params.body_height_m == GaitParams().body_height_m
    assert best.params.stride_m == pytest.approx(0.1 * best.params.period_s)
    # The first trial is the start gait, and TPE beats the random start-up trials.
    history = run.history()
    assert history[0].is_start and history[0].values == {"swing_height_m": 0.03, "duty": 0.5}
    first_ten = min(r.score for r in history[:10])
    assert best.score < first_ten / 4


def test_a_killed_worker_a_nan_and_a_broken_objective_cost_one_trial_each(tmp_path):
    url = _storage(tmp_path)
    run = TuningRun(_spec(), ROBOT, storage=url, trials=10, workers=2, evaluate=bowl_with_accidents)
    status = run.run()
    assert status.finished == 10 and status.error is None
    records = {r.number: r for r in run.history()}
    assert len(records) == 10
    assert records[2].state == "failed" and "exit code -9" in records[2].failure
    assert records[3].state == "failed" and "nan" in records[3].failure
    assert records[4].state == "failed" and "the objective broke" in records[4].failure
    assert records[5].state == "fell" and records[6].state == "infeasible"
    others = [r for n, r in records.items() if n not in (2, 3, 4, 5, 6)]
    assert all(r.state == "complete" and r.score is not None for r in others)
    assert (status.complete, status.fell, status.infeasible, status.failed) == (5, 1, 1, 3)
    states = {t.number: t.state for t in _trials(url, run.study_name)}
    assert states[5] == states[6] == TrialState.PRUNED
    assert {states[n] for n in (2, 3, 4)} == {TrialState.FAIL}


def test_a_worker_killed_from_outside_costs_its_trial_only(tmp_path):
    run = TuningRun(_spec(), ROBOT, storage=_storage(tmp_path), trials=4, workers=2,
                    evaluate=slow_bowl).start()  # fmt: skip
    deadline = time.monotonic() + 60
    while not run.worker_pids() and time.monotonic() < deadline:
        time.sleep(0.02)
    number, pid = next(iter(run.worker_pids().items()))
    os.kill(pid, signal.SIGKILL)
    assert run.wait(120)
    records = {r.number: r for r in run.history()}
    assert records[number].state == "failed"
    assert [r.state for n, r in sorted(records.items()) if n != number] == ["complete"] * 3


def test_resuming_from_storage_continues_the_same_study(tmp_path):
    url = _storage(tmp_path)
    first = TuningRun(_spec(), ROBOT, storage=url, trials=6, workers=1, evaluate=bowl)
    first.run()
    second = TuningRun(_spec(), ROBOT, storage=url, trials=6, workers=1, evaluate=bowl)
    assert first.created and not second.created
    assert second.study_name == first.study_name
    assert second.status().study_trials == 6 and second.best() == first.best()
    second.run()
    trials = _trials(url, first.study_name)
    assert [t.number for t in trials] == list(range(12))
    assert sum(bool(t.user_attrs.get("start")) for t in trials) == 1  # the start once only
    assert len({tuple(sorted(t.params.items())) for t in trials}) == 12  # no draw repeated


def test_the_same_seed_and_storage_give_the_same_study(tmp_path):
    def study(name: str, seed: int) -> list[tuple]:
        url = _storage(tmp_path, name)
        run = TuningRun(_spec(world_seed=seed), ROBOT, storage=url, trials=14, workers=1,
                        seed=seed, evaluate=bowl)  # fmt: skip
        run.run()
        return [(t.number, t.state, t.params, t.value) for t in _trials(url, run.study_name)]

    once, again, other = study("a.db", 3), study("b.db", 3), study("c.db", 4)
    assert len(once) == 14 and once == again  # past the 10 random start-up trials: TPE too
    assert other != once


def test_the_same_seed_and_storage_give_the_same_study_with_knees_worlds_and_pruning(tmp_path):
    def study(name: str, seed: int) -> tuple[list[tuple], list]:
        url = _storage(tmp_path, name)
        spec = make_spec(ROBOT, GaitParams(), free=(*FREE, "knee_sign"), worlds=4, cycles=1,
                         world_seed=seed)  # fmt: skip
        run = TuningRun(spec, ROBOT, storage=url, trials=24, workers=1, seed=seed,
                        evaluate=bowl_in_worlds)  # fmt: skip
        run.run()
        trials = _trials(url, run.study_name)
        rows = [(t.number, t.state, t.params, t.value, t.user_attrs["result"].get("worlds_run"))
                for t in trials]  # fmt: skip
        return rows, trials

    (once, trials), (again, _) = study("a.db", 5), study("b.db", 5)
    other, _ = study("c.db", 6)
    assert len(once) == 24 and once == again and other != once
    # The start, then the suggested balance settings (flipped knees, β 0.55, 10 and 15 mm).
    assert trials[0].params == {"swing_height_m": 0.03, "duty": 0.5, "knee_sign": "as_built"}
    assert trials[1].params == {"swing_height_m": 0.01, "duty": 0.55, "knee_sign": "flipped"}
    assert trials[2].params == {"swing_height_m": 0.015, "duty": 0.55, "knee_sign": "flipped"}
    # The hardest world (the last) is run first once it has been the worst, and candidates
    # worse than the best are cut short there.
    assert all(row[4][0] == 3 for row in once[2:])
    pruned = [row for row in once if row[1] == TrialState.PRUNED]
    assert pruned and all(len(row[4]) < 4 for row in pruned)


def test_stop_kills_running_trials_and_keeps_the_finished_ones(tmp_path):
    url = _storage(tmp_path)
    run = TuningRun(_spec(), ROBOT, storage=url, trials=50, workers=2, evaluate=slow_bowl)
    run.start()
    deadline = time.monotonic() + 60
    # Stop once two trials are finished and another has begun (its 1.5 s not half gone), so
    # there is a running trial to stop whatever the timing of the two workers.
    while time.monotonic() < deadline:
        status = run.status()
        if status.finished >= 2 and any(p < 0.5 for p in status.active.values()):
            break
        time.sleep(0.05)
    run.stop()
    assert run.wait(30)
    status = run.status()
    assert not status.running and status.complete >= 2
    trials = _trials(url, run.study_name)
    assert TrialState.RUNNING not in {t.state for t in trials}
    stopped = [t for t in trials if t.state == TrialState.FAIL]
    assert stopped and all(
        t.user_attrs["result"]["failure"] == "stopped before it finished" for t in stopped
    )
    assert len([t for t in trials if t.state == TrialState.COMPLETE]) == status.complete


def test_a_ctrl_c_inside_wait_still_waits_for_every_worker(tmp_path):
    """A KeyboardInterrupt that lands in ``Thread.join`` makes Python 3.11 think the thread has
    ended (bpo-45274's handler releases the lock the running thread holds): the tuner must not
    trust it, or the process exits with a trial left RUNNING (seen from ``trotter tune``)."""
    import threading

    url = _storage(tmp_path)
    run = TuningRun(_spec(), ROBOT, storage=url, trials=50, workers=1, evaluate=slow_bowl)
    run.start()
    deadline = time.monotonic() + 60
    while not run.status().active and time.monotonic() < deadline:
        time.sleep(0.05)
    ctrl_c = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    ctrl_c.start()
    with pytest.raises(KeyboardInterrupt):
        while not run.wait(5):  # 50 trials of 1.5 s: only the Ctrl-C ends this loop
            pass
    ctrl_c.join()
    assert run.running and not run.wait(0.1)  # its trial is still being evaluated
    run.stop()
    assert run.wait(30) and not run.status().running
    states = [t.state for t in _trials(url, run.study_name)]
    assert TrialState.RUNNING not in states and TrialState.FAIL in states


def test_a_study_joined_with_another_setup_is_refused(tmp_path):
    from app.tuning.space import TuningError

    url = _storage(tmp_path)
    first = TuningRun(_spec(), ROBOT, storage=url, study_name="shared", trials=1, evaluate=bowl)
    with pytest.raises(TuningError, match="another target speed"):
        TuningRun(_spec(target_speed_mps=0.05), ROBOT, storage=url, study_name="shared")
    joined = TuningRun(None, ROBOT, storage=url, study_name="shared", evaluate=bowl)
    assert joined.spec == first.spec
    # Only the fields the caller names are compared: another speed joins with check=().
    also = TuningRun(_spec(target_speed_mps=0.05), ROBOT, storage=url, study_name="shared",
                     check=())  # fmt: skip
    assert also.spec.target_speed_mps == first.spec.target_speed_mps


def test_a_trial_dead_with_its_process_is_failed_by_the_next_run(tmp_path, monkeypatch):
    import app.tuning.study as study_module

    url = _storage(tmp_path)
    run = TuningRun(_spec(), ROBOT, storage=url, trials=1, evaluate=bowl)
    orphan = run.study.ask()  # a trial its process never finished
    storage = make_storage(url)
    storage.record_heartbeat(orphan._trial_id)  # ... as the tuner's trials do when they start
    assert storage.get_trial(orphan._trial_id).state == TrialState.RUNNING
    monkeypatch.setattr(study_module, "HEARTBEAT_GRACE_S", 1)
    time.sleep(2.5)  # SQLite keeps whole seconds
    TuningRun(_spec(), ROBOT, storage=url, trials=1, evaluate=bowl).run()
    assert storage.get_trial(orphan._trial_id).state == TrialState.FAIL


def test_the_manager_runs_one_tuning_at_a_time(tmp_path):
    from app.tuning.tuner import TuningBusyError

    manager = TuningManager(ROBOT)
    run = manager.start(_spec(), storage=_storage(tmp_path), trials=20, workers=1,
                        evaluate=slow_bowl)  # fmt: skip
    with pytest.raises(TuningBusyError):
        manager.start(_spec(), storage=_storage(tmp_path), trials=1, evaluate=bowl)
    status = manager.stop()
    assert status is not None and not status.running and manager.current is run


def test_objectives_module_is_importable_by_name():
    assert tuning_objectives.bowl.__module__ == "tests.support.tuning_objectives"
