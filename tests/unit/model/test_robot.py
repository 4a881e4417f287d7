"""The robot model: the default URDF has the paper's leg layout, broken layouts are refused with a
message naming the joint, and robot.json mistakes get a clear one-line error."""

from __future__ import annotations

import json
import math
import shutil
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from app.model.kinematics import forward_kinematics
from app.model.robot import (
    DEFAULT_ROBOT_DIR,
    JOINTS,
    LEGS,
    RobotModelError,
    default_robot,
    load_robot,
)
from app.planning.gait import GaitParams
from app.servo.poses import stand_pose, zero_pose
from tests.support.urdf_factory import SYNTHETIC_ROBOTS, write_robot, yourdfpy_feet

URDF_NAME = "little_quadruped.urdf"
LEFT = {"LF": True, "RF": False, "RH": False, "LH": True}
FRONT = {"LF": True, "RF": True, "RH": False, "LH": False}


def _joint_elements(root: ET.Element) -> dict[str, ET.Element]:
    return {joint.get("name"): joint for joint in root.iter("joint")}


def _xyz(element: ET.Element | None) -> np.ndarray:
    return np.array([float(v) for v in element.get("xyz").split()])


@pytest.fixture(scope="module")
def urdf_tree() -> ET.ElementTree:
    return ET.parse(DEFAULT_ROBOT_DIR / URDF_NAME)


@pytest.fixture
def robot_copy(tmp_path: Path) -> Path:
    """A writable copy of the default robot folder."""
    folder = tmp_path / "robot"
    folder.mkdir()
    for name in ("robot.json", URDF_NAME):
        shutil.copy(DEFAULT_ROBOT_DIR / name, folder / name)
    return folder


def edit_urdf(folder: Path, edit: Callable[[dict[str, ET.Element], ET.Element], None]) -> None:
    """Apply ``edit(joints_by_name, robot_element)`` to the folder's URDF and save it."""
    tree = ET.parse(folder / URDF_NAME)
    root = tree.getroot()
    edit(_joint_elements(root), root)
    tree.write(folder / URDF_NAME)


# --- the default robot -----------------------------------------------------------------------


def test_default_robot_reads_the_papers_layout_from_the_urdf(urdf_tree):
    robot = default_robot()
    joints = _joint_elements(urdf_tree.getroot())
    for i, leg in enumerate(LEGS):
        hip = _xyz(joints[f"{leg}_hip"].find("origin"))
        # (±b, ±w, -h): front legs ahead, left legs to +y, all hips below the body centre.
        assert hip[0] == pytest.approx((1 if FRONT[leg] else -1) * robot.b_m, abs=1e-12)
        assert hip[1] == pytest.approx((1 if LEFT[leg] else -1) * robot.w_m, abs=1e-12)
        assert hip[2] == pytest.approx(-robot.h_m, abs=1e-12)
        np.testing.assert_allclose(robot.hip_positions_m[i], hip, atol=1e-12)
        for name, length in (
            (f"{leg}_shoulder", robot.l1_m),
            (f"{leg}_knee", robot.l2_m),
            (f"{leg}_foot_joint", robot.l3_m),
        ):
            np.testing.assert_allclose(_xyz(joints[name].find("origin")), [0, 0, -length])
        for j, joint in enumerate(JOINTS):
            limit = joints[f"{leg}_{joint}"].find("limit")
            assert robot.joint_lower_rad[i, j] == float(limit.get("lower"))
            assert robot.joint_upper_rad[i, j] == float(limit.get("upper"))
    assert robot.b_m > 0 and robot.w_m > 0 and robot.h_m > 0
    assert min(robot.l1_m, robot.l2_m, robot.l3_m) > 0


