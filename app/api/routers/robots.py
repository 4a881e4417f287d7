"""Robot library routes: the robots, the current robot's model, switching robots, importing one.

- ``GET /api/robots``: the library, built-in robots first, and which one is current.
- ``GET /api/robot/model``: the current robot (``app.model.robot_library.robot_model_dict``).
- ``PUT /api/robot/model {"name": NAME}``: switch the session to a robot of the library (404
  for an unknown name, listing the known ones; 409 while streaming; 422 for a robot folder
  Trotter cannot load). Only library names are taken, never a path on this machine.
- ``POST /api/robots/import {"urdf": "<text>", "name", "forward", "joint_map", "servo"}``:
  import URDF text through ``import_urdf_text`` (no file of this machine is read: every mesh
  becomes a stand-in shape), check that Trotter can plan for it and save it into the user's
  library: 201 with the import report; 422 for input the importer refuses, 409 for a name
  that is taken. The body may be up to ``ApiSettings.max_import_bytes`` (1 MiB; every other
  route keeps 64 KiB): URDF text without meshes is 10-100 KB for the robots we know, more
  when xacro expanded it.
"""

from __future__ import annotations

from typing import Any, Literal

from fastapi import APIRouter, Depends, HTTPException, status
from pydantic import BaseModel, ConfigDict, Field

from app.api.deps import CHANGE_RESPONSES, SessionDep, error, require_token
from app.model.errors import RobotModelError
from app.model.robot import load_robot
from app.model.robot_library import list_robots, robot_model_dict
from app.model.servo_library import DEFAULT_SERVO
from app.servo.calibration import CalibrationError
from app.servo.streamer import StreamError

router = APIRouter(prefix="/api", tags=["robots"])
MAX_URDF_CHARS = 1024 * 1024


class RefusedOrInvalid(BaseModel):
    """A 422: one line from the robot loader or importer, or FastAPI's field-level list."""

    detail: str | list[dict[str, Any]]


def refused_or_invalid(description: str) -> dict:
    return {"model": RefusedOrInvalid, "description": description}


class RobotSwitch(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(min_length=1, max_length=64, description="a robot of the library")


class RobotImport(BaseModel):
    model_config = ConfigDict(extra="forbid")
    urdf: str = Field(min_length=1, max_length=MAX_URDF_CHARS, description="the URDF's text")
    name: str | None = Field(None, max_length=64, description="default: the URDF's robot name")
    forward: Literal["+x", "-x", "+y", "-y"] | None = Field(
        None, description="the base frame axis the robot faces (default: guessed)"
    )
    joint_map: dict[str, str] | None = Field(
        None, description='our joint name -> the URDF joint, e.g. {"LF_hip": "FL_hip_joint"}'
    )
    servo: str = Field(DEFAULT_SERVO, max_length=64, description="a servo of the library")


@router.get("/robots", summary="The robot library: built-in robots and yours")
def get_robots(session: SessionDep) -> dict:
    current = session.robot_dir.resolve()
    return {
        "current": session.robot_dir.name,
        "robots": [
            {**entry.to_dict(), "current": entry.path.resolve() == current}
            for entry in list_robots()
        ],
    }


@router.get("/robot/model", summary="The current robot: dimensions, legs, joint map, limits, servo")
def get_robot_model(session: SessionDep) -> dict:
    return robot_model_dict(session.robot, session.robot_dir)


@router.put(
    "/robot/model",
    summary="Switch to a robot of the library",
    dependencies=[Depends(require_token)],
    responses={
        **CHANGE_RESPONSES,
        404: error("No robot of that name in the library"),
        409: error("Streaming: stop first"),
        422: refused_or_invalid("The robot folder cannot be loaded, or the body is malformed"),
    },
)
def put_robot_model(body: RobotSwitch, session: SessionDep) -> dict:
    entries = list_robots()
    entry = next((e for e in entries if e.name == body.name.strip()), None)
    if entry is None:
        known = ", ".join(e.name for e in entries)
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, detail=f"unknown robot {body.name!r}; known robots: {known}"
        )
    if entry.path.resolve() != session.robot_dir.resolve():
        try:
            robot = load_robot(entry.path)
            session.set_robot(robot, source="api")
        except (RobotModelError, CalibrationError) as exc:
            raise HTTPException(422, detail=str(exc)) from None
        except StreamError as exc:
            raise HTTPException(status.HTTP_409_CONFLICT, detail=str(exc)) from None
    return robot_model_dict(session.robot, session.robot_dir)


@router.post(
    "/robots/import",
    summary="Import a robot from URDF text into your library",
    status_code=status.HTTP_201_CREATED,
    dependencies=[Depends(require_token)],
    responses={
        **CHANGE_RESPONSES,
        409: error("A robot of that name exists"),
        422: refused_or_invalid(
            "The URDF, name, forward or joint map is refused (one line naming it)"
        ),
    },
)
def import_robot(body: RobotImport) -> dict:
    from app.robot_import import RobotFolderError, RobotNameTakenError, import_urdf_text
    from app.robot_import.checked import save_checked

    try:
        result = import_urdf_text(
            body.urdf, body.name, body.forward, body.joint_map, servo=body.servo
        )
    except RobotFolderError as exc:
        raise HTTPException(422, detail=str(exc)) from None
    from app.planning.default_gait import default_gait_line, stored_default_gait

    try:
        path, robot = save_checked(result.folder)
    except RobotNameTakenError as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, detail=str(exc)) from None
    except RobotFolderError as exc:
        raise HTTPException(422, detail=str(exc)) from None
    report = {**result.to_dict(), "path": str(path)}
    default = stored_default_gait(robot)
    if default is None:
        report["warnings"] = [*report["warnings"], default_gait_line(robot).strip()]
    report["default_gait"] = None if default is None else default.model_dump(mode="json")
    from app.servo.strength import check_servo

    try:
        check = check_servo(robot)
    except ValueError as exc:
        report["servo_check"] = {"error": str(exc)}
    else:
        report["servo_check"] = check.to_dict()
        if check.warning() is not None:
            report["warnings"] = [*report["warnings"], f"servo check: {check.warning()}"]
    return report
