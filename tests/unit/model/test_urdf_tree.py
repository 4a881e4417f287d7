"""The URDF reader (app.model.urdf_tree), as planning uses it, against yourdfpy: the same joints,
origins, axes (a moving joint's made a unit vector), limits and base link to the last bit, on the
built-in robot and on generated URDFs; what is not one robot tree refused; errors in one line."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yourdfpy
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from app.model.errors import RobotModelError
from app.model.robot import DEFAULT_ROBOT_DIR
from app.model.urdf_loading import load_joint_tree
from app.model.urdf_tree import (
    MalformedXmlError,
    UrdfTree,
    UrdfTreeError,
    parse_document,
    tree_from_document,
)

URDF = DEFAULT_ROBOT_DIR / "little_quadruped.urdf"
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


def _yourdfpy(path: Path, scene_graph: bool = True) -> yourdfpy.URDF:
    """As ``app.model.robot.load_urdf`` reads it; or parsed only (yourdfpy's scene graph fails on
    some mixes of floating and planar joints that no Trotter robot has)."""
    return yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=scene_graph)


def read_tree(path: Path) -> UrdfTree:
    """The reader as planning's joint tree uses it, without the recovery of malformed XML."""
    document = parse_document(path.read_bytes(), path.name)
    return tree_from_document(document, path.name, link_contents=False, one_root=False)


def assert_same_as_yourdfpy(tree: UrdfTree, urdf: yourdfpy.URDF) -> None:
    assert tree.name == urdf.robot.name
    assert list(tree.links) == [link.name for link in urdf.robot.links]
    assert tree.root == urdf._determine_base_link()
    assert list(tree.joints) == [j.name for j in urdf.robot.joints]
    for ours, theirs in zip(tree.joints.values(), urdf.robot.joints, strict=True):
        assert (ours.type, ours.parent, ours.child) == (theirs.type, theirs.parent, theirs.child)
        if theirs.origin is None:
            assert np.array_equal(ours.origin, np.eye(4))
        else:  # bit for bit, not approximately
            assert np.array_equal(ours.origin, theirs.origin), ours.name
        axis = np.asarray(theirs.axis, dtype=float)
        if ours.moves:  # made a unit vector, as the robot model did with yourdfpy's axis
            axis = axis / float(np.linalg.norm(axis))
        assert np.array_equal(ours.axis, axis), ours.name
        for field in ("effort", "velocity", "lower", "upper"):
            expected = None if theirs.limit is None else getattr(theirs.limit, field)
            assert getattr(ours, field) == expected, field
    assert tree.joints.keys() == urdf.joint_map.keys()


def test_the_built_in_robot_reads_as_in_yourdfpy():
    tree = read_tree(URDF)
    urdf = _yourdfpy(URDF)
    assert_same_as_yourdfpy(tree, urdf)
    assert tree.root == urdf.base_link == "base_link"
    assert len(tree.joints) == 16


# --- generated URDFs ----------------------------------------------------------------------------

NUMBER = st.floats(-4.0, 4.0, allow_nan=False).map(repr) | st.sampled_from(["0", "-0", "1e-3"])
TRIPLE = st.lists(NUMBER, min_size=3, max_size=3).map(" ".join)
NAME = st.text("abcxyz_019", min_size=1, max_size=6)


@st.composite
def urdf_documents(draw) -> str:
    """A tree (or forest) of links and joints, every optional element and attribute present or
    not (a moving joint's axis, if written, not zero)."""
    links = draw(st.lists(NAME, min_size=1, max_size=6, unique=True))
    robot = ET.Element("robot", name=draw(NAME))
    for name in draw(st.permutations(links)):  # the base link need not come first
        ET.SubElement(robot, "link", name=name)
    joints = []
    for k, child in enumerate(links[1:], start=1):
        if draw(st.integers(0, 4)) == 0:
            continue  # a link no joint reaches: one more candidate for the base link
        joint = ET.Element("joint", name=f"j_{child}")
        kind = draw(st.sampled_from(JOINT_TYPES))
        joint.set("type", kind)
        ET.SubElement(joint, "parent", link=links[draw(st.integers(0, k - 1))])
        ET.SubElement(joint, "child", link=child)
        for tag, attributes in (("origin", ("xyz", "rpy")), ("axis", ("xyz",))):
            if draw(st.booleans()):
                element = ET.SubElement(joint, tag)
                for attribute in attributes:
                    if draw(st.booleans()):
                        triple = draw(TRIPLE)
                        if tag == "axis" and kind != "fixed":
                            norm = np.linalg.norm([float(v) for v in triple.split()])
                            assume(norm >= 1e-9)  # the reader refuses a shorter axis
                        element.set(attribute, triple)
        if draw(st.booleans()):
            limit = ET.SubElement(joint, "limit")
            for attribute in ("effort", "velocity", "lower", "upper"):
                if draw(st.booleans()):
                    limit.set(attribute, draw(NUMBER))
        joints.append(joint)
    robot.extend(draw(st.permutations(joints)))
    return ET.tostring(robot, encoding="unicode")


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(document=urdf_documents())
def test_generated_urdfs_read_as_in_yourdfpy(tmp_path, document):
    path = tmp_path / "robot.urdf"
    path.write_text(document)
    assert_same_as_yourdfpy(read_tree(path), _yourdfpy(path, scene_graph=False))