def test_default_robot_is_a_plausible_hobby_servo_robot():
    robot = default_robot()
    # Every joint can swing both ways from hanging straight down, within a 270° servo's travel.
    assert np.all(robot.joint_lower_rad < 0) and np.all(robot.joint_upper_rad > 0)
    assert np.all(robot.joint_upper_rad - robot.joint_lower_rad <= math.radians(270) + 1e-9)
    settings = json.loads((DEFAULT_ROBOT_DIR / "robot.json").read_text())
    seconds = settings["servo"]["seconds_per_60deg"]
    assert robot.servo.seconds_per_60deg == seconds
    assert robot.max_joint_speed_rad_s == pytest.approx(math.radians(60) / seconds)
    assert 0.05 <= seconds <= 0.3  # "about 0.12 s per 60°" for hobby servos
    # The legs are long enough for the paper's 0.1 m stride.
    assert robot.l2_m + robot.l3_m > 0.1


def test_joint_names_and_foot_links_exist_in_the_urdf():
    robot = default_robot()
    urdf = yourdfpy.URDF.load(
        str(DEFAULT_ROBOT_DIR / URDF_NAME), load_meshes=False, build_scene_graph=False
    )
    expected = [f"{leg}_{joint}" for leg in LEGS for joint in JOINTS]
    assert robot.joint_names == expected
    assert set(urdf.actuated_joint_names) == set(expected)
    for name in expected:
        assert urdf.joint_map[name].type == "revolute"
    for leg in LEGS:
        assert f"{leg}_foot" in urdf.link_map
        assert urdf.joint_map[f"{leg}_foot_joint"].child == f"{leg}_foot"


def test_to_dict_has_geometry_and_every_joint_limit():
    robot = default_robot()
    data = robot.to_dict()
    for key in ("b_m", "w_m", "h_m", "l1_m", "l2_m", "l3_m"):
        assert data[key] == getattr(robot, key)
    assert set(data["joint_limits"]) == set(robot.joint_names)
    for i, leg in enumerate(LEGS):
        for j, joint in enumerate(JOINTS):
            limit = data["joint_limits"][f"{leg}_{joint}"]
            assert limit == {
                "lower_rad": robot.joint_lower_rad[i, j],
                "upper_rad": robot.joint_upper_rad[i, j],
            }
    json.dumps(data)  # plain JSON types only


def test_an_unchanged_copy_loads_to_the_same_robot(robot_copy):
    copy = load_robot(robot_copy)
    robot = default_robot()
    for key in ("b_m", "w_m", "h_m", "l1_m", "l2_m", "l3_m"):
        assert getattr(copy, key) == getattr(robot, key)
    np.testing.assert_array_equal(copy.joint_lower_rad, robot.joint_lower_rad)
    np.testing.assert_array_equal(copy.joint_upper_rad, robot.joint_upper_rad)


def test_different_link_lengths_are_read_from_the_urdf(robot_copy):
    def shorter_shanks(joints, _root):
        for leg in LEGS:
            joints[f"{leg}_foot_joint"].find("origin").set("xyz", "0 0 -0.05")

    edit_urdf(robot_copy, shorter_shanks)
    robot = load_robot(robot_copy)
    assert robot.l3_m == pytest.approx(0.05)
    assert robot.l2_m == default_robot().l2_m


# --- broken layouts ---------------------------------------------------------------------------


def _set(joint: str, tag: str, attribute: str, value: str):
    def edit(joints, _root):
        joints[joint].find(tag).set(attribute, value)

    return edit


def _remove_joint(joint: str):
    def edit(joints, root):
        root.remove(joints[joint])

    return edit


def _rename_joint(joint: str, new_name: str):
    def edit(joints, _root):
        joints[joint].set("name", new_name)

    return edit


def _remove_child(joint: str, tag: str):
    def edit(joints, _root):
        joints[joint].remove(joints[joint].find(tag))

    return edit


def _set_type(joint: str, kind: str):
    def edit(joints, _root):
        joints[joint].set("type", kind)

    return edit


