"""A robot folder's contents, and writing it into the user's robot library atomically.

The files are written into a temporary folder next to the target and renamed into place, so
a failure leaves nothing behind and a reader never sees half a robot. An existing robot of the
same name is refused unless ``overwrite``; then the old folder is swapped out only once the new
one is complete, and put back if the swap fails.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from app.core.paths import user_robots_dir
from app.model.robot_files import ROBOT_FILE
from app.robot_import.errors import RobotFolderError, RobotNameTakenError
from app.robot_import.names import check_robot_name


def json_text(document: object) -> str:
    return json.dumps(document, indent=2, ensure_ascii=False) + "\n"


@dataclass(frozen=True)
class RobotFolder:
    """``files``: path inside the folder -> text, bytes, or a file to copy."""

    name: str
    files: Mapping[str, str | bytes | Path] = field(default_factory=dict)

    def text(self, path: str) -> str:
        value = self.files[path]
        if isinstance(value, Path):
            return value.read_text(encoding="utf-8")
        return value.decode("utf-8") if isinstance(value, bytes) else value

    def json(self, path: str) -> dict:
        return json.loads(self.text(path))

    def save(self, overwrite: bool = False, robots_dir: Path | None = None) -> Path:
        return save_robot_folder(self, overwrite=overwrite, robots_dir=robots_dir)


def builtin_names() -> set[str]:
    from app.model.robot_library import builtin_robot_names  # the library imports this module

    return builtin_robot_names()


def _check_paths(files: Mapping[str, object]) -> None:
    for path in files:
        parts = PurePosixPath(path).parts
        if not parts or path.startswith("/") or any(p in ("..", ".", "") for p in parts):
            raise RobotFolderError(f"robot folder: file path {path!r} is not inside the folder")
    if ROBOT_FILE not in files:
        raise RobotFolderError(f"robot folder: has no {ROBOT_FILE}")


def _write_files(folder: Path, files: Mapping[str, str | bytes | Path]) -> None:
    for path, value in files.items():
        target = folder.joinpath(*PurePosixPath(path).parts)
        target.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(value, Path):
            shutil.copyfile(value, target)
        else:
            data = value.encode("utf-8") if isinstance(value, str) else value
            with open(target, "wb") as handle:
                handle.write(data)
                handle.flush()
                os.fsync(handle.fileno())


def save_robot_folder(
    folder: RobotFolder, overwrite: bool = False, robots_dir: Path | None = None
) -> Path:
    """Write ``folder`` as ``<robots dir>/NAME/``; returns its path."""
    name = check_robot_name(folder.name)
    if name in builtin_names():
        raise RobotNameTakenError(f"robot name {name!r} is a built-in robot; choose another name")
    _check_paths(folder.files)
    robots = robots_dir or user_robots_dir()
    target = robots / name
    if target.exists() and not overwrite:
        raise RobotNameTakenError(
            f"robot {name!r} already exists ({target}); choose another name or overwrite it"
        )
    try:
        robots.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{name}.", suffix=".new", dir=robots))
    except OSError as exc:
        raise RobotFolderError(f"robot {name!r}: cannot write {robots} ({exc.strerror})") from None
    old: Path | None = None
    try:
        _write_files(staging, folder.files)
        if target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{name}.", suffix=".old", dir=robots))
            os.rmdir(old)
            os.rename(target, old)
        os.rename(staging, target)
    except OSError as exc:
        shutil.rmtree(staging, ignore_errors=True)
        if old is not None and not target.exists():
            os.rename(old, target)
        raise RobotFolderError(f"robot {name!r}: cannot write it ({exc.strerror or exc})") from None
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        if old is not None and not target.exists():
            os.rename(old, target)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return target
