"""Export routes: the current plan as a C header for firmware, or as the Arduino + PCA9685
sketch (a zip), through the calibration."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query, Response

from app.api.deps import SessionDep
from app.api.routers.servo_link import REFUSED, refused_response
from app.servo.arduino_export import SKETCH_NAME, SketchOptions, export_sketch
from app.servo.calibration import PlanRefusedError, validate_plan
from app.servo.export import C_IDENTIFIER, c_header

router = APIRouter(prefix="/api/export", tags=["export"])


@router.get(
    "/c-header",
    summary="The current plan's keyframe table as a C header (pulses in µs)",
    response_class=Response,
    responses={200: {"content": {"text/x-c": {}}}, **REFUSED},
)
def get_c_header(
    session: SessionDep,
    name: Annotated[
        str,
        Query(
            pattern=f"^{C_IDENTIFIER.pattern}$",
            max_length=64,
            description="C identifier that prefixes every symbol",
        ),
    ] = "trotter_gait",
) -> Response:
    plan = session.plan
    try:
        frames = validate_plan(plan, session.servo.servo_map)
    except PlanRefusedError as exc:
        return refused_response(exc)
    return Response(
        c_header(frames, plan, name),  # name matched C_IDENTIFIER above
        media_type="text/x-c",
        headers={"Content-Disposition": f'attachment; filename="{name}.h"'},
    )


@router.get(
    "",
    summary="The current plan as the Arduino + PCA9685 sketch (a zip of trotter_pca9685/)",
    response_class=Response,
    responses={200: {"content": {"application/zip": {}}}, **REFUSED},
)
def get_export(
    session: SessionDep,
    format: Annotated[
        Literal["arduino"], Query(description="arduino: the sketch with the plan baked in")
    ],
    play_on: Annotated[
        Literal["power-up", "command"],
        Query(description="power-up: play from power-up; command: on a 'P' byte or pin D3"),
    ] = "power-up",
) -> Response:
    del format  # one format so far
    options = SketchOptions(play_on_power_up=play_on == "power-up")
    try:
        sketch = export_sketch(session.plan, session.servo.servo_map, options)
    except PlanRefusedError as exc:
        return refused_response(exc)
    return Response(
        sketch.zip_bytes(),
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="{SKETCH_NAME}.zip"'},
    )