def _add_spacer(joints, root):
    ET.SubElement(root, "link", name="RF_spacer")
    spacer = ET.SubElement(root, "joint", name="RF_spacer_joint", type="fixed")
    ET.SubElement(spacer, "parent", link="base_link")
    ET.SubElement(spacer, "child", link="RF_spacer")
    ET.SubElement(spacer, "origin", xyz="0.01 0 0", rpy="0 0 0")
    joints["RF_hip"].find("parent").set("link", "RF_spacer")


BROKEN_LAYOUTS = {
    "hip axis about y": ("RH_hip", _set("RH_hip", "axis", "xyz", "0 1 0")),
    "knee axis about x": ("LH_knee", _set("LH_knee", "axis", "xyz", "1 0 0")),
    "knee axis tilted": ("RF_knee", _set("RF_knee", "axis", "xyz", "0 -1 0.1")),
    "shoulder axis along x": ("LF_shoulder", _set("LF_shoulder", "axis", "xyz", "1 0 0")),
    "shoulder axis tilted forward": ("RH_shoulder", _set("RH_shoulder", "axis", "xyz", "0.2 -1 0")),
    "rotated hip origin": ("RF_hip", _set("RF_hip", "origin", "rpy", "0 0 1.5707963")),
    "missing knee": ("RF_knee", _remove_joint("RF_knee")),
    "renamed shoulder": ("LH_shoulder", _rename_joint("LH_shoulder", "LH_shoulder_pitch")),
    "front hip behind the centre": (
        "RF_hip",
        _set("RF_hip", "origin", "xyz", "-0.085 -0.07 -0.02"),
    ),
    "left hip on the right": ("LH_hip", _set("LH_hip", "origin", "xyz", "-0.085 -0.07 -0.02")),
    "continuous knee": ("RF_knee", _set_type("RF_knee", "continuous")),
    "prismatic shoulder": ("LF_shoulder", _set_type("LF_shoulder", "prismatic")),
    "no hip limit": ("RH_hip", _remove_child("RH_hip", "limit")),
    "empty knee range": ("LH_knee", _set("LH_knee", "limit", "lower", "2.356")),
    "moving foot": ("LF_foot_joint", _set_type("LF_foot_joint", "revolute")),
    "knee on the shoulder axis": ("LH_knee", _set("LH_knee", "origin", "xyz", "0 0.05 0")),
}


@pytest.mark.parametrize("joint, edit", BROKEN_LAYOUTS.values(), ids=BROKEN_LAYOUTS.keys())
def test_a_broken_layout_is_refused_naming_the_joint(robot_copy, joint, edit):
    edit_urdf(robot_copy, edit)
    with pytest.raises(RobotModelError) as caught:
        load_robot(robot_copy)
    message = str(caught.value)
    assert f"joint {joint}:" in message
    assert "\n" not in message


# Layouts the paper's equations cannot take and the general leg can: loaded, no longer the
# paper's layout (so b, w, h, L1-L3 are gone), and the FK still equals yourdfpy's.
GENERAL_LAYOUTS = {
    "left hip axis reversed": _set("LF_hip", "axis", "xyz", "-1 0 0"),
    "shoulder axis reversed": _set("RF_shoulder", "axis", "xyz", "0 1 0"),
    "rotated knee origin": _set("LH_knee", "origin", "rpy", "0 0.3 0"),
    "one thigh longer": _set("RH_knee", "origin", "xyz", "0 0 -0.08"),
    "one shank shorter": _set("LH_foot_joint", "origin", "xyz", "0 0 -0.07"),
    "one hip further out": _set("LH_hip", "origin", "xyz", "-0.085 0.075 -0.02"),
    "shoulder offset sideways": _set("LF_shoulder", "origin", "xyz", "0 0.01 -0.02"),
    "knee offset forward": _set("RF_knee", "origin", "xyz", "0.01 0 -0.075"),
    "foot offset sideways": _set("RH_foot_joint", "origin", "xyz", "0 -0.005 -0.075"),
    "shank pointing up": _set("LH_foot_joint", "origin", "xyz", "0 0 0.075"),
    "knee limits beyond pi": _set("LF_knee", "limit", "upper", "3.5"),
    "a fixed spacer above a hip": _add_spacer,
}


