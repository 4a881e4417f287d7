"""The servo library, the robot library (built-in + the user's) and writing robot folders."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from app.model.robot import DEFAULT_ROBOT_DIR, ServoSpec
from app.model.robot_library import RobotLibraryError, list_robots, resolve_robot
from app.model.servo_library import KGF_CM_TO_NM, ServoLibraryError, servo_library, servo_model
from app.robot_import import RobotFolder, RobotFolderError, import_urdf_text
from app.robot_import.builder import build_robot
from tests.support.urdf_samples import Sample

PAPER = (0.085, 0.07, 0.02, 0.02, 0.075, 0.075)


def test_servo_library_figures() -> None:
    library = servo_library()
    assert {"DS3218MG", "MG996R", "LX-16A", "SG90"} <= set(library)
    for key, model in library.items():
        assert model.stall_torque_nm == pytest.approx(
            model.stall_torque_kgf_cm * KGF_CM_TO_NM, rel=2e-3
        ), key
        assert {"full_torque_error_deg", "armature_kg_m2"} <= set(model.estimated), key
        assert "datasheet" in model.source.lower() or "specification" in model.source.lower()
        assert f"{model.voltage_v:g} V" in model.name
        assert 0 < model.seconds_per_60deg < 1 and 90 <= model.travel_deg <= 360
        assert isinstance(model.spec(), ServoSpec)
    assert library["SG90"].mass_g == 9.0
    assert library["LX-16A"].protocol == "lx16a" and library["LX-16A"].travel_deg == 240
    assert library["MG996R"].us_per_rad == pytest.approx(2000 / math.pi)


def test_ds3218mg_is_the_builtin_robots_servo() -> None:
    builtin = json.loads((DEFAULT_ROBOT_DIR / "robot.json").read_text())["servo"]
    assert servo_model("DS3218MG").robot_json() == builtin
    assert servo_model("ds3218mg").key == "DS3218MG"
    with pytest.raises(ServoLibraryError, match="unknown servo 'MG90'; known servos: "):
        servo_model("MG90")


def test_robot_library_lists_builtin_and_user_robots() -> None:
    assert [(r.name, r.builtin) for r in list_robots()] == [("little_quadruped", True)]
    build_robot("zeta", *PAPER).save()
    import_urdf_text(Sample().urdf(), name="alpha").save()
    assert [(r.name, r.builtin) for r in list_robots()] == [
        ("little_quadruped", True),
        ("alpha", False),
        ("zeta", False),
    ]
    assert resolve_robot("little_quadruped") == DEFAULT_ROBOT_DIR
    assert resolve_robot("alpha").name == "alpha"
    assert resolve_robot(str(resolve_robot("zeta"))) == resolve_robot("zeta")
    assert resolve_robot(str(resolve_robot("zeta") / "robot.json")) == resolve_robot("zeta")


def test_unknown_robots_are_one_line(tmp_path: Path) -> None:
    build_robot("mine", *PAPER).save()
    with pytest.raises(RobotLibraryError, match=r"^unknown robot 'spot'; known robots: "
                       r"little_quadruped, mine \(or give a robot folder path\)$"):  # fmt: skip
        resolve_robot("spot")
    with pytest.raises(RobotLibraryError, match="no such folder"):
        resolve_robot(str(tmp_path / "nowhere"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(RobotLibraryError, match=r"the folder has no robot\.json"):
        resolve_robot(str(tmp_path / "empty"))
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "robot.json").write_text("{")
    with pytest.raises(RobotLibraryError, match=r"cannot read its robot\.json"):
        resolve_robot(str(tmp_path / "broken"))


def test_saving_refuses_an_existing_robot_unless_overwrite(_isolated_data_dir: Path) -> None:
    first = build_robot("dup", *PAPER)
    path = first.save()
    assert path == _isolated_data_dir / "robots" / "dup"
    before = (path / "robot.urdf").read_text()
    with pytest.raises(RobotFolderError, match="robot 'dup' already exists"):
        build_robot("dup", 0.1, 0.07, 0.02, 0.02, 0.075, 0.075).save()
    assert (path / "robot.urdf").read_text() == before
    build_robot("dup", 0.1, 0.07, 0.02, 0.02, 0.075, 0.075).save(overwrite=True)
    assert (path / "robot.urdf").read_text() != before
    assert sorted(p.name for p in path.parent.iterdir()) == ["dup"]  # no temporary left


def test_a_failed_write_leaves_nothing_behind(tmp_path: Path, _isolated_data_dir: Path) -> None:
    good = build_robot("keep", *PAPER)
    good.save()
    broken = RobotFolder("keep", {**good.files, "meshes/extra.stl": tmp_path / "vanished.stl"})
    with pytest.raises(RobotFolderError, match="robot 'keep': cannot write it"):
        broken.save(overwrite=True)
    robots = _isolated_data_dir / "robots"
    assert sorted(p.name for p in robots.iterdir()) == ["keep"]
    assert not (robots / "keep" / "meshes" / "extra.stl").exists()
    assert (robots / "keep" / "robot.urdf").read_text() == good.text("robot.urdf")
    fresh = RobotFolder("new_one", {**good.files, "meshes/x.stl": tmp_path / "vanished.stl"})
    with pytest.raises(RobotFolderError):
        fresh.save()
    assert sorted(p.name for p in robots.iterdir()) == ["keep"]


def test_folder_names_and_paths_are_checked() -> None:
    with pytest.raises(RobotFolderError, match="'little_quadruped' is a built-in robot"):
        build_robot("little_quadruped", *PAPER).save()
    good = build_robot("ok", *PAPER)
    with pytest.raises(RobotFolderError, match="is not inside the folder"):
        RobotFolder("ok", {**good.files, "../escape.txt": "x"}).save()
    with pytest.raises(RobotFolderError, match=r"has no robot\.json"):
        RobotFolder("ok", {"robot.urdf": "x"}).save()
