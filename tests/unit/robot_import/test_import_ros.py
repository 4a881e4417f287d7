"""URDFs as they come from ROS packages: CHAMP and Unitree naming, a base facing -x, continuous
joints, xacro ``$(find …)`` includes and ``package://`` meshes across two packages (the file's
own, found by walking up to its ``package.xml``; another through ``ROS_PACKAGE_PATH`` or
``--package``), missing meshes and packages, placeholder inertias and the mass summary."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yourdfpy

from app.core.paths import user_robots_dir
from app.model.robot import LEGS, load_robot
from app.robot_import import RobotImportError, import_urdf
from app.robot_import.packages import PackagePaths, parse_package_flag
from tests.support.urdf_samples import Sample, write_package
from tests.unit.cli.test_plan import assert_one_line_user_error, run_main

OWN = "a1_description"
SENSORS = "hector_sensors_description"

# CHAMP's names (champ_description, its config/joints.yaml) for Unitree's.
_CHAMP_LEG = {"FL": "lf", "FR": "rf", "RL": "lh", "RR": "rh"}
_CHAMP_PART = {
    "hip_joint": "hip_joint",
    "thigh_joint": "upper_leg_joint",
    "calf_joint": "lower_leg_joint",
    "hip": "hip_link",
    "thigh": "upper_leg_link",
    "calf": "lower_leg_link",
    "foot": "foot_link",
    "foot_fixed": "foot_joint",
}
_UNITREE_NAME = re.compile(
    r"\b(FL|FR|RL|RR)_(hip_joint|thigh_joint|calf_joint|foot_fixed|hip|thigh|calf|foot)\b"
)


def champ(text: str) -> str:
    """A Unitree-style sample in CHAMP's names, ``trunk`` as ``base_link``."""
    text = _UNITREE_NAME.sub(lambda m: f"{_CHAMP_LEG[m[1]]}_{_CHAMP_PART[m[2]]}", text)
    return text.replace('"trunk"', '"base_link"')


def champ_map() -> dict[str, str]:
    legs = {"LF": "lf", "RF": "rf", "RH": "rh", "LH": "lh"}
    parts = {"hip": "hip_joint", "shoulder": "upper_leg_joint", "knee": "lower_leg_joint"}
    return {f"{leg}_{j}": f"{w}_{parts[j]}" for leg, w in legs.items() for j in parts}


def non_servo_warnings(result) -> list[str]:
    return [w for w in result.warnings if not w.startswith("servo map:")]


@pytest.fixture(autouse=True)
def _no_ros_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)


# --- naming and facing ---------------------------------------------------------------------------


@pytest.mark.parametrize("forward", ["+x", "-x"])
def test_champ_naming(tmp_path: Path, forward: str) -> None:
    sample = Sample(style="unitree", base_forward=forward, dummy_root=False)
    path = tmp_path / "champ.urdf"
    path.write_text(champ(sample.urdf()))
    result = import_urdf(path)
    assert result.joint_map == champ_map()
    assert (result.forward, result.forward_source, result.label_source) == (
        forward,
        "names",
        "names",
    )
    assert result.base_link == "base_link"
    for leg in LEGS:
        assert result.legs[leg].foot.link.endswith("_foot_link")
        np.testing.assert_allclose(result.legs[leg].foot_body_m, sample.foot_body_m(leg), atol=1e-9)
    assert non_servo_warnings(result) == []


def test_unitree_naming_facing_minus_x(tmp_path: Path) -> None:
    sample = Sample(style="unitree", base_forward="-x")
    path = tmp_path / "a1.urdf"
    path.write_text(sample.urdf())
    result = import_urdf(path)
    assert result.joint_map == sample.expected_map()
    assert result.forward == "-x" and result.base_link == "trunk"
    robot = load_robot(result.save())
    np.testing.assert_allclose(robot.base_rotation, np.diag([-1.0, -1.0, 1.0]), atol=1e-12)
    np.testing.assert_allclose(robot.hip_positions_m[0], [0.19, 0.05, 0.0], atol=1e-12)


