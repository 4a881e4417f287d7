"""Building a paper-layout robot from its dimensions: the built-in robot's numbers give its
geometry and meshes; other numbers give a folder that imports and loads; bad numbers are
refused in one line."""

from __future__ import annotations

import io
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from app.model.robot import DEFAULT_ROBOT_DIR, LEGS
from app.model.servo_library import servo_model
from app.robot_import import RobotBuildError, import_urdf
from app.robot_import.builder import LinkMasses, build_robot
from app.robot_import.inertia import inertia_problem
from app.servo.calibration import load_servo_map

PAPER = {"b_m": 0.085, "w_m": 0.07, "h_m": 0.02, "l1_m": 0.02, "l2_m": 0.075, "l3_m": 0.075}
BUILTIN_URDF = DEFAULT_ROBOT_DIR / "little_quadruped.urdf"


def _urdf(folder: Path) -> yourdfpy.URDF:
    return yourdfpy.URDF.load(str(folder / "robot.urdf"), load_meshes=False)


def test_the_papers_numbers_give_the_builtin_geometry_and_meshes() -> None:
    folder = build_robot("paper_again", **PAPER)
    built = yourdfpy.URDF.load(io.BytesIO(folder.files["robot.urdf"].encode()), load_meshes=False)
    builtin = yourdfpy.URDF.load(str(BUILTIN_URDF), load_meshes=False)
    assert sorted(built.joint_map) == sorted(builtin.joint_map)
    for name, joint in builtin.joint_map.items():
        other = built.joint_map[name]
        assert (other.type, other.parent, other.child) == (joint.type, joint.parent, joint.child)
        np.testing.assert_allclose(other.origin, joint.origin, atol=1e-12)
        if joint.type == "revolute":
            np.testing.assert_allclose(other.axis, joint.axis)
            assert (other.limit.lower, other.limit.upper) == (joint.limit.lower, joint.limit.upper)
            assert other.limit.effort == joint.limit.effort
            assert other.limit.velocity == pytest.approx(joint.limit.velocity, abs=1e-3)
    for name, link in builtin.link_map.items():
        assert built.link_map[name].inertial.mass == pytest.approx(link.inertial.mass)
        ours = np.linalg.eigvalsh(built.link_map[name].inertial.inertia)
        theirs = np.linalg.eigvalsh(link.inertial.inertia)
        assert np.all(ours < 3 * theirs) and np.all(ours > theirs / 3), name
    for stem in ("body", "hip_left", "hip_right", "thigh", "shank", "foot"):
        assert (
            folder.files[f"meshes/{stem}.stl"]
            == (DEFAULT_ROBOT_DIR / "meshes" / f"{stem}.stl").read_bytes()
        )
    builtin_servo = json.loads((DEFAULT_ROBOT_DIR / "robot.json").read_text())
    assert folder.json("robot.json")["servo"] == builtin_servo["servo"]


def test_a_built_robot_saves_imports_and_loads(tmp_path: Path) -> None:
    folder = build_robot("long_dog", 0.15, 0.06, 0.0, 0.03, 0.12, 0.14, servo="MG996R", mass_kg=2.0)
    path = folder.save()
    urdf = _urdf(path)
    assert urdf.scene is not None
    masses = [link.inertial.mass for link in urdf.robot.links]
    assert sum(masses) == pytest.approx(2.0)
    for link in urdf.robot.links:
        assert inertia_problem(link.inertial.mass, link.inertial.inertia, None) is None
    np.testing.assert_allclose(urdf.joint_map["RH_hip"].origin[:3, 3], [-0.15, -0.06, 0.0])
    assert urdf.joint_map["LF_knee"].limit.lower == pytest.approx(-math.pi / 2)  # MG996R: 180°
    servo_map = load_servo_map(path / "servo_map.json")
    assert servo_map.joints["LF_knee"].us_per_rad == pytest.approx(2000 / math.pi)
    result = import_urdf(path / "robot.urdf", name="long_dog_copy")
    assert result.joint_map == folder.json("robot.json")["joint_map"]
    # The built robot plans the paper's foot point, the lowest point of its foot sphere at the
    # zero pose; the import takes the sphere as the foot (its centre, its radius).
    for leg, built in folder.json("robot.json")["feet"].items():
        foot = result.feet[leg]
        assert foot["link"] == built["link"] and foot["radius_m"] == pytest.approx(0.009)
        lowest = np.array(foot["xyz_m"]) - [0.0, 0.0, foot["radius_m"]]
        np.testing.assert_allclose(lowest, built["xyz_m"], atol=1e-12)
    assert [w for w in result.warnings if not w.startswith("servo map")] == []
    for leg in LEGS:
        assert result.legs[leg].link_lengths_m == pytest.approx((0.03, 0.12, 0.14))
    assert all((path / f"meshes/{s}.stl").is_file() for s in ("body", "thigh", "shank"))


def test_default_masses_follow_the_servo() -> None:
    ds = LinkMasses.for_servo(servo_model("DS3218MG"))
    assert ds.total_kg == pytest.approx(1.36)
    sg = LinkMasses.for_servo(servo_model("SG90"))
    assert sg.hip_kg == pytest.approx(0.024) and sg.total_kg < ds.total_kg
    assert sg.scaled_to(2.0).total_kg == pytest.approx(2.0)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"b_m": 0.01}, "b_m: 0.01 m is outside 0.03-1 m (half the distance between the front"),
        ({"l2_m": -0.1}, "l2_m: -0.1 m is outside 0.02-1 m"),
        ({"w_m": float("nan")}, "w_m must be a number"),
        ({"h_m": "tall"}, "h_m must be a number"),
        ({"mass_kg": 0.0}, "mass_kg: 0 kg is outside 0.01-100 kg"),
        ({"servo": "XL-320"}, "unknown servo 'XL-320'; known servos: DS3218MG, MG996R"),
        ({"limits_rad": {"knee": (1.0, -1.0)}}, "knee limits: lower 1 rad is not below upper -1"),
        ({"limits_rad": {"ankle": (-1.0, 1.0)}}, "limits: 'ankle' is not one of hip, shoulder"),
        (
            {"limits_rad": {"knee": (-2.0, 2.0)}, "servo": "SG90"},
            "knee limits span 229°, more than the SG90's 180° travel",
        ),
        ({"name": "../evil"}, "robot name '../evil'"),
    ],
)
def test_bad_dimensions_are_refused_in_one_line(changes: dict, message: str) -> None:
    arguments = {"name": "bad", **PAPER, **changes}
    with pytest.raises(ValueError, match=re.escape(message)) as caught:
        build_robot(**arguments)
    assert "\n" not in str(caught.value)
    if "name" not in changes:
        assert isinstance(caught.value, RobotBuildError)