@pytest.mark.parametrize("edit", GENERAL_LAYOUTS.values(), ids=GENERAL_LAYOUTS.keys())
def test_layouts_beyond_the_papers_load_as_general_legs(robot_copy, edit):
    edit_urdf(robot_copy, edit)
    robot = load_robot(robot_copy)
    assert robot.paper is None
    assert "b_m" not in robot.to_dict()
    urdf = yourdfpy.URDF.load(str(robot.urdf_path), load_meshes=False, build_scene_graph=True)
    angles = np.random.default_rng(3).uniform(-np.pi, np.pi, size=(50, 4, 3))
    np.testing.assert_allclose(
        forward_kinematics(angles, robot), yourdfpy_feet(urdf, robot, angles), atol=1e-12
    )


LAYOUTS_THAT_STAY_THE_PAPERS = {
    "rotated foot origin": _set("LF_foot_joint", "origin", "rpy", "0.2 0 0"),
    "foot joint renamed": _rename_joint("RH_foot_joint", "RH_ankle"),
}


@pytest.mark.parametrize(
    "edit", LAYOUTS_THAT_STAY_THE_PAPERS.values(), ids=LAYOUTS_THAT_STAY_THE_PAPERS.keys()
)
def test_what_does_not_move_the_foot_keeps_the_papers_layout(robot_copy, edit):
    edit_urdf(robot_copy, edit)
    robot = load_robot(robot_copy)
    assert robot.paper == default_robot().paper


def test_a_foot_link_must_exist(robot_copy):
    def rename_foot(_joints, root):
        for element in root.iter():
            for attribute in ("name", "link"):
                if element.get(attribute) == "RH_foot":
                    element.set(attribute, "RH_toe")

    edit_urdf(robot_copy, rename_foot)
    with pytest.raises(RobotModelError, match=r"^link RH_foot: missing from the URDF"):
        load_robot(robot_copy)
    # robot.json names it instead: loaded, the same robot.
    settings = json.loads((robot_copy / "robot.json").read_text())
    settings["feet"] = {"RH": {"link": "RH_toe"}}
    (robot_copy / "robot.json").write_text(json.dumps(settings))
    assert load_robot(robot_copy).paper == default_robot().paper


def test_a_hip_must_hang_below_the_base_link(robot_copy):
    def second_root(joints, root):
        ET.SubElement(root, "link", name="elsewhere")
        joints["RF_hip"].find("parent").set("link", "elsewhere")

    edit_urdf(robot_copy, second_root)
    with pytest.raises(RobotModelError):  # yourdfpy or Trotter: two roots
        load_robot(robot_copy)


def test_a_garbled_urdf_is_a_robot_model_error(robot_copy):
    (robot_copy / URDF_NAME).write_text("<robot name='x'><joint name=")
    with pytest.raises(RobotModelError, match=URDF_NAME):
        load_robot(robot_copy)


# --- robot.json ---------------------------------------------------------------------------------


def _settings(**servo_changes) -> dict:
    settings = json.loads((DEFAULT_ROBOT_DIR / "robot.json").read_text())
    settings["servo"].update(servo_changes)
    return settings


