"""Every exception class of ``app`` has one root, ``app.core.errors.TrotterError``, and a user
mistake is a ``UserError``, while keeping the builtin base its callers catch.

The classes are found by importing every module under ``app`` in a fresh interpreter (so the
imports of the designer, MuJoCo and viser stay out of this test process) and keeping each
``Exception`` subclass that a module of ``app`` defines.
"""

from __future__ import annotations

import json
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest

from app.core.errors import HardwareError, TrotterError, UserError

REPO = Path(__file__).resolve().parents[2]
ROOT = "app.core.errors.TrotterError"
USER = "app.core.errors.UserError"
HARDWARE = "app.core.errors.HardwareError"

_COLLECT = """
import importlib, inspect, json, pkgutil, sys
import app

found = {}
for info in pkgutil.walk_packages(app.__path__, "app."):
    module = importlib.import_module(info.name)
    for value in vars(module).values():
        if (
            inspect.isclass(value)
            and issubclass(value, Exception)
            and value.__module__.split(".")[0] == "app"
        ):
            name = f"{value.__module__}.{value.__qualname__}"
            found[name] = [f"{c.__module__}.{c.__qualname__}" for c in value.__mro__]
print(json.dumps(found))
"""

# User mistakes that are not ValueErrors (every ValueError subclass is one by the rule below).
USER_MISTAKES_NOT_VALUE_ERRORS = ("app.cli.common.UserError",)
HARDWARE_FAILURES = ("app.servo.backends.BackendError",)

# The builtin base each class had before it was rooted: ``except ValueError`` (or
# ``RuntimeError``) in and around Trotter still catches it.
BUILTIN_BASES = {
    "app.model.errors.RobotModelError": ValueError,
    "app.model.robot_library.RobotLibraryError": ValueError,
    "app.model.servo_library.ServoLibraryError": ValueError,
    "app.model.urdf_tree.UrdfTreeError": ValueError,
    "app.model.urdf_tree.MalformedXmlError": ValueError,
    "app.planning.default_gait.DefaultGaitError": ValueError,
    "app.planning.drive_planner.DriveRefusedError": ValueError,
    "app.planning.presets.PresetError": ValueError,
    "app.robot_import.errors.RobotFolderError": ValueError,
    "app.robot_import.errors.RobotNameTakenError": ValueError,
    "app.robot_import.errors.RobotImportError": ValueError,
    "app.robot_import.errors.RobotBuildError": ValueError,
    "app.servo.calibration.CalibrationError": ValueError,
    "app.servo.calibration.PlanRefusedError": ValueError,
    "app.servo.protocols.ProtocolError": ValueError,
    "app.tuning.space.TuningError": ValueError,
    "app.tuning.tuner.TuningBusyError": ValueError,
    "app.physics.run.InfeasiblePlanError": ValueError,
    "app.physics.run.PhysicsUnstableError": RuntimeError,
    "app.physics.job.PhysicsProcessError": RuntimeError,
    "app.servo.backends.BackendError": RuntimeError,
    "app.servo.streamer.StreamError": RuntimeError,
    "app.tuning.workers.WorkerError": RuntimeError,
    "app.ui.request_hook.RequestGuardMissingError": RuntimeError,
    "app.ui.value_resend.ValueResendUnsupportedError": RuntimeError,
    "app.ui.viser_thread.ViserThreadNotFoundError": RuntimeError,
    "app.ui.urdf_internals.ViserUrdfUnsupportedError": RuntimeError,
    "app.api.request_body.RequestBodyUnsupportedError": RuntimeError,
}


@cache
def app_exceptions() -> dict[str, list[str]]:
    """Every Exception subclass defined in ``app``: its full name -> its MRO's full names."""
    done = subprocess.run(
        [sys.executable, "-c", _COLLECT], cwd=REPO, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    found: dict[str, list[str]] = json.loads(done.stdout.splitlines()[-1])
    return found


def test_the_walker_finds_the_exceptions_of_every_layer() -> None:
    found = app_exceptions()
    assert len(found) > 20, sorted(found)
    layers = {name.split(".")[1] for name in found}
    assert {"model", "planning", "robot_import", "servo", "physics", "tuning", "ui"} <= layers
    assert set(BUILTIN_BASES) <= set(found)


def test_every_exception_of_app_derives_from_trotter_error() -> None:
    unrooted = sorted(
        name for name, mro in app_exceptions().items() if ROOT not in mro and name != ROOT
    )
    assert not unrooted, f"derive these from app.core.errors.TrotterError: {unrooted}"


def test_every_value_error_of_app_is_a_user_error() -> None:
    found = app_exceptions()
    value_errors = {name for name, mro in found.items() if "builtins.ValueError" in mro}
    assert len(value_errors) > 10, sorted(value_errors)
    not_user = sorted(
        name
        for name in value_errors | set(USER_MISTAKES_NOT_VALUE_ERRORS)
        if USER not in found[name]
    )
    assert not not_user, f"user mistakes: derive these from app.core.errors.UserError: {not_user}"


def test_hardware_failures_are_hardware_errors_and_not_user_errors() -> None:
    found = app_exceptions()
    for name in HARDWARE_FAILURES:
        assert HARDWARE in found[name], name
        assert USER not in found[name], name
    assert not [name for name, mro in found.items() if USER in mro and HARDWARE in mro]


@pytest.mark.parametrize("name", sorted(BUILTIN_BASES))
def test_the_builtin_base_is_kept(name: str) -> None:
    builtin = BUILTIN_BASES[name]
    assert f"builtins.{builtin.__name__}" in app_exceptions()[name]


def test_the_roots() -> None:
    assert issubclass(UserError, TrotterError) and issubclass(HardwareError, TrotterError)
    assert not issubclass(UserError, ValueError)  # a class adds its builtin base itself
    assert issubclass(TrotterError, Exception)


def test_a_rooted_error_is_caught_by_its_root_and_its_builtin_base() -> None:
    from app.model.robot import RobotModelError
    from app.servo.backends import BackendError

    with pytest.raises(UserError):
        raise RobotModelError("robot.json: bad")
    with pytest.raises(ValueError, match=r"^robot\.json: bad$"):
        raise RobotModelError("robot.json: bad")
    with pytest.raises(HardwareError):
        raise BackendError("/dev/ttyUSB0: cannot open")
    with pytest.raises(RuntimeError):
        raise BackendError("/dev/ttyUSB0: cannot open")


@pytest.mark.parametrize(
    ("robot_json", "message"),
    [
        (None, "unknown robot"),  # the library's RobotLibraryError
        ('{"name": "bad", "urdf": "robot.urdf"}', "robot.urdf: cannot read the URDF"),  # model
    ],
)
def test_robot_show_reports_a_library_user_error_in_one_line(
    robot_json: str | None, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from app.cli import main

    target = "no-such-robot"
    if robot_json is not None:
        (tmp_path / "robot.json").write_text(robot_json)
        target = str(tmp_path)
    assert main(["robot", "show", target]) == 2
    out, err = capsys.readouterr()
    assert not out
    assert err.startswith("trotter robot: error: ") and message in err
    assert err.count("\n") == 1 and "Traceback" not in err