# --- continuous joints ---------------------------------------------------------------------------


def _aliengo(sample: Sample) -> str:
    """Aliengo's thighs: continuous joints with effort and velocity but no lower/upper."""
    text = sample.urdf()
    for unitree in ("FL", "FR", "RL", "RR"):
        text = re.sub(
            rf'(<joint name="{unitree}_thigh_joint") type="revolute"(.*?)<limit lower="[^"]*" '
            r'upper="[^"]*"',
            r'\1 type="continuous"\2<limit',
            text,
        )
    return text


@pytest.mark.parametrize(("servo", "travel_deg"), [("DS3218MG", 270.0), ("LX-16A", 240.0)])
def test_continuous_leg_joints_get_the_servo_travel(
    tmp_path: Path, servo: str, travel_deg: float
) -> None:
    path = tmp_path / "aliengo.urdf"
    path.write_text(_aliengo(Sample(style="unitree")))
    assert path.read_text().count('type="continuous"') == 4
    result = import_urdf(path, servo=servo)
    half = math.radians(travel_deg) / 2
    for leg in LEGS:
        limits = result.joint_limits[f"{leg}_shoulder"]
        assert limits["lower_rad"] == pytest.approx(-half)
        assert limits["upper_rad"] == pytest.approx(half)
        assert limits["effort_nm"] == 20.0  # the URDF's own effort is kept
        assert result.joint_limits[f"{leg}_knee"]["upper_rad"] == -0.8  # others untouched
    limited = [w for w in result.warnings if "continuous (a full turn) without limits" in w]
    assert len(limited) == 4
    assert f"limited to the {servo}'s {travel_deg:.0f}° travel centred on its zero" in limited[0]
    assert not [w for w in result.warnings if "continuous with limits" in w]
    folder = result.save()
    urdf = yourdfpy.URDF.load(str(folder / "robot.urdf"), load_meshes=False)
    thigh = urdf.joint_map["FL_thigh_joint"]
    assert thigh.type == "revolute"
    assert thigh.limit.lower == pytest.approx(-half) and thigh.limit.upper == pytest.approx(half)
    robot = load_robot(folder)
    np.testing.assert_allclose(robot.joint_upper_rad[:, 1], half, atol=1e-9)
    # The servo map's middle pulse is at the joint's zero, its ends at the limits.
    servo_map = json.loads((folder / "servo_map.json").read_text())["joints"]["LF_shoulder"]
    assert servo_map["neutral_us"] == pytest.approx(1500.0)
    assert servo_map["neutral_us"] + servo_map["us_per_rad"] * half == pytest.approx(2500.0)


def test_a_continuous_joint_with_limits_keeps_them(tmp_path: Path) -> None:
    text = (
        Sample(style="unitree")
        .urdf()
        .replace(
            '<joint name="FL_calf_joint" type="revolute"',
            '<joint name="FL_calf_joint" type="continuous"',
        )
    )
    path = tmp_path / "c.urdf"
    path.write_text(text)
    result = import_urdf(path)
    assert result.joint_limits["LF_knee"]["lower_rad"] == -2.7
    assert "joint FL_calf_joint: continuous with limits; written as revolute" in result.warnings


# --- packages: xacro $(find …) and package:// across two packages ------------------------------

SENSOR_XACRO = f"""<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="imu_sensor" params="parent">
    <joint name="imu_joint" type="fixed">
      <parent link="${{parent}}"/><child link="imu_link"/><origin xyz="0 0 0.05"/>
    </joint>
    <link name="imu_link">
      <visual><geometry><mesh filename="package://{SENSORS}/meshes/imu.stl"/></geometry></visual>
    </link>
  </xacro:macro>
</robot>
"""

