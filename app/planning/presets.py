"""Named gait presets, saved as JSON files in the per-user data folder, per robot.

The folder is ``platformdirs.user_data_path("trotter") / "presets"``, or
``$TROTTER_DATA_DIR/presets`` when that is set. Presets belong to the robot that was current
when they were saved: the built-in robot's are in ``presets/`` itself (where every preset was
saved before Trotter knew other robots, so old presets keep working, for the robot they were
made for), any other robot's in ``presets/<robot name>/``. A preset name has no ``/``, so the
two never mix. A corrupt or foreign file raises ``PresetError`` with one line and changes
nothing.

A preset is ``{"format", "name", "robot", "params"}``, optionally with ``figures`` (what the
physics check measured for it, such as a tuned gait's worst-world figures) and ``source``
(where it came from: the tuner writes its study, trial and score). A preset is the robot's it
names: loaded for another robot it is refused, in one line naming both (a gait planned for
one robot's legs is not another's). A preset without a ``robot`` (written before presets named
theirs) is the built-in robot's, the only robot there was.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from app.core.errors import UserError
from app.core.files import write_atomic
from app.core.paths import data_dir
from app.model.robot import DEFAULT_ROBOT_DIR
from app.planning.gait import GaitParams

PRESET_FORMAT = "trotter-gait-preset/1"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9 _.-]{0,63}$")
_ROBOT = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


class PresetError(UserError, ValueError):
    """A preset cannot be saved or loaded; the message is one line for the user."""


DEFAULT_ROBOT_NAME = DEFAULT_ROBOT_DIR.name


def presets_dir(robot: str | None = None) -> Path:
    """The presets of ``robot`` (a library name; None: the built-in robot)."""
    folder = data_dir() / "presets"
    if robot is None or robot == DEFAULT_ROBOT_NAME:
        return folder
    if not _ROBOT.match(robot):
        raise PresetError(f"robot name {robot!r} cannot hold presets")
    return folder / robot


def _path(name: str, robot: str | None = None) -> Path:
    name = name.strip()
    if not _NAME.match(name):
        raise PresetError(
            f"preset name {name!r}: use 1-64 letters, digits, spaces, '.', '_' or '-'"
        )
    return presets_dir(robot) / f"{name}.json"


def list_presets(robot: str | None = None) -> list[str]:
    """The presets saved while ``robot`` (None: the built-in robot) was current."""
    folder = presets_dir(robot)
    if not folder.is_dir():
        return []
    return sorted(p.stem for p in folder.glob("*.json") if _NAME.match(p.stem))


def preset_text(
    name: str,
    params: GaitParams,
    robot: str | None = None,
    *,
    figures: dict[str, Any] | None = None,
    source: dict[str, Any] | None = None,
) -> str:
    """The JSON text of a preset (see the module docstring)."""
    document: dict[str, Any] = {
        "format": PRESET_FORMAT,
        "name": name.strip(),
        "robot": robot or DEFAULT_ROBOT_NAME,
        "params": params.model_dump(mode="json"),
    }
    if figures is not None:
        document["figures"] = figures
    if source is not None:
        document["source"] = source
    return json.dumps(document, indent=2) + "\n"


def save_preset(
    name: str,
    params: GaitParams,
    robot: str | None = None,
    *,
    figures: dict[str, Any] | None = None,
    source: dict[str, Any] | None = None,
) -> Path:
    path = _path(name, robot)
    write_atomic(path, preset_text(name, params, robot, figures=figures, source=source))
    return path


def parse_preset(text: str, label: str, robot: str | None = None) -> GaitParams:
    """Validate a preset document; ``label`` names it in the error. With ``robot`` (a library
    name) a preset made for another robot is refused."""
    try:
        document = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PresetError(f"{label}: not valid JSON (line {exc.lineno})") from None
    if not isinstance(document, dict) or document.get("format") != PRESET_FORMAT:
        raise PresetError(f"{label}: not a Trotter gait preset (format {PRESET_FORMAT!r})")
    made_for = document.get("robot", DEFAULT_ROBOT_NAME)
    if robot is not None and made_for != robot:
        raise PresetError(
            f"{label} was made for robot {made_for!r}, not for robot {robot!r}: "
            f"load it with robot {made_for!r}"
        )
    try:
        return GaitParams.model_validate(document.get("params"))
    except ValidationError as exc:
        first = exc.errors()[0]
        field = ".".join(str(p) for p in first["loc"]) or "params"
        raise PresetError(f"{label}: params.{field}: {first['msg']}") from None


def load_preset(name: str, robot: str | None = None) -> GaitParams:
    path = _path(name, robot)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise PresetError(f"preset {name!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PresetError(f"preset {name!r}: cannot read it ({exc})") from None
    return parse_preset(text, f"preset {name!r}", robot or DEFAULT_ROBOT_NAME)


def load_preset_file(path: Path | str, robot: str | None = None) -> GaitParams:
    """A preset from a file anywhere (``trotter plan --preset FILE``); with ``robot``, only
    one made for it."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise PresetError(f"preset file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PresetError(f"preset file {path}: cannot read it ({exc})") from None
    return parse_preset(text, f"preset file {path}", robot)


def load_preset_from(reference: str, robot: str | None = None) -> GaitParams:
    """A preset file if ``reference`` is one, else ``robot``'s saved preset of that name; a
    preset made for another robot than ``robot`` (None: the built-in one) is refused."""
    path = Path(reference)
    if path.is_file() or path.suffix == ".json" or "/" in reference:
        return load_preset_file(path, robot or DEFAULT_ROBOT_NAME)
    return load_preset(reference, robot)
