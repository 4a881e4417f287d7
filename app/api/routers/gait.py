"""Gait routes: the gait parameters as a resource, and the plan they give.

``/api/gait`` is the parameter set, in the same shape both ways: GET returns it, PUT replaces it
(every field required), PATCH changes the fields it names. Whether the set is feasible, and why
not, is part of the plan (``/api/plan``).
"""

from __future__ import annotations

from collections.abc import Callable, Coroutine
from typing import Annotated, Any, get_args, get_origin

from fastapi import APIRouter, Depends, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute
from pydantic import ConfigDict, Field, Strict, ValidationError, conlist, create_model
from pydantic.fields import FieldInfo

from app.api.deps import CHANGE_RESPONSES, SessionDep, require_token
from app.planning.gait import GaitParams
from app.runtime.session import Session

PUT_MISSING_HINT = (
    "Field required: PUT replaces every gait parameter; to change only some, use PATCH /api/gait"
)


def _strict(annotation: Any) -> Any:
    """A number must be a JSON number (no "0.1", no true); a fixed-length tuple of numbers is
    a JSON array of that length (``items`` and ``minItems``, which every OpenAPI tool reads,
    rather than ``prefixItems``)."""
    if annotation in (int, float):
        return Annotated[annotation, Strict()]
    items = get_args(annotation)
    if get_origin(annotation) is tuple and len(set(items)) == 1 and Ellipsis not in items:
        return conlist(_strict(items[0]), min_length=len(items), max_length=len(items))
    return annotation


def _annotation(info: FieldInfo) -> Any:
    """The field's type, strict, with its bounds."""
    annotation = _strict(info.annotation)
    for constraint in info.metadata:
        annotation = Annotated[annotation, constraint]
    return annotation


def _no_default(schema: dict[str, Any]) -> None:
    schema.pop("default", None)  # a field left out of a PATCH keeps its value


_CONFIG = ConfigDict(extra="forbid", allow_inf_nan=False)

# Every GaitParams field, required: what GET returns and PUT takes.
_required_fields: dict[str, Any] = {
    name: (_annotation(info), Field(description=info.description))
    for name, info in GaitParams.model_fields.items()
}
Gait = create_model(
    "Gait",
    __config__=_CONFIG,
    __doc__="The gait parameters (SI units), every one of them.",
    **_required_fields,
)
# The same fields, each optional (but never null): what PATCH takes.
_optional_fields: dict[str, Any] = {
    name: (
        _annotation(info),
        Field(None, description=info.description, json_schema_extra=_no_default),
    )
    for name, info in GaitParams.model_fields.items()
}
GaitPatch = create_model(
    "GaitPatch",
    __config__=_CONFIG,
    __doc__="Some of the gait parameters (SI units); the others keep their values.",
    **_optional_fields,
)


def _with_put_hint(error: dict[str, Any]) -> dict[str, Any]:
    missing_field = error.get("type") == "missing" and len(error.get("loc", ())) > 1
    return {**error, "msg": PUT_MISSING_HINT} if missing_field else error


class _GaitRoute(APIRoute):
    """A PUT that leaves fields out is told which ones, and that PATCH changes only some."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        if not self.methods or "PUT" not in self.methods:
            return handler

        async def handle(request: Request) -> Response:
            try:
                return await handler(request)
            except RequestValidationError as exc:
                errors = [_with_put_hint(error) for error in exc.errors()]
                raise RequestValidationError(errors, body=exc.body) from None

        return handle


router = APIRouter(prefix="/api", tags=["gait"], route_class=_GaitRoute)


def _params(session: Session) -> dict:
    return session.params.model_dump(mode="json")


def _body_errors(exc: ValidationError) -> RequestValidationError:
    """GaitParams' own rules (phase offsets in [0, 1), knee signs of ±1) broken by the body."""
    return RequestValidationError(
        [{**error, "loc": ("body", *error["loc"])} for error in exc.errors()]
    )


@router.get(
    "/gait",
    summary="The gait parameters (SI units)",
    description="Exactly the body PUT takes: GET, change a value, PUT it back. Whether these "
    "parameters are feasible, and the problems if not, are in `GET /api/plan`.",
    response_model=Gait,
)
def get_gait(session: SessionDep) -> dict:
    return _params(session)


@router.put(
    "/gait",
    summary="Replace the gait parameters (every field, SI units)",
    description="Every field is required: a missing one is a 422 naming it (PATCH changes only "
    "some). A bad value is a 422 naming the field and changes nothing. An infeasible set is "
    "applied (the designer keeps playing the last feasible gait, nothing infeasible is ever "
    "sent to the servos); `GET /api/plan` says why it is infeasible. Returns the new parameters.",
    response_model=Gait,
    dependencies=[Depends(require_token)],
    responses=CHANGE_RESPONSES,
)
def put_gait(gait: Gait, session: SessionDep) -> dict:
    try:
        session.set_params(GaitParams.model_validate(gait.model_dump()), source="api")
    except ValidationError as exc:
        raise _body_errors(exc) from None
    return _params(session)


@router.patch(
    "/gait",
    summary="Change some of the gait parameters (SI units)",
    description="Only the fields given change; the others keep their values. A bad value is a "
    "422 naming the field and changes nothing. Returns the new parameters.",
    response_model=Gait,
    dependencies=[Depends(require_token)],
    responses=CHANGE_RESPONSES,
)
def patch_gait(changes: GaitPatch, session: SessionDep) -> dict:
    try:
        session.update(source="api", **changes.model_dump(exclude_unset=True))
    except ValidationError as exc:
        raise _body_errors(exc) from None
    return _params(session)


@router.get("/plan", summary="The current plan, the same JSON as `trotter plan`")
def get_plan(session: SessionDep) -> dict:
    return session.plan.to_dict()


@router.get(
    "/plan.csv",
    summary="The current plan as CSV, one row per keyframe",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}}},
)
def get_plan_csv(session: SessionDep) -> Response:
    return Response(
        session.plan.to_csv(),
        media_type="text/csv",
        headers={"Content-Disposition": 'attachment; filename="trotter-plan.csv"'},
    )
