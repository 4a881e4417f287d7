"""Importing synthetic URDFs in the styles of real robots: labels, forward, joint map, feet,
meshes, inertias and warnings; the written folder loads in yourdfpy at the same geometry."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from app.model.robot import LEGS
from app.robot_import import ImportResult, RobotImportError, import_urdf
from app.robot_import.inertia import inertia_problem
from app.servo.calibration import load_servo_map
from tests.support.urdf_samples import (
    FOOT_STYLE,
    XACRO_FOOT,
    XACRO_LEGS,
    Sample,
    link_names,
    write_package,
)

BUILTIN_URDF = Path(__file__).parents[3] / "assets/robots/little_quadruped/little_quadruped.urdf"


def write_sample(folder: Path, sample: Sample) -> Path:
    path = folder / "description" / "urdf" / f"{sample.robot}.urdf"
    path.parent.mkdir(parents=True, exist_ok=True)
    if sample.meshes == "package":
        write_package(folder / "description", sample)
    path.write_text(sample.urdf())
    return path


def imported(tmp_path: Path, sample: Sample, **kwargs) -> ImportResult:
    return import_urdf(write_sample(tmp_path, sample), **kwargs)


def non_servo_warnings(result: ImportResult) -> list[str]:
    return [w for w in result.warnings if not w.startswith("servo map:")]


def loaded(folder: Path) -> yourdfpy.URDF:
    return yourdfpy.URDF.load(str(folder / "robot.urdf"), load_meshes=False)


def assert_feet_match_yourdfpy(result: ImportResult, folder: Path) -> None:
    """Trotter's foot contact point (the sphere's lowest point), through yourdfpy's FK of the
    written URDF at the zero pose."""
    urdf = loaded(folder)
    rotation = np.array(result.base_rotation)
    for leg in LEGS:
        report = result.legs[leg]
        T = urdf.get_transform(report.foot.link, result.base_link)
        foot_base = T[:3, :3] @ np.array(report.foot.xyz_m) + T[:3, 3]
        foot_base[2] -= report.foot.sphere_radius_m
        np.testing.assert_allclose(rotation @ foot_base, report.foot_body_m, atol=1e-9)


STYLES = [
    Sample(style="unitree"),
    Sample(style="spotmicro"),
    Sample(style="anymal"),
]


@pytest.mark.parametrize("sample", STYLES, ids=lambda s: s.style)
def test_naming_styles_are_labelled_from_the_names(tmp_path: Path, sample: Sample) -> None:
    result = imported(tmp_path, sample)
    assert result.joint_map == sample.expected_map()
    assert (result.forward, result.forward_source, result.label_source) == ("+x", "names", "names")
    assert result.base_link == sample.base_link
    for leg in LEGS:
        report = result.legs[leg]
        assert report.foot.link == sample.expected_foot_link(leg)
        assert report.foot.source == FOOT_STYLE[sample.style]
        np.testing.assert_allclose(report.foot_body_m, sample.foot_body_m(leg), atol=1e-9)
        np.testing.assert_allclose(
            report.link_lengths_m[1:], [sample.l2_m, np.hypot(sample.l3_m, 0)], atol=0.03
        )
    assert result.robot_json()["feet"] == result.feet
    folder = result.save()
    assert_feet_match_yourdfpy(result, folder)


def test_unitree_style_details(tmp_path: Path) -> None:
    sample = Sample(style="unitree")
    result = imported(tmp_path, sample)
    assert result.legs["LF"].foot.xyz_m == (0.0, 0.0, 0.0)  # the foot sphere's centre
    assert result.legs["LF"].foot.sphere_radius_m == 0.02
    assert result.legs["LF"].hip_xyz_m == (0.19, 0.05, 0.0)
    assert result.legs["RH"].hip_xyz_m == (-0.19, -0.05, 0.0)
    assert result.joint_limits["LF_knee"]["upper_rad"] == -0.8  # bends only to negative angles
    assert result.mass_kg == pytest.approx(4.0 + 4 * (0.6 + 0.9 + 0.2))
    assert non_servo_warnings(result) == []
    assert result.estimated_links == ()


def test_spotmicro_toe_gets_a_contact_sphere(tmp_path: Path) -> None:
    result = imported(tmp_path, Sample(style="spotmicro"))
    added = [w for w in result.warnings if "collision sphere at the foot" in w]
    assert len(added) == 4 and "front_left_toe_link" in added[0]
    folder = result.save()
    urdf = loaded(folder)
    toe = urdf.link_map["front_left_toe_link"]
    spheres = [c.geometry.sphere for c in toe.collisions if c.geometry.sphere is not None]
    assert len(spheres) == 1
    lowest = toe.collisions[0].origin[2, 3] - spheres[0].radius
    assert lowest == pytest.approx(0.0)  # its lowest point is the foot point


def test_numbered_legs_are_labelled_from_the_positions(tmp_path: Path) -> None:
    result = imported(tmp_path, Sample(style="numbered"))
    assert result.label_source == "positions"
    assert result.forward_source == "assumed"
    assert result.joint_map == Sample(style="numbered").expected_map()
    assert any("do not tell which way the robot faces" in w for w in result.warnings)


@pytest.mark.parametrize("forward", ["-x", "+y", "-y"])
def test_base_frame_facing_another_axis(tmp_path: Path, forward: str) -> None:
    sample = Sample(style="anymal", base_forward=forward)
    result = imported(tmp_path, sample)
    assert result.forward == forward
    assert result.joint_map == sample.expected_map()
    rotation = np.array(result.base_rotation)
    np.testing.assert_allclose(rotation @ sample.to_base, np.eye(3), atol=1e-12)
    for leg in LEGS:
        np.testing.assert_allclose(result.legs[leg].foot_body_m, sample.foot_body_m(leg), atol=1e-9)
    assert result.legs["LF"].hip_xyz_m[:2] == pytest.approx((0.19, 0.05))
    assert_feet_match_yourdfpy(result, result.save())


def test_flipped_axes_on_one_side(tmp_path: Path) -> None:
    sample = Sample(flip_right_axes=True)
    result = imported(tmp_path, sample)
    assert result.joint_map == sample.expected_map()
    assert result.joint_limits["RF_knee"] == {
        "lower_rad": 0.8,
        "upper_rad": 2.7,
        "velocity_rad_s": 20.0,
        "effort_nm": 20.0,
    }
    urdf = loaded(result.save())
    np.testing.assert_allclose(urdf.joint_map["FR_hip_joint"].axis, [-1, 0, 0])
    np.testing.assert_allclose(urdf.joint_map["FL_hip_joint"].axis, [1, 0, 0])


def test_knees_bent_at_zero(tmp_path: Path) -> None:
    sample = Sample(style="spotmicro", knee_bend_rad=0.6)
    result = imported(tmp_path, sample)
    for leg in LEGS:
        np.testing.assert_allclose(result.legs[leg].foot_body_m, sample.foot_body_m(leg), atol=1e-9)
    assert result.legs["LF"].foot_body_m[0] < 0.19 - 0.1  # the foot is well behind the hip
    assert_feet_match_yourdfpy(result, result.save())


def test_missing_meshes_are_replaced(tmp_path: Path) -> None:
    result = imported(tmp_path, Sample(meshes="missing"))
    warnings = non_servo_warnings(result)
    assert (
        "link trunk: visual mesh '../meshes/does_not_exist_trunk.dae' not found; drawn as its "
        "collision shape" in warnings
    )
    stand_ins = [w for w in warnings if "replaced by a cylinder" in w]
    assert len(stand_ins) == 12 and stand_ins[0].startswith("link FL_hip: visual mesh")
    assert "does_not_exist" not in result.urdf_text.split("-->", 2)[-1].split("<!--")[0]
    assert not [p for p in result.folder.files if p.startswith("meshes/")]
    urdf = loaded(result.save())
    trunk = urdf.link_map["trunk"].visuals[0].geometry
    assert trunk.box is not None and trunk.mesh is None
    thigh = urdf.link_map["FL_thigh"].visuals[0]
    assert thigh.geometry.cylinder.length == pytest.approx(0.2)  # thigh joint to knee joint
    np.testing.assert_allclose(thigh.origin[:3, 3], [0, 0, -0.1], atol=1e-9)


def test_package_meshes_are_copied_into_the_folder(tmp_path: Path) -> None:
    result = imported(tmp_path, Sample(meshes="package"))
    assert non_servo_warnings(result) == []
    meshes = sorted(p for p in result.folder.files if p.startswith("meshes/"))
    assert meshes == ["meshes/hip.stl", "meshes/shank.stl", "meshes/thigh.stl", "meshes/trunk.stl"]
    assert "package://" not in result.urdf_text
    folder = result.save()
    urdf = yourdfpy.URDF.load(str(folder / "robot.urdf"), load_meshes=True)
    assert urdf.scene is not None and len(urdf.scene.geometry) == 13
    # Nothing outside the folder is named any more.
    for filename in [v.geometry.mesh.filename for link in urdf.robot.links for v in link.visuals]:
        assert (folder / filename).is_file()


def test_placeholder_inertias_are_estimated(tmp_path: Path) -> None:
    result = imported(tmp_path, Sample(inertia="placeholder"))
    warnings = non_servo_warnings(result)
    assert any(w.startswith("link FL_hip: an inertia too large for 0.6 kg") for w in warnings)
    assert any(
        w.startswith("link FL_thigh: an inertia that is not positive definite") for w in warnings
    )
    assert any(
        w.startswith("link FL_calf: principal moments that break the triangle inequality")
        for w in warnings
    )
    assert len(result.estimated_links) == 12
    urdf = loaded(result.save())
    for name in result.estimated_links:
        inertial = urdf.link_map[name].inertial
        assert inertia_problem(inertial.mass, inertial.inertia, None) is None
        assert inertial.inertia.max() < 0.1
    assert urdf.link_map["FL_hip"].inertial.mass == 0.6  # the URDF's mass is kept
    assert result.mass_kg == pytest.approx(4.0 + 4 * (0.6 + 0.9 + 0.2))


def test_missing_masses_are_estimated(tmp_path: Path) -> None:
    result = imported(tmp_path, Sample(inertia="missing_mass"))
    assert sorted(result.estimated_links) == sorted(
        n for leg in LEGS for n in link_names("unitree", leg)[1:3]
    )
    assert any("no mass: estimated" in w and "1000 kg/m³" in w for w in result.warnings)
    urdf = loaded(result.save())
    thigh = urdf.link_map["FL_thigh"].inertial
    assert 0.05 < thigh.mass < 2.0
    assert inertia_problem(thigh.mass, thigh.inertia, None) is None
    assert result.mass_kg > 4.0 + 4 * 0.6 + 8 * 0.05


def test_xacro_with_a_leg_macro_and_an_include(tmp_path: Path) -> None:
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "foot.xacro").write_text(XACRO_FOOT)
    path = tmp_path / "dog.urdf.xacro"
    path.write_text(XACRO_LEGS)
    result = import_urdf(path)
    assert result.name == "xacro_dog"
    assert result.joint_map["LH_knee"] == "RL_calf_joint"
    assert result.joint_map["RF_shoulder"] == "FR_thigh_joint"
    assert result.feet["LF"] == {"link": "FL_foot", "xyz_m": [0.0, 0.0, 0.0], "radius_m": 0.015}
    np.testing.assert_allclose(result.legs["RH"].hip_xyz_m, [-0.15, -0.06, 0.0])
    np.testing.assert_allclose(result.legs["RH"].foot_body_m, [-0.15, -0.09, -0.265])
    assert non_servo_warnings(result) == []


def test_the_builtin_robot_imports_as_itself(tmp_path: Path) -> None:
    result = import_urdf(BUILTIN_URDF, name="paper_copy")
    assert result.joint_map == {
        f"{leg}_{j}": f"{leg}_{j}" for leg in LEGS for j in ("hip", "shoulder", "knee")
    }
    # The built-in foot sphere (9 mm, its lowest point the foot frame) is the foot.
    assert result.feet["LF"] == {"link": "LF_foot", "xyz_m": [0.0, 0.0, 0.009], "radius_m": 0.009}
    assert result.legs["LF"].link_lengths_m == (0.02, 0.075, 0.075)
    assert result.mass_kg == pytest.approx(1.36)
    assert result.warnings == ()
    meshes = sorted(p for p in result.folder.files if p.startswith("meshes/"))
    assert len(meshes) == 6


def test_forward_override_relabels_from_positions(tmp_path: Path) -> None:
    sample = Sample(style="unitree")
    result = imported(tmp_path, sample, forward="-x")
    assert result.forward == "-x" and result.forward_source == "given"
    assert result.label_source == "positions"
    # Facing -x, the hind-right leg (RR) is now the front-left one.
    assert result.joint_map["LF_hip"] == "RR_hip_joint"
    assert any("do not fit the hip positions facing -x" in w for w in result.warnings)


def test_a_joint_map_overrides_the_guess(tmp_path: Path) -> None:
    sample = Sample(style="numbered")
    mapping = {
        f"{leg}_{role}": f"{label}_{j}"
        for leg, label in zip(LEGS, ("leg3", "leg4", "leg1", "leg2"), strict=True)
        for role, j in zip(("hip", "shoulder", "knee"), ("j1", "j2", "j3"), strict=True)
    }
    result = imported(tmp_path, sample, joint_map=mapping)
    assert result.label_source == "map"
    assert result.joint_map == mapping
    assert result.forward == "-x" and result.forward_source == "map"


def test_a_partial_joint_map_is_completed_from_the_positions(tmp_path: Path) -> None:
    result = imported(
        tmp_path, Sample(style="numbered"), forward="+x", joint_map={"LF_hip": "leg1_j1"}
    )
    assert result.joint_map == Sample(style="numbered").expected_map()
    assert result.label_source == "map"
    with pytest.raises(RobotImportError, match="give all 12 joints in the map"):
        imported(tmp_path, Sample(style="numbered"), forward="+x", joint_map={"LF_hip": "leg2_j1"})


@pytest.mark.parametrize(
    ("mapping", "message"),
    [
        ({"LF_ankle": "leg1_j1"}, "map: 'LF_ankle' is not one of LF_hip"),
        ({"LF_hip": "nope"}, "map: LF_hip: 'nope' is not a joint of the URDF"),
        ({"LF_hip": "leg1_j2"}, "is the shoulder (joint 2 from the base) of its leg, not the hip"),
        ({"LF_hip": "leg1_tip_fixed"}, "is not one of the legs' joints"),
        ({"LF_hip": "leg1_j1", "RF_shoulder": "leg1_j2"}, "already mapped as LF"),
    ],
)
def test_bad_joint_maps(tmp_path: Path, mapping: dict, message: str) -> None:
    with pytest.raises(RobotImportError, match=re.escape(message)):
        imported(tmp_path, Sample(style="numbered"), joint_map=mapping)


def test_written_folder_follows_the_contract(tmp_path: Path) -> None:
    sample = Sample(style="anymal", base_forward="-y")
    result = imported(tmp_path, sample, name="my_dog", servo="LX-16A")
    folder = result.save()
    assert folder.parent.name == "robots" and folder.name == "my_dog"
    robot = json.loads((folder / "robot.json").read_text())
    assert set(robot) == {"name", "urdf", "servo", "base_link", "forward", "joint_map", "feet"}
    assert robot["urdf"] == "robot.urdf" and (folder / "robot.urdf").is_file()
    assert robot["forward"] == "-y" and robot["base_link"] == "base_link"
    assert robot["servo"]["seconds_per_60deg"] == 0.16
    assert set(robot["servo"]) == {
        "name",
        "source",
        "seconds_per_60deg",
        "stall_torque_nm",
        "full_torque_error_deg",
        "armature_kg_m2",
    }
    assert set(robot["joint_map"]) == {
        f"{leg}_{j}" for leg in LEGS for j in ("hip", "shoulder", "knee")
    }
    servo_map = load_servo_map(folder / "servo_map.json")
    assert servo_map.channels == tuple(range(12))
    assert servo_map.robot == "my_dog"
    bus = load_servo_map(folder / "servo_map_lx16a.json")
    assert bus.channels == tuple(range(1, 13))
    report = json.loads((folder / "import_report.json").read_text())
    assert report["joint_map"] == robot["joint_map"] and report["warnings"] == list(result.warnings)


def test_servo_map_covers_each_joint_range_when_it_can(tmp_path: Path) -> None:
    result = imported(tmp_path, Sample(style="anymal"))  # knee (-2.7, -0.8): 109°
    servo_map = load_servo_map(result.save() / "servo_map.json")
    for name, limits in result.joint_limits.items():
        joint = servo_map.joints[name]
        low = joint.neutral_us + joint.us_per_rad * limits["lower_rad"]
        high = joint.neutral_us + joint.us_per_rad * limits["upper_rad"]
        if limits["upper_rad"] - limits["lower_rad"] <= np.radians(270):
            assert joint.min_us - 1e-6 <= low and high <= joint.max_us + 1e-6, name
    # Shifted just enough to reach -2.7 rad: 0 rad at 1500 + 424.4 µs/rad x (2.7 - 2.356) rad.
    assert servo_map.joints["LF_knee"].neutral_us == pytest.approx(1646.0, abs=0.5)
    assert servo_map.joints["LF_hip"].neutral_us == 1500


def test_forward_across_the_hip_axes_is_refused(tmp_path: Path) -> None:
    with pytest.raises(RobotImportError, match=r"forward \+y is across the hip roll axes"):
        imported(tmp_path, Sample(), forward="+y")


def test_continuous_joints_with_limits_become_revolute(tmp_path: Path) -> None:
    sample = Sample(style="anymal")
    text = sample.urdf().replace('name="lf_kfe" type="revolute"', 'name="lf_kfe" type="continuous"')
    path = tmp_path / "c.urdf"
    path.write_text(text)
    result = import_urdf(path)
    assert "joint lf_kfe: continuous with limits; written as revolute" in result.warnings
    urdf = loaded(result.save())
    assert urdf.joint_map["lf_kfe"].type == "revolute"
    assert urdf.joint_map["lf_kfe"].limit.lower == -2.7


def _link_with(sample: Sample, link: str, xml: str) -> str:
    return sample.urdf().replace(f'<link name="{link}">', f'<link name="{link}">{xml}', 1)


def test_mesh_path_kinds(tmp_path: Path) -> None:
    """Absolute, file:// and relative paths resolve; a missing collision mesh gets a stand-in;
    a visual whose mesh is missing takes the link's collision mesh; missing textures go."""
    import trimesh

    meshes = tmp_path / "elsewhere"
    meshes.mkdir()
    trimesh.creation.box(extents=(0.04, 0.04, 0.2)).export(meshes / "thigh.stl")
    trimesh.creation.box(extents=(0.05, 0.05, 0.05)).export(meshes / "hip.stl")
    (tmp_path / "urdf").mkdir()
    trimesh.creation.box(extents=(0.03, 0.03, 0.2)).export(tmp_path / "urdf" / "thigh.stl")
    sample = Sample(style="anymal")
    text = _link_with(
        sample, "lf_thigh",
        f'<visual><geometry><mesh filename="{meshes / "thigh.stl"}"/></geometry></visual>'
        '<visual><geometry><mesh filename="thigh.stl"/></geometry>'
        '<material name="skin"><texture filename="skin.png"/></material></visual>',
    )  # fmt: skip
    text = text.replace(
        '<link name="rf_hip">',
        '<link name="rf_hip"><visual><geometry><mesh filename="gone.dae"/></geometry></visual>'
        f'<collision><geometry><mesh filename="file://{meshes / "hip.stl"}"/></geometry>'
        "</collision>",
    )
    text = text.replace(
        '<link name="lh_shank">',
        '<link name="lh_shank"><collision><geometry><mesh filename="nope.stl"/></geometry>'
        "</collision>",
    )
    path = tmp_path / "urdf" / "robot.urdf"
    path.write_text(text)
    result = import_urdf(path)
    files = sorted(p for p in result.folder.files if p.startswith("meshes/"))
    assert files == ["meshes/hip.stl", "meshes/thigh.stl", "meshes/thigh_2.stl"]
    warnings = non_servo_warnings(result)
    assert "link rf_hip: visual mesh 'gone.dae' not found; drawn as its collision shape" in warnings
    assert any(w.startswith("link lh_shank: collision mesh 'nope.stl' not found; replaced by a")
               for w in warnings)  # fmt: skip
    assert "material skin: texture 'skin.png' not found; dropped" in warnings
    urdf = loaded(result.save())
    assert urdf.link_map["rf_hip"].visuals[0].geometry.mesh.filename == "meshes/hip.stl"
    assert urdf.link_map["lh_shank"].collisions[0].geometry.cylinder is not None
    names = [v.geometry.mesh.filename for v in urdf.link_map["lf_thigh"].visuals]
    assert names == ["meshes/thigh.stl", "meshes/thigh_2.stl"]