BAD_SETTINGS = {
    "not JSON": ("{", "robot.json"),
    "a list": ("[]", "robot.json"),
    "no servo": (json.dumps({"urdf": URDF_NAME}), "servo"),
    "servo is null": (json.dumps({"urdf": URDF_NAME, "servo": None}), "servo"),
    "no servo speed": (
        json.dumps({"urdf": URDF_NAME, "servo": {"name": "x", "stall_torque_nm": 1.0}}),
        "seconds_per_60deg",
    ),
    "servo speed a word": (json.dumps(_settings(seconds_per_60deg="fast")), "seconds_per_60deg"),
    "servo speed zero": (json.dumps(_settings(seconds_per_60deg=0)), "seconds_per_60deg"),
    "servo speed negative": (json.dumps(_settings(seconds_per_60deg=-0.1)), "seconds_per_60deg"),
    # Python's json reads NaN; a NaN top speed would make every speed check pass.
    "servo speed NaN": (json.dumps(_settings(seconds_per_60deg=float("nan"))), "seconds_per_60deg"),
    "torque a list": (json.dumps(_settings(stall_torque_nm=[1])), "stall_torque_nm"),
    "torque true": (json.dumps(_settings(stall_torque_nm=True)), "stall_torque_nm"),
    "speed infinite": (json.dumps(_settings(seconds_per_60deg=float("inf"))), "seconds_per_60deg"),
    "speed a huge integer": (json.dumps(_settings(seconds_per_60deg=10**400)), "seconds_per_60deg"),
    "name missing": (
        json.dumps({"urdf": URDF_NAME, "servo": {"seconds_per_60deg": 0.1, "stall_torque_nm": 1}}),
        "servo.name",
    ),
    "urdf not a string": (json.dumps({**_settings(), "urdf": 5}), "urdf"),
    "urdf file missing": (json.dumps({**_settings(), "urdf": "nope.urdf"}), "nope.urdf"),
}


@pytest.mark.parametrize("text, named", BAD_SETTINGS.values(), ids=BAD_SETTINGS.keys())
def test_robot_json_mistakes_are_clear_one_line_errors(robot_copy, text, named):
    (robot_copy / "robot.json").write_text(text)
    with pytest.raises(RobotModelError) as caught:
        load_robot(robot_copy)
    message = str(caught.value)
    assert named in message
    assert "\n" not in message
    # The message says what is wrong, not a Python internals phrase.
    assert "object is not subscriptable" not in message
    assert "could not convert" not in message


def test_a_missing_robot_folder_is_a_robot_model_error(tmp_path):
    with pytest.raises(RobotModelError, match=r"robot\.json"):
        load_robot(tmp_path / "nowhere")


def test_robot_json_picks_the_servo_speed(robot_copy):
    (robot_copy / "robot.json").write_text(json.dumps(_settings(seconds_per_60deg=0.2)))
    robot = load_robot(robot_copy)
    assert robot.max_joint_speed_rad_s == pytest.approx(math.pi / 3 / 0.2)


def _mesh_bounds_m(urdf: yourdfpy.URDF, robot, angles_rad: np.ndarray) -> np.ndarray:
    """(2, 3) min and max corner of the URDF's meshes (trimesh scene bounds) at a pose."""
    by_name = dict(zip(robot.joint_names, np.asarray(angles_rad).reshape(12), strict=True))
    urdf.update_cfg(np.array([by_name[name] for name in urdf.actuated_joint_names]))
    return urdf.scene.bounds


def _cm(values_m: np.ndarray) -> str:
    return " × ".join(f"{100 * v:.1f}" for v in values_m) + " cm"


def test_the_docs_give_the_robot_size_measured_in_each_pose():
    """The size sentence of docs/your_robot.md, measured: the meshes' bounds at the stand pose
    (the default body height) and at the zero pose, and how far the hind knees stick out when
    standing."""
    robot = default_robot()
    urdf = yourdfpy.URDF.load(str(robot.urdf_path))  # with the meshes
    height_m = GaitParams().body_height_m
    zero = _mesh_bounds_m(urdf, robot, zero_pose())
    stand = _mesh_bounds_m(urdf, robot, stand_pose(robot, height_m))
    body = urdf.scene.geometry["body.stl"].bounds  # the base link's mesh, in the body frame
    scene = urdf.scene
    rearmost = min(
        scene.graph.nodes_geometry,
        key=lambda node: (
            scene.geometry[scene.graph[node][1]]
            .copy()
            .apply_transform(scene.graph[node][0])
            .bounds[0, 0]
        ),
    )
    assert scene.graph.transforms.parents[rearmost] in ("RH_thigh", "LH_thigh")  # knee horns
    assert zero[0, 0] == pytest.approx(body[0, 0])  # legs straight: nothing sticks out

    page = Path(__file__).resolve().parents[3] / "docs" / "your_robot.md"
    readme = " ".join(page.read_text(encoding="utf-8").split())
    stick_out_cm = 100 * (body[0, 0] - stand[0, 0])
    sentence = (
        f"{_cm(stand[1] - stand[0])} standing at the default {100 * height_m:.0f} cm body height, "
        f"where the hind knees stick out {stick_out_cm:.1f} cm behind the "
        f"{100 * (body[1, 0] - body[0, 0]):.0f} cm body, and {_cm(zero[1] - zero[0])} with every "
        "joint at zero"
    )
    assert sentence in readme


