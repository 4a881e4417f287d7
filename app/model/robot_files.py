"""The names of the files a robot folder holds."""

from __future__ import annotations

# The robot folder's settings: name, servo, URDF file name and how to read it (app.model.robot).
ROBOT_FILE = "robot.json"