CONST_XACRO = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="imu_parent" value="trunk"/>
</robot>
"""


def ros_workspace(tmp_path: Path, sensor_meshes: bool = True) -> tuple[Path, Path]:
    """An A1-like xacro in its own package (ws/src/<OWN>/xacro/robot.xacro, meshes through
    ``package://<OWN>``) that includes a file of its own package and a sensor macro of another
    package installed far from it (opt/ros/share/<SENSORS>); returns (xacro file, share dir)."""
    sample = Sample(style="unitree", meshes="package", package=OWN)
    src = tmp_path / "ws" / "src"
    write_package(src, sample)
    own = src / OWN
    (own / "xacro").mkdir()
    (own / "xacro" / "const.xacro").write_text(CONST_XACRO)
    share = tmp_path / "opt" / "ros" / "share"
    sensors = share / SENSORS
    (sensors / "urdf").mkdir(parents=True)
    (sensors / "meshes").mkdir()
    (sensors / "package.xml").write_text(
        f"<package format='3'><name>{SENSORS}</name><version>0.5.0</version></package>"
    )
    (sensors / "urdf" / "imu.urdf.xacro").write_text(SENSOR_XACRO)
    if sensor_meshes:
        trimesh.creation.box(extents=(0.02, 0.02, 0.01)).export(sensors / "meshes" / "imu.stl")
    text = sample.urdf().replace(
        '<robot name="sample_dog">',
        '<robot name="a1" xmlns:xacro="http://www.ros.org/wiki/xacro">'
        f'<xacro:include filename="$(find {OWN})/xacro/const.xacro"/>'
        f'<xacro:include filename="$(find {SENSORS})/urdf/imu.urdf.xacro"/>'
        '<xacro:imu_sensor parent="${imu_parent}"/>',
    )
    path = own / "xacro" / "robot.xacro"
    path.write_text(text)
    return path, share


def _assert_imported_with_both_packages(result) -> None:
    assert result.name == "a1"
    assert result.joint_map == Sample(style="unitree").expected_map()
    meshes = sorted(p for p in result.folder.files if p.startswith("meshes/"))
    assert meshes == [
        "meshes/hip.stl",
        "meshes/imu.stl",
        "meshes/shank.stl",
        "meshes/thigh.stl",
        "meshes/trunk.stl",
    ]
    assert "package://" not in result.urdf_text
    assert non_servo_warnings(result) == []


def test_a_package_not_found_is_refused_naming_it_and_the_flag(tmp_path: Path) -> None:
    path, _ = ros_workspace(tmp_path)
    with pytest.raises(RobotImportError) as caught:
        import_urdf(path)
    message = str(caught.value)
    assert "\n" not in message
    assert message == (
        f"robot.xacro: xacro: package '{SENSORS}' not found (not given with --package, not "
        f"above the file, not on ROS_PACKAGE_PATH): give --package {SENSORS}=DIR"
    )


def test_xacro_packages_through_ros_package_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path, share = ros_workspace(tmp_path)
    monkeypatch.setenv("ROS_PACKAGE_PATH", f"{tmp_path / 'nowhere'}:{share}")
    _assert_imported_with_both_packages(import_urdf(path))


def test_xacro_packages_through_the_package_flag(tmp_path: Path) -> None:
    path, share = ros_workspace(tmp_path)
    result = import_urdf(path, packages={SENSORS: share / SENSORS})
    _assert_imported_with_both_packages(result)
    urdf = yourdfpy.URDF.load(str(result.save() / "robot.urdf"), load_meshes=True)
    assert urdf.link_map["imu_link"].visuals[0].geometry.mesh.filename == "meshes/imu.stl"


def test_the_package_flag_comes_before_ros_package_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two copies of the sensor package: the one given with --package wins."""
    path, share = ros_workspace(tmp_path)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(share))
    mine = tmp_path / "mine" / SENSORS
    (mine / "urdf").mkdir(parents=True)
    (mine / "meshes").mkdir()
    (mine / "urdf" / "imu.urdf.xacro").write_text(SENSOR_XACRO.replace("0 0 0.05", "0 0 0.07"))
    trimesh.creation.box(extents=(0.03, 0.03, 0.03)).export(mine / "meshes" / "imu.stl")
    result = import_urdf(path, packages={SENSORS: mine})  # no package.xml needed there
    urdf = yourdfpy.URDF.load(str(result.save() / "robot.urdf"), load_meshes=False)
    assert urdf.joint_map["imu_joint"].origin[2, 3] == pytest.approx(0.07)
    copied = result.folder.files["meshes/imu.stl"]
    assert isinstance(copied, Path) and copied.parent.parent == mine.resolve()