def test_text_imports_read_no_file(tmp_path: Path) -> None:
    """URDF text from elsewhere cannot make the importer copy a file of this machine."""
    secret = tmp_path / "secret.stl"
    secret.write_text("solid secret\nendsolid secret\n")
    sample = Sample(style="anymal")
    text = _link_with(
        sample, "lf_thigh",
        f'<visual><geometry><mesh filename="{secret}"/></geometry></visual>'
        '<visual><geometry><mesh filename="file:///etc/passwd"/></geometry></visual>',
    )  # fmt: skip
    from app.robot_import import import_urdf_text

    result = import_urdf_text(text, name="uploaded")
    assert not [p for p in result.folder.files if p.startswith("meshes/")]
    assert f'filename="{secret}"' not in result.urdf_text
    path = tmp_path / "robot.urdf"
    path.write_text(text)  # from a file, an existing mesh is copied but /etc/passwd is no mesh
    copied = import_urdf(path).folder.files
    assert [p for p in copied if p.startswith("meshes/")] == ["meshes/secret.stl"]


def test_xacro_find_and_package_paths(tmp_path: Path) -> None:
    """``$(find pkg)`` and ``package://pkg`` resolve to a package found beside the file."""
    sample = Sample(style="unitree", meshes="package")
    write_package(tmp_path / "ws" / "src", sample)
    package = tmp_path / "ws" / "src" / sample.package
    (package / "urdf").mkdir()
    (package / "urdf" / "foot.xacro").write_text(XACRO_FOOT)
    robot = sample.urdf().replace(
        '<robot name="sample_dog">',
        '<robot name="sample_dog" xmlns:xacro="http://www.ros.org/wiki/xacro">'
        f'<xacro:include filename="$(find {sample.package})/urdf/foot.xacro"/>',
    )
    path = tmp_path / "ws" / "src" / "dog_bringup" / "dog.urdf.xacro"
    path.parent.mkdir(parents=True)
    path.write_text(robot)
    result = import_urdf(path)
    assert result.joint_map == sample.expected_map()
    assert len([p for p in result.folder.files if p.startswith("meshes/")]) == 4
    assert non_servo_warnings(result) == []