# --- robots with their own names and layouts (tests/support/urdf_factory.py) ----------------------


@pytest.fixture
def unitree_copy(tmp_path: Path) -> Path:
    return write_robot(tmp_path / "unitree", SYNTHETIC_ROBOTS["unitree"])


def _edit_synthetic(folder: Path, edit: Callable[[dict[str, ET.Element], ET.Element], None]):
    tree = ET.parse(folder / "robot.urdf")
    root = tree.getroot()
    edit(_joint_elements(root), root)
    tree.write(folder / "robot.urdf")


def _edit_settings(folder: Path, **changes) -> None:
    """Change robot.json fields; a dict given for "feet" changes only the legs it names."""
    settings = json.loads((folder / "robot.json").read_text())
    feet = changes.pop("feet", None)
    if isinstance(feet, dict):
        feet = {**settings.get("feet", {}), **feet}
    if feet is not None:
        changes["feet"] = feet
    settings.update(changes)
    (folder / "robot.json").write_text(json.dumps(settings))


def _remove_leg(prefix: str):
    def edit(joints, root):
        for name, joint in joints.items():
            if name.startswith(prefix):
                root.remove(joint)
        for link in list(root.iter("link")):
            if link.get("name").startswith(prefix):
                root.remove(link)

    return edit


def _add_head(joints, root):
    ET.SubElement(root, "link", name="head")
    head = ET.SubElement(root, "joint", name="head_pan", type="revolute")
    ET.SubElement(head, "parent", link="trunk")
    ET.SubElement(head, "child", link="head")
    ET.SubElement(head, "axis", xyz="0 0 1")
    ET.SubElement(head, "limit", lower="-1", upper="1", effort="1", velocity="1")


def _insert_ankle(joints, root):
    ankle = joints["FL_foot_fixed"]
    ankle.set("type", "revolute")
    ET.SubElement(ankle, "axis", xyz="0 1 0")
    ET.SubElement(ankle, "limit", lower="-1", upper="1", effort="1", velocity="1")


GENERAL_REFUSALS = {
    "pitch axes not parallel": ("FL_calf_joint", _set("FL_calf_joint", "axis", "xyz", "0 1 0.2")),
    "a fourth joint": ("FL_foot_fixed", _insert_ankle),
    "a prismatic joint": ("FR_thigh_joint", _set_type("FR_thigh_joint", "prismatic")),
    "roll axis not along x": ("RR_hip_joint", _set("RR_hip_joint", "axis", "xyz", "0 1 0")),
    "fewer than four legs": ("RL_hip_joint", _remove_leg("RL_")),
    "a moving joint outside the legs": ("head_pan", _add_head),
}


@pytest.mark.parametrize("joint, edit", GENERAL_REFUSALS.values(), ids=GENERAL_REFUSALS.keys())
def test_a_general_leg_that_does_not_fit_is_refused_naming_the_joint(unitree_copy, joint, edit):
    load_robot(unitree_copy)  # fits before the edit
    _edit_synthetic(unitree_copy, edit)
    with pytest.raises(RobotModelError) as caught:
        load_robot(unitree_copy)
    message = str(caught.value)
    assert message.startswith(f"joint {joint}:")
    assert "\n" not in message