def test_package_meshes_of_a_plain_urdf(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """package:// in a URDF (no xacro): its own package by walking up (the folder is not named
    after the package), another through ROS_PACKAGE_PATH or --package, or refused."""
    sample = Sample(style="unitree", meshes="package", package=OWN)
    checkout = tmp_path / "git" / "unitree_ros" / "robots"
    write_package(checkout, sample)
    (checkout / OWN).rename(checkout / "a1_git_checkout")
    share = tmp_path / "opt" / "ros" / "share"
    (share / SENSORS / "meshes").mkdir(parents=True)
    (share / SENSORS / "package.xml").write_text(f"<package><name>{SENSORS}</name></package>")
    trimesh.creation.box(extents=(0.02, 0.02, 0.01)).export(share / SENSORS / "meshes/imu.stl")
    imu = (
        '<joint name="imu_joint" type="fixed"><parent link="trunk"/><child link="imu_link"/>'
        '</joint><link name="imu_link"><visual><geometry>'
        f'<mesh filename="package://{SENSORS}/meshes/imu.stl"/></geometry></visual></link>'
    )
    path = checkout / "a1_git_checkout" / "urdf" / "a1.urdf"
    path.parent.mkdir()
    path.write_text(sample.with_(extra=imu).urdf())

    with pytest.raises(RobotImportError, match=rf"^a1.urdf: package '{SENSORS}' not found .*"
                       rf"give --package {SENSORS}=DIR$"):  # fmt: skip
        import_urdf(path)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(share))
    through_env = import_urdf(path)
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    through_flag = import_urdf(path, packages={SENSORS: str(share / SENSORS)})
    for result in (through_env, through_flag):
        meshes = sorted(p for p in result.folder.files if p.startswith("meshes/"))
        assert len(meshes) == 5 and "meshes/imu.stl" in meshes
        assert non_servo_warnings(result) == []
    # An empty folder for the package: its meshes become stand-ins, with warnings.
    empty = tmp_path / "empty"
    empty.mkdir()
    result = import_urdf(path, packages={SENSORS: empty})
    assert any(
        w.startswith(f"link imu_link: visual mesh 'package://{SENSORS}/meshes/imu.stl' not found")
        for w in result.warnings
    )


def test_missing_meshes_in_a_found_package_become_stand_ins(tmp_path: Path) -> None:
    path, share = ros_workspace(tmp_path, sensor_meshes=False)
    for mesh in (path.parents[1] / "meshes").glob("t*.stl"):  # trunk and thigh
        mesh.unlink()
    result = import_urdf(path, packages={SENSORS: share / SENSORS})
    warnings = non_servo_warnings(result)
    assert f"link trunk: visual mesh 'package://{OWN}/meshes/trunk.stl' not found; drawn as its " \
        "collision shape" in warnings  # fmt: skip
    assert any(w.startswith(f"link imu_link: visual mesh 'package://{SENSORS}/meshes/imu.stl' "
                            "not found; replaced by a") for w in warnings)  # fmt: skip
    assert len([w for w in warnings if "thigh.stl' not found" in w]) == 4
    meshes = sorted(p for p in result.folder.files if p.startswith("meshes/"))
    assert meshes == ["meshes/hip.stl", "meshes/shank.stl"]
    load_robot(result.save())


