"""Loading a robot folder: ``robot.json`` (``app.model.settings_json``) plus the URDF it names.

The URDF is the single source of truth for the robot's geometry and limits: its joint tree
(``app.model.urdf_loading``) gives the legs (``app.model.urdf_geometry``), the settings say how to
read it, and the knee branch is chosen so the default stance fits (``app.model.knee_branch``). The
result is a ``Robot`` (``app.model.geometry``). A URDF or setting that does not describe such a
robot is refused with one line naming the joint, link or field (``RobotModelError``).

The names of the robot model's modules are re-exported here, so ``from app.model.robot import X``
keeps working.
"""

from __future__ import annotations

import json
from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np

from app.model.errors import RobotModelError
from app.model.geometry import (
    JOINT_NAMES,
    JOINTS,
    LEG_SIGN_X,
    LEG_SIGN_Y,
    LEGS,
    STANCE_EXTENSION,
    LegGeometry,
    PaperDimensions,
    Robot,
    ServoSpec,
)
from app.model.knee_branch import choose_knee_branch
from app.model.robot_files import ROBOT_FILE
from app.model.settings_json import (
    FORWARD_ROTATIONS,
    RobotSettings,
    json_object,
    robot_settings,
    servo_spec,
)
from app.model.urdf_geometry import AXIS_TOLERANCE_RAD, geometry_from_urdf
from app.model.urdf_loading import load_joint_tree, load_urdf

__all__ = [
    "ASSETS_DIR",
    "AXIS_TOLERANCE_RAD",
    "DEFAULT_ROBOT_DIR",
    "FORWARD_ROTATIONS",
    "JOINTS",
    "JOINT_NAMES",
    "LEGS",
    "LEG_SIGN_X",
    "LEG_SIGN_Y",
    "ROBOT_FILE",
    "STANCE_EXTENSION",
    "LegGeometry",
    "PaperDimensions",
    "Robot",
    "RobotModelError",
    "RobotSettings",
    "ServoSpec",
    "default_robot",
    "geometry_from_urdf",
    "load_joint_tree",
    "load_robot",
    "load_urdf",
    "robot_settings",
]


def _package_assets() -> Path:
    package = Path(__file__).resolve().parents[1]
    bundled = package / "_assets"
    return bundled if bundled.is_dir() else package.parent / "assets"


ASSETS_DIR = _package_assets()
DEFAULT_ROBOT_DIR = ASSETS_DIR / "robots" / "little_quadruped"


def load_robot(robot_dir: Path | str = DEFAULT_ROBOT_DIR) -> Robot:
    """Load a robot folder: ``robot.json`` (``ROBOT_FILE``: servo, URDF file name, how to read
    it) and its URDF."""
    robot_dir = Path(robot_dir)
    settings_path = robot_dir / ROBOT_FILE
    try:
        settings = json.loads(settings_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise RobotModelError(f"{settings_path}: cannot read robot settings ({exc})") from exc
    if not isinstance(settings, dict):
        raise RobotModelError(f"{settings_path.name}: robot settings must be a JSON object")
    urdf_name = settings.get("urdf", "robot.urdf")
    if not isinstance(urdf_name, str):
        raise RobotModelError(f"{settings_path.name}: urdf must be a file name, not {urdf_name!r}")
    urdf_path = robot_dir / urdf_name
    urdf = load_joint_tree(urdf_path)
    servo = servo_spec(settings, settings_path)
    reading = robot_settings(settings, settings_path)
    default_gait = json_object(settings, "default_gait", settings_path)
    robot = Robot(
        name=str(settings.get("name", urdf.name)),
        urdf_path=urdf_path,
        servo=servo,
        knee_branch=np.ones(4),
        default_gait=default_gait,
        **geometry_from_urdf(urdf, reading),
    )
    branch = choose_knee_branch(robot, reading.knee_branch)
    if np.array_equal(branch, robot.knee_branch):
        return robot
    return replace(robot, knee_branch=branch)


@cache
def default_robot() -> Robot:
    return load_robot(DEFAULT_ROBOT_DIR)
