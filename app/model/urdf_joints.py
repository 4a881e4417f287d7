"""The joint tree of a URDF (names, types, parent and child links, origins, axes, limits), read
with lxml alone.

Planning needs only this much of the URDF. yourdfpy reads it too, but importing yourdfpy
imports trimesh and with it scipy and networkx, about 2 s of a 2.5 s ``trotter plan``. This
module reads the same ``<joint>`` and ``<link name>`` elements the way yourdfpy 0.0.56+ does
(``URDF._parse_joint``, ``_parse_origin``, ``_parse_axis``, ``_parse_limit``,
``_determine_base_link``), so a joint here has yourdfpy's attribute names and the same values to
the last bit (tests/test_urdf_joints.py compares them). A file that is not well-formed XML is
left to yourdfpy, which reads what lxml can recover of it (``MalformedXmlError``). Meshes,
inertials and the scene graph stay with yourdfpy (``app.model.robot.load_urdf``), for the 3D view
and the physics check.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from lxml import etree

from app.core.errors import UserError


class UrdfReadError(UserError, ValueError):
    """The file is missing or is not a URDF whose joints can be read."""


class MalformedXmlError(UrdfReadError):
    """The file is not well-formed XML (lxml's message). yourdfpy reads what lxml can recover
    of such a file, so ``app.model.robot.load_joint_tree`` hands it to yourdfpy: the same files
    load, and the same ones are refused, as before this module existed."""


@dataclass(frozen=True)
class JointLimit:
    effort: float | None = None
    velocity: float | None = None
    lower: float | None = None
    upper: float | None = None


@dataclass(frozen=True, eq=False)
class UrdfJoint:
    """One ``<joint>``; ``origin`` is the 4x4 transform from the parent link (None when the
    element has no ``<origin>``), ``axis`` the joint axis in the joint frame (default +x)."""

    name: str
    type: str | None
    parent: str
    child: str
    origin: np.ndarray | None
    axis: np.ndarray
    limit: JointLimit | None


@dataclass(frozen=True)
class JointTree:
    """The robot's name, its links' names and its joints in file order, and the base link: the
    first link that is no joint's child (yourdfpy's rule), None if every link is one."""

    name: str
    link_names: tuple[str, ...]
    joints: tuple[UrdfJoint, ...]
    base_link: str | None

    @cached_property
    def joint_map(self) -> dict[str, UrdfJoint]:
        return {joint.name: joint for joint in self.joints}


def _base_link(link_names: tuple[str, ...], joints: tuple[UrdfJoint, ...]) -> str | None:
    roots = list(link_names)
    for joint in joints:
        if joint.child not in link_names:
            raise UrdfReadError(f"joint {joint.name}: child link {joint.child!r} is not defined")
        if joint.child not in roots:
            raise UrdfReadError(f"joint {joint.name}: link {joint.child!r} has two parent joints")
        roots.remove(joint.child)
    return roots[0] if roots else None


def _number(text: str, what: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise UrdfReadError(f"{what}: {text!r} is not a number") from None


def _numbers(text: str, count: int, what: str) -> np.ndarray:
    values = np.array([_number(v, what) for v in text.split()])
    if len(values) != count:
        raise UrdfReadError(f"{what} needs {count} numbers, not {text!r}")
    return values


def _euler_sxyz(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """trimesh.transformations.euler_matrix(roll, pitch, yaw, "sxyz"), operation for operation."""
    si, sj, sk = np.sin(roll), np.sin(pitch), np.sin(yaw)
    ci, cj, ck = np.cos(roll), np.cos(pitch), np.cos(yaw)
    cc, cs = ci * ck, ci * sk
    sc, ss = si * ck, si * sk
    M = np.eye(4)
    M[0, 0], M[0, 1], M[0, 2] = cj * ck, sj * sc - cs, sj * cc + ss
    M[1, 0], M[1, 1], M[1, 2] = cj * sk, sj * ss + cc, sj * cs - sc
    M[2, 0], M[2, 1], M[2, 2] = -sj, cj * si, cj * ci
    return M


def _origin(element: etree._Element | None, joint: str) -> np.ndarray | None:
    """yourdfpy's ``compose_matrix(translate=xyz, angles=rpy)``: translation, then rotation."""
    if element is None:
        return None
    xyz = _numbers(element.get("xyz", "0 0 0"), 3, f"joint {joint}: origin xyz")
    rpy = _numbers(element.get("rpy", "0 0 0"), 3, f"joint {joint}: origin rpy")
    translate = np.identity(4)
    translate[:3, 3] = xyz
    M = np.dot(np.dot(np.identity(4), translate), _euler_sxyz(*rpy))
    M /= M[3, 3]
    return M