def _map(**changes: str) -> dict:
    joint_map = dict(json.loads(json.dumps(_unitree_map())))
    joint_map.update(changes)
    return joint_map


def _unitree_map() -> dict:
    legs = {"LF": "FL", "RF": "FR", "RH": "RR", "LH": "RL"}
    roles = {"hip": "hip", "shoulder": "thigh", "knee": "calf"}
    return {f"{leg}_{role}": f"{legs[leg]}_{roles[role]}_joint" for leg in legs for role in roles}


BAD_ROBOT_SETTINGS = {
    "forward is a word": ({"forward": "up"}, "forward"),
    "forward along z": ({"forward": "+z"}, "forward"),
    "base link missing": ({"base_link": "chassis"}, "link chassis"),
    "base link a number": ({"base_link": 3}, "base_link"),
    "joint map a list": ({"joint_map": ["FL_hip_joint"]}, "joint_map"),
    "joint map lacks a joint": (
        {"joint_map": {k: v for k, v in _unitree_map().items() if k != "RH_knee"}},
        "joint_map lacks RH_knee",
    ),
    "joint map unknown name": ({"joint_map": _map(LF_ankle="x")}, "joint_map.LF_ankle"),
    "joint map names a joint twice": (
        {"joint_map": _map(RF_hip="FL_hip_joint")},
        "FL_hip_joint",
    ),
    "joint map not a string": ({"joint_map": _map(LH_knee=7)}, "joint_map.LH_knee"),
    "joint map to a missing joint": ({"joint_map": _map(LF_knee="FL_knee")}, "joint FL_knee"),
    "joint map swaps left and right": (
        {
            "joint_map": _map(
                LF_hip="FR_hip_joint",
                LF_shoulder="FR_thigh_joint",
                LF_knee="FR_calf_joint",
                RF_hip="FL_hip_joint",
                RF_shoulder="FL_thigh_joint",
                RF_knee="FL_calf_joint",
            ),
            "feet": {"LF": {"link": "FR_foot"}, "RF": {"link": "FL_foot"}},
        },
        "on the left",
    ),
    "joint map with the hip and knee swapped": (
        {"joint_map": _map(LF_hip="FL_calf_joint", LF_knee="FL_hip_joint")},
        "joint FL_hip_joint",
    ),
    "feet a list": ({"feet": []}, "feet"),
    "feet of an unknown leg": ({"feet": {"XX": {"link": "FL_foot"}}}, "feet.XX"),
    "foot point not three numbers": ({"feet": {"LF": {"xyz_m": [0, 0]}}}, "feet.LF.xyz_m"),
    "foot point not finite": ({"feet": {"LF": {"xyz_m": [0, 0, float("nan")]}}}, "xyz_m"),
    "foot point a boolean": ({"feet": {"LF": {"xyz_m": [0, True, 0]}}}, "xyz_m"),
    "foot field unknown": ({"feet": {"LF": {"link": "FL_foot", "point": [0, 0, 0]}}}, "point"),
    "foot link not below the base": ({"feet": {"RF": {"link": "base"}}}, "link base"),
    "foot link missing": ({"feet": {"RF": {"link": "FR_toe"}}}, "link FR_toe"),
    "foot link under another leg": ({"feet": {"RF": {"link": "FL_foot"}}}, "joint FR_hip_joint"),
    "knee branch zero": ({"knee_branch": {"LF": 0}}, "knee_branch.LF"),
    "knee branch true": ({"knee_branch": {"LF": True}}, "knee_branch.LF"),
    "knee branch of an unknown leg": ({"knee_branch": {"FL": 1}}, "knee_branch.FL"),
}


@pytest.mark.parametrize(
    "changes, named", BAD_ROBOT_SETTINGS.values(), ids=BAD_ROBOT_SETTINGS.keys()
)
def test_robot_json_leg_settings_are_checked_in_one_line(unitree_copy, changes, named):
    _edit_settings(unitree_copy, **changes)
    with pytest.raises(RobotModelError) as caught:
        load_robot(unitree_copy)
    message = str(caught.value)
    assert named in message
    assert "\n" not in message


