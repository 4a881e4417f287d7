"""Tune routes: start, stop and follow the session's tuning, read its best gait, apply it.

The tuning runs in the background of the server process (``app.tuning.tuner``), its
evaluations in child processes; it starts from the session's current gait and robot, and its
study lives in the server's default storage (the SQLite file in the per-user data folder: a
database address is not taken from a request). Errors (``detail`` is one line): 404 before the
first tuning or the first complete trial, 409 when one is already running, 422 for a setup
that cannot run (a parameter that is not tunable, bounds outside its limits, the start gait
outside the bounds) and for a malformed body.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends, HTTPException, status
from pydantic import BaseModel, ConfigDict, Field

from app.api.deps import CHANGE_RESPONSES, SessionDep, error, require_token
from app.runtime.session import Session
from app.tuning.space import (
    MAX_TARGET_LATERAL_SPEED_MPS,
    MAX_TARGET_SPEED_MPS,
    MAX_TARGET_YAW_RATE_RAD_S,
)

router = APIRouter(prefix="/api/tune", tags=["tune"])

NOT_STARTED = "no tuning has been started in this server"
MAX_TRIALS = 100_000
MAX_TIMEOUT_S = 7 * 24 * 3600.0


class TuneRequest(BaseModel):
    """What to tune; the session's gait is the start (its values of the fixed parameters)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    target_speed_mps: float | None = Field(
        None,
        gt=0.0,
        le=MAX_TARGET_SPEED_MPS,
        description="Target speed (m/s); default: the gait's stride/period",
    )
    target_lateral_speed_mps: float | None = Field(
        None,
        ge=-MAX_TARGET_LATERAL_SPEED_MPS,
        le=MAX_TARGET_LATERAL_SPEED_MPS,
        description="Target lateral speed, > 0 left (m/s); default: gait's",
    )
    target_yaw_rate_rad_s: float | None = Field(
        None,
        ge=-MAX_TARGET_YAW_RATE_RAD_S,
        le=MAX_TARGET_YAW_RATE_RAD_S,
        description="Target yaw rate, > 0 left (rad/s); default: gait's",
    )
    free: list[Annotated[str, Field(min_length=1, max_length=40)]] | None = Field(
        None,
        min_length=1,
        max_length=20,
        description="Free parameters (default: swing_height, duty, period, body_height, sway, "
        "knee_sign)",
    )
    bounds: (
        dict[
            str,
            tuple[float, float]
            | Annotated[list[Annotated[str, Field(max_length=40)]], Field(max_length=8)],
        ]
        | None
    ) = Field(
        None,
        max_length=20,
        description="Search bounds of free parameters, SI units; the knee branch's choices as "
        'a list ("knee_sign": ["flipped", "as_built"])',
    )
    prune: bool = Field(True, description="Cut a candidate short once it is worse than the best")
    trials: int | None = Field(
        100, ge=1, le=MAX_TRIALS, description="Trials to run (null: until stopped or timed out)"
    )
    timeout_s: float | None = Field(
        None, gt=0.0, le=MAX_TIMEOUT_S, description="Start no trial after this (s)"
    )
    workers: int | None = Field(None, ge=1, le=64, description="Parallel evaluations (cores)")
    seed: int = Field(0, ge=0, le=2**31 - 1, description="Seed of the worlds and the sampler")
    worlds: int = Field(8, ge=1, le=64, description="Perturbed worlds per candidate")
    cycles: int = Field(4, ge=1, le=50, description="Gait cycles simulated per world")
    quantile: float = Field(1.0, ge=0.5, le=1.0, description="Quantile of the worlds; 1: worst")
    study: str | None = Field(
        None,
        min_length=1,
        max_length=120,
        pattern=r"^[A-Za-z0-9][A-Za-z0-9 _.:-]*$",
        description="Study name: join or resume it (default: named after the setup)",
    )


class SetupError(BaseModel):
    """A 422: one line for a setup that cannot run, or pydantic's list for a malformed body."""

    detail: str | list[dict[str, Any]]