def test_a_rotated_origin_matches_yourdfpy_bit_for_bit(tmp_path):
    text = URDF.read_text().replace('rpy="0 0 0"', 'rpy="0.3 -1.2 2.9"')
    assert 'rpy="0.3 -1.2 2.9"' in text
    path = tmp_path / "rotated.urdf"
    path.write_text(text)
    tree = read_tree(path)
    assert_same_as_yourdfpy(tree, _yourdfpy(path))
    assert not np.allclose(tree.joints["LF_hip"].origin[:3, :3], np.eye(3))


# --- refusals ---------------------------------------------------------------------------------


def _urdf_with(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "robot.urdf"
    path.write_text(f"<robot name='r'><link name='a'/><link name='b'/>{body}</robot>")
    return path


REFUSED = {
    "child link not defined": (
        "<joint name='j' type='fixed'><parent link='a'/><child link='c'/></joint>",
        "joint j: link c is not defined",
    ),
    "two parents": (
        "<joint name='j' type='fixed'><parent link='a'/><child link='b'/></joint>"
        "<joint name='k' type='fixed'><parent link='a'/><child link='b'/></joint>",
        "link b is the child of two joints, j and k",
    ),
    "no parent": ("<joint name='j' type='fixed'><child link='b'/></joint>", "joint j: needs"),
    "origin of two numbers": (
        "<joint name='j' type='fixed'><parent link='a'/><child link='b'/>"
        "<origin xyz='0 1'/></joint>",
        "joint j: origin xyz '0 1' is not 3 numbers",
    ),
    "a word for a number": (
        "<joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
        "<limit lower='low' upper='1'/></joint>",
        "joint j: limit lower 'low' is not 1 numbers",
    ),
}


# yourdfpy reads these; the reader, shared with the importer, refuses them.
NOT_A_TREE = {
    "a joint without a type": (
        "<joint name='j'><parent link='a'/><child link='b'/></joint>",
        "joint j: type None is not one of",
    ),
    "a moving joint with a zero axis": (
        "<joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
        "<axis xyz='0 0 0'/><limit lower='-1' upper='1'/></joint>",
        "joint j: axis is zero",
    ),
}


@pytest.mark.parametrize(
    "body, named", [*REFUSED.values(), *NOT_A_TREE.values()], ids=[*REFUSED, *NOT_A_TREE]
)
def test_unreadable_joints_are_one_line_robot_model_errors(tmp_path, body, named):
    path = _urdf_with(tmp_path, body)
    with pytest.raises(RobotModelError) as caught:
        load_joint_tree(path)
    message = str(caught.value)
    assert message.startswith("robot.urdf: cannot read the URDF (")
    assert named in message
    assert "\n" not in message


@pytest.mark.parametrize("body", [body for body, _ in REFUSED.values()], ids=REFUSED.keys())
def test_what_yourdfpy_refuses_is_refused(tmp_path, body):
    path = _urdf_with(tmp_path, body)
    with pytest.raises((ValueError, AttributeError)):  # yourdfpy's plain Python errors
        _yourdfpy(path)
    with pytest.raises(UrdfTreeError):
        read_tree(path)


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(
        RobotModelError, match=r"^nope\.urdf: cannot read the URDF \(.*is not a file"
    ):
        load_joint_tree(tmp_path / "nope.urdf")


def test_malformed_xml_is_read_as_yourdfpy_reads_it_from_what_lxml_recovers(tmp_path):
    text = URDF.read_text()
    path = tmp_path / "cut.urdf"
    path.write_text(text[: text.rindex("</robot>")])  # no closing tag: lxml recovers it all
    with pytest.raises(MalformedXmlError, match="line"):
        read_tree(path)
    tree = load_joint_tree(path)
    assert_same_as_yourdfpy(tree, _yourdfpy(path))
    assert len(tree.joints) == 16


def test_malformed_xml_that_does_not_recover_names_the_xml_error(tmp_path):
    text = URDF.read_text()
    path = tmp_path / "half.urdf"
    path.write_text(text[: len(text) // 2])
    with pytest.raises(RobotModelError) as caught:
        load_joint_tree(path)
    message = str(caught.value)
    assert message.startswith("half.urdf: cannot read the URDF (") and "line" in message
    assert "\n" not in message


def test_the_importer_refuses_a_second_root_that_planning_reads(tmp_path):
    path = _urdf_with(tmp_path, "")
    assert load_joint_tree(path).root == "a"
    with pytest.raises(UrdfTreeError, match="two base links, a and b"):
        tree_from_document(parse_document(path.read_bytes(), path.name), path.name)
