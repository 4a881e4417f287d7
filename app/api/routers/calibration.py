"""Calibration routes: read and replace the servo map (joint → channel, direction, pulses).

PUT validates the whole map with the ``ServoMap`` pydantic model, in which every field of every
joint is required (a bad body gets a 422 with the field's location, e.g.
``body.joints.RF_knee.us_per_rad``, and leaves both the map in use and the saved file
untouched; nothing is filled in with a default), makes it
the controller's map, and saves it atomically to the robot folder's map file for the
connected protocol. If the file cannot be written, the previous map is put back (503).
"""

from __future__ import annotations

from fastapi import APIRouter, Depends, HTTPException, status
from fastapi.exceptions import RequestValidationError

from app.api.deps import CHANGE_RESPONSES, SessionDep, error, require_token
from app.servo.calibration import ServoMap
from app.servo.streamer import StreamError

router = APIRouter(prefix="/api", tags=["calibration"])


@router.get("/calibration", summary="The servo map in use")
def get_calibration(session: SessionDep) -> ServoMap:
    return session.servo.servo_map


@router.put(
    "/calibration",
    summary="Replace the servo map (all twelve joints) and save it",
    dependencies=[Depends(require_token)],
    responses={
        **CHANGE_RESPONSES,
        409: error("Streaming: stop first"),
        503: error("The map file cannot be written"),
    },
)
def put_calibration(servo_map: ServoMap, session: SessionDep) -> ServoMap:
    if servo_map.robot != session.robot.name:
        raise RequestValidationError(
            [
                {
                    "type": "value_error",
                    "loc": ("body", "robot"),
                    "msg": f"this map is for {servo_map.robot!r}, the robot is "
                    f"{session.robot.name!r}",
                    "input": servo_map.robot,
                }
            ]
        )
    controller = session.servo
    previous = controller.servo_map
    try:
        controller.set_servo_map(servo_map)
    except StreamError as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, detail=str(exc)) from None
    try:
        controller.save_servo_map()
    except OSError as exc:
        controller.set_servo_map(previous)
        raise HTTPException(
            status.HTTP_503_SERVICE_UNAVAILABLE,
            detail=f"cannot save the servo map: {exc.strerror or exc}",
        ) from None
    return controller.servo_map