@pytest.mark.parametrize(
    ("flag", "needle"),
    [
        ("hector_sensors_description", "use NAME=DIR"),
        ("=/tmp", "use NAME=DIR"),
        ("bad name=/tmp", "is not a package name"),
        ("pkg=/no/such/folder/anywhere", "no such folder"),
    ],
)
def test_bad_package_flags(flag: str, needle: str) -> None:
    with pytest.raises(RobotImportError, match=re.escape(needle)):
        parse_package_flag(flag)


def test_package_paths_read_ros_package_path(tmp_path: Path) -> None:
    paths = PackagePaths.from_environment({"a": tmp_path}, {"ROS_PACKAGE_PATH": "/x:/y::"})
    assert paths.ros_package_path == (Path("/x"), Path("/y"))
    assert paths.given == (("a", tmp_path.resolve()),)


# --- the command line ----------------------------------------------------------------------------


def test_cli_import_with_packages(capsys, tmp_path: Path) -> None:
    path, share = ros_workspace(tmp_path)
    code, _, err = run_main(capsys, "robot", "import", str(path))
    assert_one_line_user_error(code, err, f"package '{SENSORS}' not found", f"--package {SENSORS}=")
    assert not (user_robots_dir() / "a1").exists()
    for flag, needle in (
        (SENSORS, "use NAME=DIR"),
        (f"{SENSORS}={tmp_path / 'missing'}", "no such folder"),
    ):
        code, _, err = run_main(capsys, "robot", "import", str(path), "--package", flag)
        assert_one_line_user_error(code, err, "--package", needle)
    code, _, err = run_main(
        capsys, "robot", "import", str(path), "--package", f"{SENSORS}={share / SENSORS}",
        "--package", f"{SENSORS}={tmp_path}",
    )  # fmt: skip
    assert_one_line_user_error(code, err, f"--package {SENSORS}: given twice")
    assert not (user_robots_dir() / "a1").exists()
    code, out, err = run_main(
        capsys, "robot", "import", str(path), "--package", f"{SENSORS}={share / SENSORS}"
    )
    assert code == 0, err
    assert "imported robot.xacro as robot a1" in out
    assert (user_robots_dir() / "a1" / "meshes" / "imu.stl").is_file()


# --- masses --------------------------------------------------------------------------------------


def test_mass_summary_with_placeholder_inertias(tmp_path: Path) -> None:
    path = tmp_path / "p.urdf"
    path.write_text(Sample(inertia="placeholder").urdf())
    result = import_urdf(path)
    assert result.mass_kg == pytest.approx(4.0 + 4 * (0.6 + 0.9 + 0.2))
    assert result.estimated_mass_kg == 0.0  # only the inertias were estimated
    assert result.mass_summary() == (
        "10.800 kg, of which 0.000 kg (0 %) estimated (links without a mass); 12 link "
        "inertia(s) estimated"
    )


def test_mass_summary_with_missing_masses(tmp_path: Path, capsys) -> None:
    path = tmp_path / "m.urdf"
    path.write_text(Sample(inertia="missing_mass").urdf())
    result = import_urdf(path)
    folder = result.save()
    urdf = yourdfpy.URDF.load(str(folder / "robot.urdf"), load_meshes=False)
    written = {link.name: link.inertial.mass for link in urdf.robot.links if link.inertial}
    estimated = [f"{leg}_{part}" for leg in ("FL", "FR", "RL", "RR") for part in ("thigh", "calf")]
    guessed = sum(written[n] for n in estimated)
    assert result.estimated_mass_kg == pytest.approx(guessed)
    assert result.mass_kg == pytest.approx(sum(written.values()))
    assert result.mass_kg == pytest.approx(4.0 + 4 * 0.6 + guessed)
    share = round(100 * guessed / result.mass_kg)
    assert f"of which {guessed:.3f} kg ({share} %) estimated" in result.mass_summary()
    report = json.loads((folder / "import_report.json").read_text())
    assert report["estimated_mass_kg"] == pytest.approx(guessed)
    code, out, _ = run_main(capsys, "robot", "show", folder.name)
    assert code == 0
    assert f"mass: {result.mass_kg:.3f} kg, of which {guessed:.3f} kg ({share} %)" in out
