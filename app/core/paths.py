"""The per-user data folder: ``$TROTTER_DATA_DIR`` when set, else platformdirs' user data path.

Everything Trotter saves for a user lives under it (presets, robots); the installed package is
never written to, so a read-only install works.
"""

from __future__ import annotations

import os
from pathlib import Path

import platformdirs


def data_dir() -> Path:
    override = os.environ.get("TROTTER_DATA_DIR")
    return Path(override) if override else platformdirs.user_data_path("trotter")


def user_robots_dir() -> Path:
    """Where imported and built robots are saved: ``<data dir>/robots/NAME/``."""
    return data_dir() / "robots"
