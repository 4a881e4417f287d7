"""A session whose servo maps live in a temporary robot folder, for API tests that save them."""

from __future__ import annotations

import shutil
from pathlib import Path

from app.model.robot import DEFAULT_ROBOT_DIR, default_robot
from app.runtime.session import Session
from app.servo.calibration import LX16A_SERVO_MAP_FILE, SERVO_MAP_FILE
from app.servo.controller import ServoController


def session_in(folder: Path) -> Session:
    """A fresh session (sim connected) whose ``save_servo_map`` writes under ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in (SERVO_MAP_FILE, LX16A_SERVO_MAP_FILE):
        shutil.copyfile(DEFAULT_ROBOT_DIR / name, folder / name)
    return Session(servo=ServoController(robot=default_robot(), robot_dir=folder))


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}