def test_knee_branch_and_feet_from_robot_json(unitree_copy):
    chosen = load_robot(unitree_copy)
    _edit_settings(
        unitree_copy,
        knee_branch={"RH": -1},
        feet={"LF": {"link": "FL_calf", "xyz_m": [0.0, 0.0, -0.2]}},
    )
    robot = load_robot(unitree_copy)
    np.testing.assert_array_equal(robot.knee_branch, [1, 1, -1, 1])
    # The LF foot point named in its calf's frame is the same point as the FL_foot link.
    assert robot.foot_links[0] == "FL_calf"
    np.testing.assert_allclose(robot.legs.shank_m, chosen.legs.shank_m, atol=1e-12)


def test_the_base_link_defaults_to_the_urdf_root(unitree_copy):
    settings = json.loads((unitree_copy / "robot.json").read_text())
    assert settings["base_link"] == "trunk"
    by_trunk = load_robot(unitree_copy)
    del settings["base_link"]
    (unitree_copy / "robot.json").write_text(json.dumps(settings))
    by_root = load_robot(unitree_copy)
    assert (by_trunk.base_link, by_root.base_link) == ("trunk", "base")
    # The trunk sits at the root's origin, so both read the same legs.
    np.testing.assert_allclose(by_root.legs.hip_m, by_trunk.legs.hip_m, atol=1e-15)


def test_to_dict_has_the_joint_map_base_and_every_legs_geometry(unitree_copy):
    robot = load_robot(unitree_copy)
    data = robot.to_dict()
    json.dumps(data)
    assert data["layout"] == "general"
    assert data["joint_map"] == _unitree_map()
    assert data["base_link"] == "trunk"
    assert data["base_rotation"] == np.eye(3).tolist()
    legs = data["leg_geometry"]
    assert list(legs) == list(LEGS)
    for i, leg in enumerate(LEGS):
        entry = legs[leg]
        np.testing.assert_allclose(
            np.array(entry["shoulder_m"]) - entry["hip_m"], entry["shoulder_offset_m"], atol=1e-15
        )
        np.testing.assert_allclose(
            np.array(entry["foot_m"]) - entry["knee_m"], entry["shank_m"], atol=1e-15
        )
        assert entry["hip_axis"] == [1.0, 0.0, 0.0]  # every Unitree hip axis is +x
        assert entry["knee_branch"] == int(robot.knee_branch[i])
    paper = default_robot().to_dict()
    assert paper["layout"] == "paper"
    assert paper["joint_map"] == {name: name for name in robot.joint_names}
    assert paper["base_link"] == "base_link"


def test_axes_rounded_like_urdfs_in_the_wild_are_taken_as_ideal(robot_copy):
    # 0.03° off: the model snaps the axis and says by how much; the FK stays within that angle
    # times the leg's length of the URDF's.
    edit_urdf(robot_copy, _set("LF_knee", "axis", "xyz", "0 -1 0.0005"))
    robot = load_robot(robot_copy)
    assert robot.axis_error_rad == pytest.approx(0.0005, rel=1e-3)
    assert robot.paper == default_robot().paper
    urdf = yourdfpy.URDF.load(str(robot.urdf_path), load_meshes=False, build_scene_graph=True)
    angles = np.random.default_rng(2).uniform(-1.0, 1.0, size=(20, 4, 3))
    error = np.abs(forward_kinematics(angles, robot) - yourdfpy_feet(urdf, robot, angles))
    assert 1e-6 < error.max() < robot.axis_error_rad * 0.2
    # 0.11° off is beyond the tolerance: refused.
    edit_urdf(robot_copy, _set("LF_knee", "axis", "xyz", "0 -1 0.002"))
    with pytest.raises(RobotModelError, match=r"^joint LF_knee: .*not parallel"):
        load_robot(robot_copy)