def _status(session: Session) -> dict[str, Any]:
    run = session.tuning.current
    if run is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, NOT_STARTED)
    return run.status().to_dict()


@router.get(
    "",
    summary="The tuning's progress: running, trials done, the best so far",
    responses={404: error("No tuning has been started")},
)
def get_status(session: SessionDep) -> dict:
    return _status(session)


@router.post(
    "/start",
    summary="Start a tuning from the current gait, in the background",
    status_code=status.HTTP_202_ACCEPTED,
    dependencies=[Depends(require_token)],
    responses={
        **CHANGE_RESPONSES,
        409: error("A tuning is already running"),
        422: {"model": SetupError, "description": "The setup cannot run, or a malformed body"},
    },
)
def start_tuning(
    session: SessionDep, request: Annotated[TuneRequest | None, Body()] = None
) -> dict:
    """No body: every default (the free set, 100 trials, 8 worlds, the cores as workers)."""
    from app.tuning.space import TuningError
    from app.tuning.spec import make_spec
    from app.tuning.tuner import TuningBusyError

    request = request or TuneRequest()
    current = session.tuning.current
    if current is not None and current.running:
        raise HTTPException(status.HTTP_409_CONFLICT, "a tuning is already running: stop it first")
    try:
        spec = make_spec(
            session.robot,
            session.params,
            target_speed_mps=request.target_speed_mps,
            target_lateral_speed_mps=request.target_lateral_speed_mps,
            target_yaw_rate_rad_s=request.target_yaw_rate_rad_s,
            free=None if request.free is None else tuple(request.free),
            bounds=None
            if request.bounds is None
            else {k: v if isinstance(v, tuple) else tuple(v) for k, v in request.bounds.items()},
            worlds=request.worlds,
            world_seed=request.seed,
            cycles=request.cycles,
            quantile=request.quantile,
        )
        run = session.tuning.start(
            spec,
            study_name=request.study,
            workers=request.workers,
            trials=request.trials,
            timeout_s=request.timeout_s,
            seed=request.seed,
            prune=request.prune,
        )
    except TuningBusyError as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None
    except TuningError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(exc)) from None
    return run.status().to_dict()


@router.post(
    "/stop",
    summary="Stop the tuning: running trials are dropped, finished ones kept",
    dependencies=[Depends(require_token)],
    responses={**CHANGE_RESPONSES, 404: error("No tuning has been started")},
)
def stop_tuning(session: SessionDep) -> dict:
    if session.tuning.current is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, NOT_STARTED)
    session.tuning.stop()
    return _status(session)


def _best(session: Session) -> Any:
    run = session.tuning.current
    if run is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, NOT_STARTED)
    best = run.best()
    if best is None or best.params is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "the tuning has no complete trial yet")
    return run, best


@router.get(
    "/best",
    summary="The best gait so far, with its worst-world figures and the targets it misses",
    responses={404: error("No tuning, or no complete trial yet")},
)
def get_best(session: SessionDep) -> dict:
    from app.tuning.score import target_misses

    run, best = _best(session)
    return {
        "study": run.study_name,
        **best.to_dict(),
        "targets_missed": target_misses(best.figures),
        "start": run.spec.start.model_dump(mode="json"),
        "target_speed_mps": run.spec.target_speed_mps,
    }


@router.get(
    "/history",
    summary="Every trial of the tuning's study: state, score, values, figures",
    responses={404: error("No tuning has been started")},
)
def get_history(session: SessionDep) -> dict:
    run = session.tuning.current
    if run is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, NOT_STARTED)
    return {"study": run.study_name, "trials": [r.to_dict() for r in run.history()]}


@router.post(
    "/apply",
    summary="Make the best gait so far the session's gait (the sliders move)",
    dependencies=[Depends(require_token)],
    responses={**CHANGE_RESPONSES, 404: error("No tuning, or no complete trial yet")},
)
def apply_best(session: SessionDep) -> dict:
    _run, best = _best(session)
    session.set_params(best.params, source="tune")
    return {"params": session.params.model_dump(mode="json"), "trial": best.number}
