"""The Optuna side of a tuning: the study's setup, its storage, and its trials as records.

A study is one Optuna study (single objective, minimise the score of ``app.tuning.score``,
sampled by TPE) plus its ``TuningSpec``, kept in the study's user attributes, so every process
that joins the study by name evaluates the same thing: the robot, the target speed, the start
gait (the values of the parameters that are not free), the free parameters and their bounds,
the perturbed worlds, how each is simulated and how it is scored.

Storage: by default one SQLite file in the per-user data folder (``tuning.db`` beside the
presets, ``app.planning.presets.data_dir``), so a run can be stopped and resumed; or any database
URL SQLAlchemy knows, such as ``postgresql://user:password@host/db``, which several processes or
machines can share: each runs ``trotter tune --storage URL --study NAME`` and joins the study by
name (``load_if_exists``), as Optuna documents for distributed optimisation. Trials record a
heartbeat while they run; a process that dies leaves its running trials to be marked failed by
the next process that starts on the study.

Each trial's user attributes: ``worker`` (host:pid of the process that ran it), ``start``
(the study's first trial, the start gait) and ``result``: ``outcome``, ``failure``,
``simulations`` (worlds run), ``figures`` (aggregated), ``worlds`` (each world's figures) and
``gait`` (the full parameters). One attribute, so a trial costs few storage transactions.

Trial states: COMPLETE has a score; PRUNED is a fall, an infeasible gait, or a candidate cut
short because its first worlds already scored worse than the best (user attribute ``outcome``:
``fell``, ``infeasible``, ``pruned``), ranked by TPE below every complete trial, the cut-short
ones above every fall; FAIL is an evaluation that broke (a
killed worker, a NaN, MuJoCo unstable, the run stopped mid-trial), ignored by the sampler.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import optuna
from optuna.distributions import (
    BaseDistribution,
    CategoricalDistribution,
    FloatDistribution,
    IntDistribution,
)
from optuna.trial import FrozenTrial, TrialState
from pydantic import ValidationError

from app.core.paths import data_dir
from app.planning.gait import GaitParams
from app.tuning.score import target_misses
from app.tuning.space import TuningError, short_name
from app.tuning.spec import TuningSpec

SPEC_ATTR = "trotter_spec"

# Heartbeats are Optuna's documented way to fail the trials of a dead process; they are marked
# experimental, and said to be meant for Study.optimize, which ask-and-tell cannot use.
warnings.filterwarnings(
    "ignore", message=".*heartbeat", category=optuna.exceptions.ExperimentalWarning
)
warnings.filterwarnings(
    "ignore", message=".*fail_stale_trials", category=optuna.exceptions.ExperimentalWarning
)
warnings.filterwarnings("ignore", message="Heartbeat of storage is supposed", category=UserWarning)
# Trials write a heartbeat this often (s); one silent for the grace period is marked failed.
HEARTBEAT_INTERVAL_S = 10
HEARTBEAT_GRACE_S = 60
SCHEMA_RACE_ATTEMPTS = 5
# How long a process joining a study just created waits for its creator to store the spec (s).
SPEC_WAIT_S = 10.0
State = Literal["complete", "fell", "infeasible", "pruned", "failed", "running", "waiting"]


def distributions(spec: TuningSpec) -> dict[str, BaseDistribution]:
    """The Optuna distribution of each free parameter."""
    found: dict[str, BaseDistribution] = {}
    for p in spec.free:
        if p.kind == "categorical":
            found[p.name] = CategoricalDistribution(p.choices)
            continue
        assert p.low is not None and p.high is not None
        found[p.name] = (
            IntDistribution(int(p.low), int(p.high))
            if p.kind == "int"
            else FloatDistribution(p.low, p.high)
        )
    return found


def default_storage_url() -> str:
    path = data_dir() / "tuning.db"
    path.parent.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{path}"


def shown_url(url: str) -> str:
    """``url`` with any password hidden, for messages and records."""
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return url.split("@")[-1] if "@" in url else url


def _first_storage(url: str, engine_kwargs: dict[str, Any]) -> optuna.storages.RDBStorage:
    """Open the storage; workers that start together on an empty database race to create
    Optuna's tables, and the loser's IntegrityError only means the tables now exist."""
    from sqlalchemy.exc import IntegrityError

    for attempt in range(SCHEMA_RACE_ATTEMPTS):
        try:
            return optuna.storages.RDBStorage(
                url,
                engine_kwargs=engine_kwargs,
                heartbeat_interval=HEARTBEAT_INTERVAL_S,
                grace_period=HEARTBEAT_GRACE_S,
            )
        except IntegrityError:
            if attempt == SCHEMA_RACE_ATTEMPTS - 1:
                raise
            time.sleep(0.2 * (attempt + 1))
    raise AssertionError("unreachable")


def make_storage(url: str | None = None) -> optuna.storages.RDBStorage:
    """The study storage at ``url`` (default: ``default_storage_url()``), heartbeats on."""
    url = url or default_storage_url()
    engine_kwargs: dict[str, Any] = {}
    if url.startswith("sqlite"):
        engine_kwargs["connect_args"] = {"timeout": 60}
    else:
        engine_kwargs["pool_pre_ping"] = True
    try:
        storage = _first_storage(url, engine_kwargs)
    except Exception as exc:  # a bad URL, a missing driver, a server that does not answer
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise TuningError(f"storage {shown_url(url)}: {reason}") from None
    if url.startswith("sqlite"):
        _write_ahead(storage)
    return storage


def _write_ahead(storage: optuna.storages.RDBStorage) -> None:
    """SQLite in write-ahead-log mode without a sync per commit.

    A trial takes some twenty small transactions; with a sync each they took most of a trial's
    time on a busy disk. WAL keeps the file consistent after a crash (a power cut may lose the
    last trials) and lets readers (a second ``trotter tune``, a dashboard) work during writes.
    """
    from sqlalchemy import event

    def pragmas(connection: Any, _record: Any) -> None:
        cursor = connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA synchronous=NORMAL")
        cursor.close()

    event.listen(storage.engine, "connect", pragmas)
    storage.engine.dispose()  # connections made before the listener: gone


def stored_spec(study: optuna.Study) -> TuningSpec | None:
    data = study.user_attrs.get(SPEC_ATTR)
    if data is None:
        return None
    try:
        return TuningSpec.model_validate(data)
    except ValidationError as exc:
        raise TuningError(
            f"study {study.study_name!r} was not made by this Trotter ({exc.errors()[0]['msg']})"
        ) from None


def _difference(stored: TuningSpec, spec: TuningSpec, fields: Collection[str]) -> str | None:
    for name in ("robot", "robot_digest", *fields):
        if getattr(stored, name) != getattr(spec, name):
            return name
    return None


def open_study(
    storage: optuna.storages.RDBStorage,
    study_name: str | None,
    spec: TuningSpec | None,
    *,
    check: Collection[str] | None = None,
) -> tuple[optuna.Study, TuningSpec, bool]:
    """Create or join a study; (study, its spec, whether this call created it).

    Joining an existing study uses its own spec; ``spec``'s fields named in ``check`` (all
    by default) must match it, the robot always. Creating one needs ``spec``; its name
    defaults to ``spec.default_study_name()``.
    """
    if study_name is None:
        if spec is None:
            raise TuningError("give the study name or what to tune")
        study_name = spec.default_study_name()
    names = set(optuna.study.get_all_study_names(storage))
    if study_name not in names and spec is None:
        raise TuningError(f"study {study_name!r} does not exist in {shown_url(storage.url)}")
    if spec is not None and study_name not in names:
        try:  # the database's unique study name decides which of two processes creates it
            study = optuna.create_study(
                storage=storage, study_name=study_name, direction="minimize"
            )
        except optuna.exceptions.DuplicatedStudyError:
            pass
        else:
            study.set_user_attr(SPEC_ATTR, spec.model_dump(mode="json"))
            return study, spec, True
    study = optuna.load_study(study_name=study_name, storage=storage)
    stored = stored_spec(study)
    deadline = time.monotonic() + SPEC_WAIT_S
    while stored is None and time.monotonic() < deadline:  # its creator is writing the spec
        time.sleep(0.1)
        stored = stored_spec(study)
    if stored is None:
        if spec is None:
            raise TuningError(f"study {study_name!r} was not made by trotter tune")
        study.set_user_attr(SPEC_ATTR, spec.model_dump(mode="json"))
        return study, spec, False
    if spec is not None:
        fields = type(spec).model_fields if check is None else check
        different = _difference(stored, spec, [f for f in fields if f not in ("format",)])
        if different is not None:
            raise TuningError(
                f"study {study_name!r} already exists with another {different.replace('_', ' ')}"
                ": leave that setting out to join it, or name a new --study"
            )
    return study, stored, False


@dataclass(frozen=True)
class TrialRecord:
    """One trial as the tuner reports it (figures are the worst-world ones, see score)."""

    number: int
    state: State
    score: float | None
    values: dict[str, float | str]
    params: GaitParams | None
    figures: dict[str, float] = field(default_factory=dict)
    failure: str | None = None
    meets_targets: bool = False
    is_start: bool = False
    duration_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "number": self.number,
            "state": self.state,
            "score": self.score,
            "values": self.values,
            "params": None if self.params is None else self.params.model_dump(mode="json"),
            "figures": self.figures,
            "failure": self.failure,
            "meets_targets": self.meets_targets,
            "is_start": self.is_start,
            "duration_s": self.duration_s,
        }


def _state(trial: FrozenTrial) -> State:
    if trial.state == TrialState.COMPLETE:
        return "complete"
    if trial.state == TrialState.PRUNED:
        outcome = _result(trial).get("outcome")
        return outcome if outcome in ("fell", "pruned") else "infeasible"
    if trial.state == TrialState.FAIL:
        return "failed"
    return "running" if trial.state == TrialState.RUNNING else "waiting"


def _result(trial: FrozenTrial) -> dict[str, Any]:
    result = trial.user_attrs.get("result")
    return result if isinstance(result, dict) else {}


def trial_record(trial: FrozenTrial) -> TrialRecord:
    result = _result(trial)
    gait = result.get("gait")
    params = None
    if gait is not None:
        try:
            params = GaitParams.model_validate(gait)
        except ValidationError:
            params = None
    figures = {k: float(v) for k, v in (result.get("figures") or {}).items()}
    duration = trial.duration.total_seconds() if trial.duration is not None else None
    value = trial.value if trial.state == TrialState.COMPLETE else None
    return TrialRecord(
        number=trial.number,
        state=_state(trial),
        score=None if value is None or not math.isfinite(value) else float(value),
        values=dict(trial.params),
        params=params,
        figures=figures,
        failure=result.get("failure"),
        meets_targets=bool(figures) and not target_misses(figures) and value is not None,
        is_start=bool(trial.user_attrs.get("start", False)),
        duration_s=duration,
    )


def history(study: optuna.Study) -> list[TrialRecord]:
    """Every trial of the study, in order."""
    return [trial_record(t) for t in study.get_trials(deepcopy=False)]


def best_record(study: optuna.Study) -> TrialRecord | None:
    """The complete trial with the lowest score, or None before the first."""
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    scored = [t for t in complete if t.value is not None and math.isfinite(t.value)]
    if not scored:
        return None
    return trial_record(min(scored, key=lambda t: (t.value, t.number)))


# Trade-offs for the Pareto front, each to be minimised, from a record's figures.
PARETO_OBJECTIVES: dict[str, str] = {
    "speed_error": "|1 - speed / target| in the worst world",
    "tilt_rms_deg": "the larger of roll and pitch RMS in the worst world (°)",
    "drift_cm_per_m": "lateral drift per metre walked in the worst world (cm/m)",
    "torque_ratio": "peak torque over stall in the worst world",
}


def objective_value(record: TrialRecord, name: str) -> float:
    f = record.figures
    if name == "speed_error":
        return abs(1.0 - f["speed_ratio"])
    if name == "tilt_rms_deg":
        return max(f["roll_rms_deg"], f["pitch_rms_deg"])
    return f[name]


def pareto_front(
    records: Sequence[TrialRecord], objectives: Sequence[str] = ("speed_error", "tilt_rms_deg")
) -> list[TrialRecord]:
    """The complete trials no other complete trial beats on every objective, by the first."""
    for name in objectives:
        if name not in PARETO_OBJECTIVES:
            raise TuningError(
                f"{name}: not a trade-off (choose from {', '.join(PARETO_OBJECTIVES)})"
            )
    complete = [r for r in records if r.state == "complete" and r.figures]
    if not complete:
        return []
    points = np.array([[objective_value(r, n) for n in objectives] for r in complete])
    front = []
    for k, point in enumerate(points):
        dominated = np.all(points <= point, axis=1) & np.any(points < point, axis=1)
        if not dominated.any():
            front.append(k)
    front.sort(key=lambda k: tuple(points[k]))
    return [complete[k] for k in front]


def free_names(spec: TuningSpec) -> str:
    return ", ".join(short_name(p.name) for p in spec.free)
