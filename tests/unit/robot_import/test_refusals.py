"""Bad input is refused with one line naming the element, nothing is written; and a fuzzer
mutating URDFs only ever gets an import or a RobotImportError."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lxml import etree

from app.robot_import import RobotImportError, import_urdf, import_urdf_text
from tests.support.urdf_samples import Sample

UNITREE = Sample(style="unitree")


def _edit(sample: Sample, edit) -> str:
    root = etree.fromstring(sample.urdf().encode())
    edit(root)
    return etree.tostring(root, encoding="unicode")


def _joint(root, name):
    return root.find(f"joint[@name='{name}']")


def _drop_knees(root) -> None:
    """Eight servos: every leg loses its knee (the shank hangs from the thigh, fixed)."""
    for leg in ("FL", "FR", "RL", "RR"):
        _joint(root, f"{leg}_calf_joint").set("type", "fixed")


def _fourth_joint(root) -> None:
    foot = _joint(root, "FL_foot_fixed")
    foot.set("type", "revolute")
    etree.SubElement(foot, "axis", xyz="0 1 0")
    etree.SubElement(foot, "limit", lower="-1", upper="1", effort="1", velocity="1")


def _second_root(root) -> None:
    etree.SubElement(root, "link", name="stray_link")


def _cycle(root) -> None:
    # trunk's parent becomes FL_calf: base -> trunk is cut and trunk -> ... -> FL_calf -> trunk.
    floating = _joint(root, "floating_base")
    root.remove(floating)
    joint = etree.SubElement(root, "joint", name="loop_joint", type="fixed")
    etree.SubElement(joint, "parent", link="FL_calf")
    etree.SubElement(joint, "child", link="trunk")
    root.remove(root.find("link[@name='base']"))


def _two_parents(root) -> None:
    joint = etree.SubElement(root, "joint", name="extra_joint", type="fixed")
    etree.SubElement(joint, "parent", link="trunk")
    etree.SubElement(joint, "child", link="FL_thigh")


def _duplicate_link(root) -> None:
    root.append(etree.fromstring('<link name="FL_thigh"/>'))


def _duplicate_joint(root) -> None:
    root.append(etree.fromstring(etree.tostring(_joint(root, "FR_hip_joint"))))


def _prismatic(root) -> None:
    _joint(root, "RL_calf_joint").set("type", "prismatic")


def _three_legs(root) -> None:
    for element in list(root):
        name = element.get("name", "")
        if name.startswith("RR_"):
            root.remove(element)


def _two_joint_leg(root) -> None:
    _joint(root, "FR_thigh_joint").set("type", "fixed")


def _bad_number(root) -> None:
    _joint(root, "FL_hip_joint").find("origin").set("xyz", "0.19 zero 0")


def _continuous_one_limit(root) -> None:
    """Without limits a continuous joint is a full turn
    (tests/unit/robot_import/test_import_ros.py); with one of the two it is refused."""
    joint = _joint(root, "FL_calf_joint")
    joint.set("type", "continuous")
    del joint.find("limit").attrib["upper"]


def _undefined_link(root) -> None:
    _joint(root, "FL_hip_joint").find("child").set("link", "FL_nowhere")


def _mirrored(root) -> None:
    """Left and right names swapped: the names fit no facing direction."""
    for element in root.iter():
        for key in ("name", "link"):
            value = element.get(key)
            if value and value[:2] in ("FL", "FR", "RL", "RR"):
                swapped = {"FL": "FR", "FR": "FL", "RL": "RR", "RR": "RL"}[value[:2]]
                element.set(key, swapped + value[2:])


REFUSALS = [
    ("eight_servos", _drop_knees, r"leg from joint FL_hip_joint: 2 moving joints .* 8 moving"),
    ("four_joint_leg", _fourth_joint, r"leg from joint FL_hip_joint: more than 3 moving joints"),
    ("two_joint_leg", _two_joint_leg, r"leg from joint FR_hip_joint: 2 moving joints"),
    ("two_bases", _second_root, r"two base links, base and stray_link"),
    ("cycle", _cycle, r"the joints form a cycle \("),
    ("two_parents", _two_parents, r"link FL_thigh is the child of two joints, FL_thigh_joint and"),
    ("duplicate_link", _duplicate_link, r"link FL_thigh is defined twice"),
    ("duplicate_joint", _duplicate_joint, r"joint FR_hip_joint is defined twice"),
    ("prismatic", _prismatic, r"joint RL_calf_joint: a prismatic joint cannot be part of a leg"),
    ("three_legs", _three_legs, r"trunk: 3 legs found .* needs four legs"),
    ("bad_number", _bad_number, r"joint FL_hip_joint: origin xyz '0.19 zero 0' is not 3 numbers"),
    (
        "continuous_one_limit",
        _continuous_one_limit,
        r"joint FL_calf_joint: a continuous leg joint needs <limit lower=\.\.\. upper=\.\.\.> "
        r"\(both, or neither",
    ),
    ("undefined_link", _undefined_link, r"joint FL_hip_joint: link FL_nowhere is not defined"),
    ("mirrored", _mirrored, r"the joint names do not fit the hip positions in any facing"),
]


@pytest.mark.parametrize(("label", "edit", "message"), REFUSALS, ids=[r[0] for r in REFUSALS])
def test_refused_in_one_line_naming_the_element(
    tmp_path: Path, _isolated_data_dir: Path, label: str, edit, message: str
) -> None:
    path = tmp_path / f"{label}.urdf"
    path.write_text(_edit(UNITREE, edit))
    with pytest.raises(RobotImportError) as caught:
        import_urdf(path)
    text = str(caught.value)
    assert "\n" not in text
    assert text.startswith(f"{label}.urdf: ")
    assert re.search(message, text), text
    assert not _isolated_data_dir.exists()  # nothing written


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"<robot name='x'><link name='a'></robot>", r"x.urdf: malformed XML \("),
        (b"", r"x.urdf: malformed XML"),
        (b"<sdf version='1.6'/>", r"x.urdf: the top element is <sdf>, not <robot>"),
        (b"<robot name='x'/>", r"x.urdf: the robot has no <link>"),
        (
            b"<!DOCTYPE robot [<!ENTITY e 'x'>]><robot name='&e;'><link name='a'/></robot>",
            r"x.urdf: a DOCTYPE with entities is not accepted",
        ),
        (b"\xff\xfe\x00garbage", r"x.urdf: (malformed XML|not readable as XML)"),
    ],
)
def test_unreadable_documents(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "x.urdf"
    path.write_bytes(content)
    with pytest.raises(RobotImportError, match=message):
        import_urdf(path)


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(RobotImportError, match=r"^gone.urdf: cannot read it \("):
        import_urdf(tmp_path / "gone.urdf")
    (tmp_path / "folder.urdf").mkdir()
    with pytest.raises(RobotImportError, match=r"^folder.urdf: is a folder"):
        import_urdf(tmp_path / "folder.urdf")


def test_bad_xacro_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.xacro"
    path.write_text(
        '<robot name="b" xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<xacro:include filename="missing.xacro"/><link name="${undefined_thing}"/></robot>'
    )
    with pytest.raises(RobotImportError, match=r"^bad.xacro: xacro: ") as caught:
        import_urdf(path)
    assert "\n" not in str(caught.value)


def test_bad_options() -> None:
    text = UNITREE.urdf()
    with pytest.raises(RobotImportError, match=r"forward 'x': use one of \+x, -x, \+y, -y"):
        import_urdf_text(text, forward="x")
    with pytest.raises(RobotImportError, match=r"unknown servo 'XYZ'; known servos: DS3218MG"):
        import_urdf_text(text, servo="XYZ")
    with pytest.raises(ValueError, match=r"robot name 'a/b'"):
        import_urdf_text(text, name="a/b")


# -- fuzzing ------------------------------------------------------------------------------------

_BASE = etree.fromstring(Sample(style="spotmicro", meshes="missing").urdf().encode())
_ELEMENTS = len(list(_BASE.iter()))
_JUNK = st.sampled_from(
    ["", " ", "nan", "inf", "-1", "0", "1e308", "1 2", "a b c", "0 0 0 0", "<", "FL_hip", "-0"]
)
_TEXT = st.text(st.characters(codec="utf-8", exclude_categories=("Cc", "Cs")), max_size=8)
_ATTRS = ["name", "type", "link", "xyz", "rpy", "value", "lower", "upper", "radius", "size",
          "filename", "ixx", "izz", "length"]  # fmt: skip


@st.composite
def mutated_urdf(draw) -> str:
    root = etree.fromstring(etree.tostring(_BASE))
    for _ in range(draw(st.integers(1, 4))):
        elements = list(root.iter())
        element = elements[draw(st.integers(0, len(elements) - 1))]
        action = draw(st.sampled_from(["delete", "duplicate", "rename", "corrupt", "swap"]))
        parent = element.getparent()
        if action == "delete" and parent is not None:
            parent.remove(element)
        elif action == "duplicate" and parent is not None:
            parent.append(etree.fromstring(etree.tostring(element)))
        elif action == "rename":
            element.set(
                "name", draw(st.sampled_from(["trunk", "FL_hip", "x", "", "front_left_leg"]))
            )
        elif action == "corrupt":
            element.set(draw(st.sampled_from(_ATTRS)), draw(_JUNK | _TEXT))
        elif action == "swap" and element.tag == "joint":
            p, c = element.find("parent"), element.find("child")
            if p is not None and c is not None:
                a, b = p.get("link"), c.get("link")
                p.set("link", b or ""), c.set("link", a or "")
    return etree.tostring(root, encoding="unicode")


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=mutated_urdf())
def test_fuzzed_urdfs_import_or_raise_robot_import_error(text: str) -> None:
    try:
        result = import_urdf_text(text)
    except RobotImportError as exc:
        assert "\n" not in str(exc) and str(exc)
    else:
        assert set(result.joint_map) == {f"{leg}_{j}" for leg in ("LF", "RF", "RH", "LH")
                                         for j in ("hip", "shoulder", "knee")}  # fmt: skip


@settings(max_examples=100, deadline=None)
@given(data=st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_fuzzed_bytes_raise_robot_import_error(data: bytes) -> None:
    with pytest.raises(RobotImportError):
        import_urdf_text(data.decode("utf-8", "replace"))
