"""A tuning in the background: Optuna asks, worker processes evaluate, the study records.

``TuningRun`` drives one process's share of a study: ``workers`` threads, each asking the study
for a trial, evaluating it in a child process (``app.tuning.workers``) and telling the study the
outcome (states: see ``app.tuning.study``). The threads only wait on pipes and talk to the
storage, under one lock; the simulations never run in this process, so a tuning never holds the
GIL of the designer or the API server for longer than an ask or a tell.

It stops on its budget (``trials`` started by this run, or ``timeout_s`` after which no trial
starts), on ``stop()``, or when the storage fails. ``stop()`` kills the running evaluations and
records them as failed ("stopped"); every finished trial stays in the storage, and a later run
on the same study continues it. ``status()``, ``history()``, ``best()`` and ``pareto()`` are
what a progress display reads; ``TuningManager`` holds the one tuning of a session.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import math
import os
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import optuna
from optuna.trial import Trial, TrialState

from app.model.geometry import Robot
from app.planning.gait import GaitParams
from app.tuning.evaluate import Candidate, EvaluateFn, Evaluation, candidate_params, evaluate_gait
from app.tuning.score import world_score
from app.tuning.space import TuningError
from app.tuning.spec import TuningSpec, robot_digest
from app.tuning.study import (
    HEARTBEAT_INTERVAL_S,
    TrialRecord,
    best_record,
    distributions,
    history,
    make_storage,
    open_study,
    pareto_front,
    shown_url,
    trial_record,
)
from app.tuning.workers import EvaluationCancelledError, WorkerError, WorkerProcess

# The value a fall reports before it is pruned; TPE ranks falls by how far they got (the step).
FALL_REPORT_VALUE = 1e6
# The step a candidate cut short reports from (plus its worlds run): above every fall's.
PRUNED_STEP = 100_000
DEFAULT_TRIAL_TIMEOUT_S = 600.0


def default_workers() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class TuningStatus:
    """A snapshot of a run (counts are this run's; ``best`` is the study's)."""

    study_name: str
    storage: str
    running: bool
    stopping: bool
    workers: int
    trials_budget: int | None
    timeout_s: float | None
    started: int
    finished: int
    complete: int
    fell: int
    infeasible: int
    failed: int
    elapsed_s: float
    study_trials: int  # finished trials in the study, from every run and process
    best: TrialRecord | None
    pruned: int = 0  # cut short: worse than the best after their first worlds
    active: dict[int, float] = field(default_factory=dict)  # trial number -> progress 0..1
    error: str | None = None  # what ended the run early, if anything
    driver_s: float = 0.0  # time this process spent in Optuna's ask and tell (holding the GIL)

    @property
    def fraction(self) -> float | None:
        """How much of the budget is used, 0..1, or None for a run without one."""
        parts = []
        if self.trials_budget:
            parts.append(self.finished / self.trials_budget)
        if self.timeout_s:
            parts.append(self.elapsed_s / self.timeout_s)
        return min(1.0, max(parts)) if parts else None

    def to_dict(self) -> dict[str, Any]:
        return {
            "study": self.study_name,
            "storage": self.storage,
            "running": self.running,
            "stopping": self.stopping,
            "workers": self.workers,
            "trials_budget": self.trials_budget,
            "timeout_s": self.timeout_s,
            "started": self.started,
            "finished": self.finished,
            "complete": self.complete,
            "fell": self.fell,
            "infeasible": self.infeasible,
            "failed": self.failed,
            "pruned": self.pruned,
            "elapsed_s": self.elapsed_s,
            "fraction": self.fraction,
            "study_trials": self.study_trials,
            "best": None if self.best is None else self.best.to_dict(),
            "active": {str(k): v for k, v in self.active.items()},
            "error": self.error,
            "driver_s": self.driver_s,
        }


class TuningRun:
    """One process's tuning of a study; see the module docstring.

    ``spec`` None joins an existing study (``study_name`` required) with its own spec; with a
    spec, an existing study must match it in the fields named in ``check`` (all by default).
    ``seed`` seeds the sampler (plus the number of trials the study already has, so a resumed
    run does not repeat its draws); None: not seeded. ``evaluate`` is the objective (module
    level, picklable). ``prune``: cut a candidate short once its first worlds score worse than
    the best so far (scored by the worst world only; see ``app.tuning.evaluate``). Raises
    ``TuningError`` for a setup that cannot run.
    """

    def __init__(
        self,
        spec: TuningSpec | None,
        robot: Robot,
        *,
        storage: str | None = None,
        study_name: str | None = None,
        check: tuple[str, ...] | None = None,
        workers: int | None = None,
        trials: int | None = None,
        timeout_s: float | None = None,
        seed: int | None = 0,
        evaluate: EvaluateFn = evaluate_gait,
        trial_timeout_s: float | None = DEFAULT_TRIAL_TIMEOUT_S,
        on_trial: Callable[[TrialRecord], None] | None = None,
        prune: bool = True,
    ) -> None:
        if workers is not None and workers < 1:
            raise TuningError(f"workers {workers}: at least 1")
        if trials is not None and trials < 1:
            raise TuningError(f"trials {trials}: at least 1")
        if timeout_s is not None and not (timeout_s > 0 and math.isfinite(timeout_s)):
            raise TuningError(f"timeout {timeout_s:g} s: must be above 0")
        optuna.logging.set_verbosity(logging.WARNING)
        self.robot = robot
        self.workers = workers or default_workers()
        self.trials = trials
        self.timeout_s = timeout_s
        self.trial_timeout_s = trial_timeout_s
        self.prune = prune
        self._evaluate = evaluate
        self._on_trial = on_trial
        self._storage = make_storage(storage)
        self.storage_url = shown_url(self._storage.url)
        self.study, self.spec, self.created = open_study(
            self._storage, study_name, spec, check=check
        )
        if self.spec.robot_digest != robot_digest(robot):
            raise TuningError(
                f"study {self.study.study_name!r} was made for robot {self.spec.robot!r} "
                "with another URDF or servo"
            )
        self.study_name = self.study.study_name
        existing = len(self.study.get_trials(deepcopy=False))
        self.study.sampler = optuna.samplers.TPESampler(
            seed=None if seed is None else seed + existing
        )
        self._distributions = distributions(self.spec)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        # Set by the last worker thread to end. Not Thread.join or is_alive: a Ctrl-C landing in
        # join makes Python 3.11 mark a running thread ended (bpo-45274's except branch releases
        # the lock the thread holds), and the process would exit with its trial RUNNING.
        self._ended = threading.Event()
        self._threads: list[threading.Thread] = []
        self._started_at: float | None = None
        self._ended_at: float | None = None
        self._started = 0
        self._live = 0
        self._driver_s = 0.0  # time this process spent asking and telling (Python, the GIL)
        self._counts = {"complete": 0, "fell": 0, "infeasible": 0, "pruned": 0, "failed": 0}
        self._active: dict[int, float] = {}
        # How often each world was a candidate's worst: the worlds run first (pruning sooner).
        self._worst_counts = [0] * len(self.spec.worlds)
        self._pids: dict[int, int] = {}
        self._records: list[TrialRecord] = []
        self._best = best_record(self.study)
        self._study_trials = sum(
            1 for t in self.study.get_trials(deepcopy=False) if t.state.is_finished()
        )
        self._error: str | None = None
        # Which process ran a trial, for a study shared by several machines.
        self._worker_name = f"{socket.gethostname()}:{os.getpid()}"

    # --- control --------------------------------------------------------------------------

    def start(self) -> TuningRun:
        """Start the worker threads and return at once."""
        with self._lock:
            if self._started_at is not None:
                raise TuningError("this tuning has already been started")
            optuna.storages.fail_stale_trials(self.study)
            if self.created:  # only the process that made the study: the start is trial 0
                self.study.enqueue_trial(
                    self.spec.start_values(), user_attrs={"start": True}, skip_if_exists=True
                )
                for values in self.spec.suggested:  # then the suggested starts
                    self.study.enqueue_trial(
                        values, user_attrs={"suggested": True}, skip_if_exists=True
                    )
            self._started_at = time.monotonic()
            self._live = self.workers
            # A server that exits mid-tuning records its running trials as stopped.
            atexit.register(self._stop_at_exit)
            for k in range(self.workers):
                thread = threading.Thread(target=self._work, name=f"trotter-tune-{k}", daemon=True)
                self._threads.append(thread)
            for thread in self._threads:
                thread.start()
        return self

    def stop(self) -> None:
        """Stop: no new trials, running evaluations killed and recorded as failed."""
        self._stop.set()

    def _stop_at_exit(self) -> None:
        self.stop()
        self.wait(10.0)

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until every worker thread has ended; True if they have (or none started)."""
        if self._started_at is None:
            return True
        return self._ended.wait(timeout_s)

    def run(self) -> TuningStatus:
        """Start and wait (Ctrl-C: stop, wait, then re-raise)."""
        self.start()
        try:
            while not self.wait(0.2):
                pass
        except KeyboardInterrupt:
            self.stop()
            self.wait()
            raise
        return self.status()

    @property
    def running(self) -> bool:
        return self._started_at is not None and not self._ended.is_set()

    def worker_pids(self) -> dict[int, int]:
        """Trial number -> the process evaluating it, for the trials running now."""
        with self._lock:
            return dict(self._pids)

    # --- what a display reads --------------------------------------------------------------

    def status(self) -> TuningStatus:
        with self._lock:
            now = self._ended_at if self._ended_at is not None else time.monotonic()
            elapsed = 0.0 if self._started_at is None else now - self._started_at
            return TuningStatus(
                study_name=self.study_name,
                storage=self.storage_url,
                running=self.running,
                stopping=self._stop.is_set() and self.running,
                workers=self.workers,
                trials_budget=self.trials,
                timeout_s=self.timeout_s,
                started=self._started,
                finished=sum(self._counts.values()),
                complete=self._counts["complete"],
                fell=self._counts["fell"],
                infeasible=self._counts["infeasible"],
                pruned=self._counts["pruned"],
                failed=self._counts["failed"],
                elapsed_s=elapsed,
                study_trials=self._study_trials,
                best=self._best,
                active=dict(self._active),
                error=self._error,
                driver_s=self._driver_s,
            )

    def records(self) -> list[TrialRecord]:
        """This run's finished trials, in the order they finished (no storage access)."""
        with self._lock:
            return list(self._records)

    def history(self) -> list[TrialRecord]:
        """Every trial of the study, from the storage (other runs and processes included)."""
        with self._lock:
            return history(self.study)

    def best(self) -> TrialRecord | None:
        """The study's best complete trial, from the storage."""
        with self._lock:
            self._best = best_record(self.study)
            return self._best

    def pareto(
        self, objectives: tuple[str, ...] = ("speed_error", "tilt_rms_deg")
    ) -> list[TrialRecord]:
        """The study's Pareto front on ``objectives`` (see ``app.tuning.study.pareto_front``)."""
        return pareto_front(self.history(), objectives)

    # --- the worker threads ----------------------------------------------------------------

    def _may_start(self) -> bool:
        if self._stop.is_set() or self._error is not None:
            return False
        if self.trials is not None and self._started >= self.trials:
            return False
        assert self._started_at is not None
        return self.timeout_s is None or time.monotonic() - self._started_at < self.timeout_s

    def _work(self) -> None:
        worker = WorkerProcess()
        untold: Trial | None = None  # asked of the study, its result not yet told
        try:
            while True:
                with self._lock:
                    if not self._may_start():
                        return
                    asked = time.perf_counter()
                    trial = untold = self.study.ask(self._distributions)
                    trial.set_user_attr("worker", self._worker_name)
                    # A first heartbeat at once: a trial without one is never found stale.
                    self._storage.record_heartbeat(trial._trial_id)
                    self._started += 1
                    self._active[trial.number] = 0.0
                    self._driver_s += time.perf_counter() - asked
                self._evaluate_trial(trial, worker)
                untold = None
        except Exception as exc:  # the storage failed: stop the whole run, say why
            with self._lock:
                self._error = f"{type(exc).__name__}: {exc}".splitlines()[0]
            self._stop.set()
        finally:
            if untold is not None:  # never left RUNNING in the storage by this run
                with self._lock, contextlib.suppress(Exception):
                    self.study.tell(untold, state=TrialState.FAIL)
            worker.close()
            with self._lock:
                self._live -= 1
                if self._live == 0:
                    self._ended_at = time.monotonic()
                    atexit.unregister(self._stop_at_exit)
                    self._ended.set()

    def _candidate(self, trial: Trial) -> Candidate:
        values = dict(trial.params)
        spec = self.spec
        params, reason = candidate_params(
            spec.start,
            values,
            spec.target_speed_mps,
            spec.target_lateral_speed_mps,
            spec.target_yaw_rate_rad_s,
        )
        best = self._best.score if self.prune and self._best is not None else None
        return Candidate(
            trial_number=trial.number,
            values=values,
            params=params,
            invalid_reason=reason,
            robot=self.robot,
            worlds=self.spec.worlds,
            simulation=self.spec.simulation,
            score=self.spec.score,
            target_speed_mps=self.spec.target_speed_mps,
            target_yaw_rate_rad_s=self.spec.target_yaw_rate_rad_s,
            prune_above=best,
            order=self._world_order() if self.prune else None,
        )

    def _world_order(self) -> tuple[int, ...]:
        """The worlds, those most often the worst first (ties: in the spec's order)."""
        counts = self._worst_counts
        return tuple(sorted(range(len(counts)), key=lambda k: (-counts[k], k)))

    def _count_worst(self, evaluation: Evaluation) -> None:
        if not evaluation.world_figures or len(evaluation.worlds_run) != len(
            evaluation.world_figures
        ):
            return
        scores = [world_score(f, self.spec.score) for f in evaluation.world_figures]
        self._worst_counts[evaluation.worlds_run[scores.index(max(scores))]] += 1

    def _evaluate_trial(self, trial: Trial, worker: WorkerProcess) -> None:
        number = trial.number
        with self._lock:
            candidate = self._candidate(trial)
        last_beat = time.monotonic()

        def started(pid: int) -> None:
            with self._lock:
                self._pids[number] = pid

        def progressed(fraction: float) -> None:
            self._active[number] = fraction  # one dict store: atomic

        def waiting() -> None:
            nonlocal last_beat
            if time.monotonic() - last_beat >= HEARTBEAT_INTERVAL_S:
                last_beat = time.monotonic()
                with self._lock:
                    self._storage.record_heartbeat(trial._trial_id)

        evaluation: Evaluation | None = None
        failure: str | None = None
        try:
            evaluation = worker.evaluate(
                self._evaluate,
                candidate,
                cancel=self._stop,
                timeout_s=self.trial_timeout_s,
                on_start=started,
                on_progress=progressed,
                on_wait=waiting,
            )
        except EvaluationCancelledError:
            failure = "stopped before it finished"
        except WorkerError as exc:
            failure = str(exc)
        except Exception as exc:  # anything else about the worker: this trial's loss only
            worker.close(kill=True)
            failure = f"the worker failed: {type(exc).__name__}: {exc}"
        if (
            evaluation is not None
            and evaluation.outcome == "complete"
            and not math.isfinite(evaluation.score)
        ):
            failure = f"the evaluation returned a score of {evaluation.score}"
            evaluation = None
        with self._lock:
            told = time.perf_counter()
            self._pids.pop(number, None)
            self._active.pop(number, None)
            self._tell(trial, evaluation, failure, candidate.params)
            # Trial ids are Optuna's own handle on a trial: there is no public accessor.
            record = trial_record(self._storage.get_trial(trial._trial_id))
            self._records.append(record)
            self._study_trials += 1
            best = math.inf if self._best is None or self._best.score is None else self._best.score
            if record.score is not None and record.score < best:
                self._best = record
            self._driver_s += time.perf_counter() - told
        if self._on_trial is not None:
            self._on_trial(record)

    def _tell(
        self,
        trial: Trial,
        evaluation: Evaluation | None,
        failure: str | None,
        params: GaitParams | None,
    ) -> None:
        """Record the outcome in one user attribute (``result``, see ``app.tuning.study``)."""
        result: dict[str, Any] = {
            "gait": None if params is None else params.model_dump(mode="json")
        }
        if evaluation is None:
            result |= {"outcome": "failed", "failure": failure, "simulations": 0}
            trial.set_user_attr("result", result)
            self.study.tell(trial, state=TrialState.FAIL)
            self._counts["failed"] += 1
            return
        result |= {
            "outcome": evaluation.outcome,
            "failure": evaluation.failure,
            "simulations": evaluation.simulations,
            "figures": evaluation.figures,
            "worlds": list(evaluation.world_figures),
            "worlds_run": list(evaluation.worlds_run),
            "cpu_s": evaluation.cpu_s,
        }
        trial.set_user_attr("result", result)
        self._counts[evaluation.outcome] += 1
        if evaluation.outcome in ("complete", "pruned"):
            self._count_worst(evaluation)
        if evaluation.outcome == "complete":
            self.study.tell(trial, evaluation.score)
            return
        if evaluation.outcome == "fell":
            passed = max(0, evaluation.simulations - 1)
            step = passed * 1000 + round(1000 * evaluation.survived_share)
            trial.report(FALL_REPORT_VALUE, step)
        elif evaluation.outcome == "pruned":
            trial.report(evaluation.score, PRUNED_STEP + evaluation.simulations)
        self.study.tell(trial, state=TrialState.PRUNED)


class TuningBusyError(TuningError):
    """A tuning is already running in this session."""


class TuningManager:
    """The one tuning of a session (the designer's Tune panel and the API share it)."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self._lock = threading.Lock()
        self._run: TuningRun | None = None

    @property
    def current(self) -> TuningRun | None:
        """The latest run, running or finished (None before the first)."""
        return self._run

    def start(self, spec: TuningSpec, **options: Any) -> TuningRun:
        """Start a ``TuningRun(spec, robot, **options)``; ``TuningBusyError`` if one runs."""
        with self._lock:
            if self._run is not None and self._run.running:
                raise TuningBusyError("a tuning is already running: stop it first")
            run = TuningRun(spec, self.robot, **options)
            self._run = run.start()
            return run

    def stop(self, wait_s: float | None = 10.0) -> TuningStatus | None:
        """Stop the running tuning (if any) and wait for it; its status, or None."""
        run = self._run
        if run is None:
            return None
        run.stop()
        run.wait(wait_s)
        return run.status()