def _axis(element: etree._Element | None, joint: str) -> np.ndarray:
    if element is None:
        return np.array([1.0, 0, 0])
    return _numbers(element.get("xyz", "1 0 0"), 3, f"joint {joint}: axis xyz")


def _limit(element: etree._Element | None, joint: str) -> JointLimit | None:
    if element is None:
        return None

    def value(name: str) -> float | None:
        text = element.get(name)
        return None if text is None else _number(text, f"joint {joint}: limit {name}")

    return JointLimit(value("effort"), value("velocity"), value("lower"), value("upper"))


def _link_of(element: etree._Element, tag: str, joint: str) -> str:
    found = element.find(tag)
    if found is None or found.get("link") is None:
        raise UrdfReadError(f"joint {joint}: needs <{tag} link=...>")
    return found.get("link")


def _joint(element: etree._Element) -> UrdfJoint:
    name = element.get("name")
    if name is None:
        raise UrdfReadError("a <joint> has no name")
    return UrdfJoint(
        name=name,
        type=element.get("type"),
        parent=_link_of(element, "parent", name),
        child=_link_of(element, "child", name),
        origin=_origin(element.find("origin"), name),
        axis=_axis(element.find("axis"), name),
        limit=_limit(element.find("limit"), name),
    )


def _tree(root: etree._Element) -> JointTree:
    if root.get("name") is None:
        raise UrdfReadError("the <robot> element needs a name")
    names = []
    for link in root.findall("link"):
        if link.get("name") is None:
            raise UrdfReadError("a <link> has no name")
        names.append(link.get("name"))
    link_names = tuple(names)
    joints = tuple(_joint(element) for element in root.findall("joint"))
    return JointTree(
        name=root.get("name"),
        link_names=link_names,
        joints=joints,
        base_link=_base_link(link_names, joints),
    )


def read_joint_tree(path: Path | str) -> JointTree:
    """Read the joints and link names of the URDF at ``path``.

    Raises UrdfReadError with a one-line message, naming the joint where there is one, when the
    file is missing or its joints cannot be read; MalformedXmlError when it is not well-formed
    XML.
    """
    path = Path(path)
    if not os.path.isfile(path):
        raise UrdfReadError(f"{path} is not a file")
    try:
        root = etree.parse(str(path), parser=etree.XMLParser(remove_blank_text=True)).getroot()
    except etree.XMLSyntaxError as exc:
        raise MalformedXmlError(str(exc)) from exc
    return _tree(root)


def joint_tree_of(urdf: Any) -> JointTree:
    """The JointTree of a URDF that yourdfpy has read (a ``yourdfpy.URDF``)."""
    joints = tuple(
        UrdfJoint(
            name=joint.name,
            type=joint.type,
            parent=joint.parent,
            child=joint.child,
            origin=joint.origin,
            axis=joint.axis,
            limit=None
            if joint.limit is None
            else JointLimit(
                joint.limit.effort, joint.limit.velocity, joint.limit.lower, joint.limit.upper
            ),
        )
        for joint in urdf.robot.joints
    )
    link_names = tuple(link.name for link in urdf.robot.links)
    return JointTree(urdf.robot.name, link_names, joints, _base_link(link_names, joints))
