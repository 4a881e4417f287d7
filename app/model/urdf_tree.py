"""Read a URDF document into links and joints, refusing what is not one robot tree.

The document is parsed with lxml without entity expansion or network access. Every number is
checked where it is read, so a malformed attribute is refused naming its element; the tree
checks refuse duplicate names, joints to undefined links, a link with two parents, a joint
cycle and a second root link. The parsed elements are kept, so the importer can rewrite the
document (mesh paths, inertias) without losing what it does not read (Gazebo tags,
transmissions). Planning reads the joints and the inertials through it too
(``app.model.urdf_loading``): origins are composed as yourdfpy composes them (translation, then
``trimesh.transformations.euler_matrix(roll, pitch, yaw, "sxyz")``, operation for operation), so
the numbers are yourdfpy's to the last bit, as the physics model (which reads the URDF with
yourdfpy) has them. Errors are one line naming the file and the element (``UrdfTreeError``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from lxml import etree

from app.core.errors import UserError
from app.model.errors import one_line

MOVING_TYPES = ("revolute", "continuous", "prismatic", "floating", "planar")
JOINT_TYPES = ("fixed", *MOVING_TYPES)
MAX_DOCUMENT_BYTES = 32 * 1024 * 1024


class UrdfTreeError(UserError, ValueError):
    """A URDF that is not one robot tree, or a value in it that cannot be read; one line."""


class MalformedXmlError(UrdfTreeError):
    """The document is not well-formed XML (``parse_document`` may recover what lxml can)."""


@dataclass(frozen=True, eq=False)
class Geometry:
    """One ``<visual>`` or ``<collision>``: its shape in the link frame."""

    kind: str  # "box" | "cylinder" | "sphere" | "mesh" | "capsule"
    origin: np.ndarray  # 4x4, link frame
    size_m: tuple[float, ...]  # box: (x, y, z); cylinder/capsule: (radius, length); sphere: (r,)
    filename: str | None  # mesh only
    scale: tuple[float, float, float]  # mesh only
    element: etree._Element  # the <visual> or <collision>
    role: str  # "visual" | "collision"


@dataclass(frozen=True, eq=False)
class Inertial:
    mass_kg: float
    origin: np.ndarray  # 4x4, link frame
    inertia: np.ndarray | None  # 3x3 in the inertial frame; None when <inertia> is missing
    element: etree._Element


@dataclass(frozen=True, eq=False)
class Link:
    name: str
    inertial: Inertial | None
    visuals: tuple[Geometry, ...]
    collisions: tuple[Geometry, ...]
    element: etree._Element


@dataclass(frozen=True, eq=False)
class Joint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # 4x4, parent link frame
    axis: np.ndarray  # unit vector in the joint (child) frame
    lower: float | None
    upper: float | None
    effort: float | None
    velocity: float | None
    mimic: bool
    element: etree._Element

    @property
    def moves(self) -> bool:
        return self.type in MOVING_TYPES


@dataclass(frozen=True, eq=False)
class UrdfTree:
    """A checked robot tree: every link but the root is the child of exactly one joint."""

    name: str
    root: str
    links: dict[str, Link]
    joints: dict[str, Joint]
    document: etree._ElementTree
    child_joints: dict[str, tuple[Joint, ...]] = field(default_factory=dict)
    parent_joint: dict[str, Joint] = field(default_factory=dict)

    def moving_joints(self) -> list[Joint]:
        return [joint for joint in self.joints.values() if joint.moves]


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF ``rpy``: roll about x, then pitch about y, then yaw about z, all fixed axes; as
    trimesh.transformations.euler_matrix(roll, pitch, yaw, "sxyz") computes it (yourdfpy's),
    operation for operation."""
    si, sj, sk = np.sin(roll), np.sin(pitch), np.sin(yaw)
    ci, cj, ck = np.cos(roll), np.cos(pitch), np.cos(yaw)
    cc, cs = ci * ck, ci * sk
    sc, ss = si * ck, si * sk
    return np.array(
        [
            [cj * ck, sj * sc - cs, sj * cc + ss],
            [cj * sk, sj * ss + cc, sj * cs - sc],
            [-sj, cj * si, cj * ci],
        ]
    )


def _floats(
    text: str | None, count: int, where: str, default: tuple[float, ...] | None = None
) -> tuple[float, ...]:
    if text is None:
        if default is None:
            raise UrdfTreeError(f"{where} is missing")
        return default
    parts = text.split()
    try:
        values = tuple(float(part) for part in parts)
    except ValueError:
        raise UrdfTreeError(f"{where} {text.strip()[:40]!r} is not {count} numbers") from None
    if len(values) != count:
        raise UrdfTreeError(f"{where} {text.strip()[:40]!r} is not {count} numbers")
    if not all(math.isfinite(v) for v in values):
        raise UrdfTreeError(f"{where} {text.strip()[:40]!r} is not finite")
    return values


def _float(text: str | None, where: str, default: float | None = None) -> float | None:
    if text is None:
        return default
    return _floats(text, 1, where)[0]


def _origin(element: etree._Element | None, where: str) -> np.ndarray:
    T = np.eye(4)
    if element is None:
        return T
    xyz = _floats(element.get("xyz"), 3, f"{where} origin xyz", (0.0, 0.0, 0.0))
    rpy = _floats(element.get("rpy"), 3, f"{where} origin rpy", (0.0, 0.0, 0.0))
    T[:3, :3] = rpy_matrix(*rpy)
    T[:3, 3] = xyz
    return T


def _geometry(element: etree._Element, role: str, link: str) -> Geometry | None:
    where = f"link {link}: {role}"
    geometry = element.find("geometry")
    if geometry is None:
        raise UrdfTreeError(f"{where} has no <geometry>")
    shapes = [child for child in geometry if isinstance(child.tag, str)]
    if len(shapes) != 1:
        raise UrdfTreeError(f"{where} <geometry> needs exactly one shape")
    shape = shapes[0]
    origin = _origin(element.find("origin"), where)
    kind = shape.tag
    scale = (1.0, 1.0, 1.0)
    filename = None
    if kind == "box":
        size = _floats(shape.get("size"), 3, f"{where} box size")
    elif kind in ("cylinder", "capsule"):
        radius = _float(shape.get("radius"), f"{where} {kind} radius")
        length = _float(shape.get("length"), f"{where} {kind} length")
        if radius is None or length is None:
            raise UrdfTreeError(f"{where} {kind} needs radius and length")
        size = (radius, length)
    elif kind == "sphere":
        radius = _float(shape.get("radius"), f"{where} sphere radius")
        if radius is None:
            raise UrdfTreeError(f"{where} sphere needs a radius")
        size = (radius,)
    elif kind == "mesh":
        filename = (shape.get("filename") or "").strip()
        if not filename:
            raise UrdfTreeError(f"{where} mesh has no filename")
        sx, sy, sz = _floats(shape.get("scale"), 3, f"{where} mesh scale", (1.0, 1.0, 1.0))
        scale = (sx, sy, sz)
        size = ()
    else:
        raise UrdfTreeError(f"{where} shape <{kind}> is not box, cylinder, sphere or mesh")
    if any(v < 0 for v in size) or (kind != "mesh" and not all(v > 0 for v in size)):
        raise UrdfTreeError(f"{where} {kind} size must be positive")
    return Geometry(kind, origin, size, filename, scale, element, role)


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _inertial(element: etree._Element | None, link: str) -> Inertial | None:
    if element is None:
        return None
    where = f"link {link}: inertial"
    mass_element = element.find("mass")
    mass = _float(None if mass_element is None else mass_element.get("value"), f"{where} mass")
    if mass is None:
        mass = 0.0
    if mass < 0:
        raise UrdfTreeError(f"{where} mass {mass} is negative")
    inertia_element = element.find("inertia")
    inertia = None
    if inertia_element is not None:
        values = {
            key: _float(inertia_element.get(key), f"{where} inertia {key}", 0.0)
            for key in _INERTIA_KEYS
        }
        inertia = np.array(
            [
                [values["ixx"], values["ixy"], values["ixz"]],
                [values["ixy"], values["iyy"], values["iyz"]],
                [values["ixz"], values["iyz"], values["izz"]],
            ]
        )
    return Inertial(mass, _origin(element.find("origin"), where), inertia, element)


def _link(element: etree._Element) -> Link:
    name = element.get("name")
    if not name:
        raise UrdfTreeError("a <link> has no name")
    visuals = tuple(
        g for g in (_geometry(v, "visual", name) for v in element.findall("visual")) if g
    )
    collisions = tuple(
        g for g in (_geometry(c, "collision", name) for c in element.findall("collision")) if g
    )
    return Link(name, _inertial(element.find("inertial"), name), visuals, collisions, element)


def _named_link(element: etree._Element) -> Link:
    name = element.get("name")
    if not name:
        raise UrdfTreeError("a <link> has no name")
    return Link(name, None, (), (), element)


def _joint(element: etree._Element) -> Joint:
    name = element.get("name")
    if not name:
        raise UrdfTreeError("a <joint> has no name")
    where = f"joint {name}"
    kind = element.get("type")
    if kind not in JOINT_TYPES:
        raise UrdfTreeError(f"{where}: type {kind!r} is not one of {', '.join(JOINT_TYPES)}")
    ends = {}
    for end in ("parent", "child"):
        tag = element.find(end)
        link = None if tag is None else tag.get("link")
        if not link:
            raise UrdfTreeError(f"{where}: needs <{end} link=...>")
        ends[end] = link
    axis = np.array(_floats(_attr(element, "axis", "xyz"), 3, f"{where}: axis", (1.0, 0.0, 0.0)))
    norm = float(np.linalg.norm(axis))
    if kind != "fixed":
        if norm < 1e-9:
            raise UrdfTreeError(f"{where}: axis is zero")
        axis = axis / norm
    limit = element.find("limit")
    lower = upper = effort = velocity = None
    if limit is not None:
        lower = _float(limit.get("lower"), f"{where}: limit lower")
        upper = _float(limit.get("upper"), f"{where}: limit upper")
        effort = _float(limit.get("effort"), f"{where}: limit effort")
        velocity = _float(limit.get("velocity"), f"{where}: limit velocity")
    return Joint(
        name=name,
        type=kind,
        parent=ends["parent"],
        child=ends["child"],
        origin=_origin(element.find("origin"), f"{where}:"),
        axis=axis,
        lower=lower,
        upper=upper,
        effort=effort,
        velocity=velocity,
        mimic=element.find("mimic") is not None,
        element=element,
    )


def _attr(element: etree._Element, tag: str, attribute: str) -> str | None:
    child = element.find(tag)
    return None if child is None else child.get(attribute)


def parse_document(data: bytes, label: str, recover: bool = False) -> etree._ElementTree:
    """Parse URDF bytes safely (no entities, no network); ``label`` names the file in errors.
    ``recover``: read what lxml can recover of a document that is not well-formed XML, as
    yourdfpy does."""
    if len(data) > MAX_DOCUMENT_BYTES:
        raise UrdfTreeError(f"{label}: larger than {MAX_DOCUMENT_BYTES >> 20} MiB")
    parser = etree.XMLParser(
        resolve_entities=False,
        no_network=True,
        huge_tree=False,
        remove_blank_text=True,
        recover=recover,
    )
    try:
        root = etree.fromstring(data, parser)
        if root is None:  # nothing recovered
            raise etree.XMLSyntaxError("no element recovered", None, 0, 0)
        document = etree.ElementTree(root)
    except etree.XMLSyntaxError as exc:
        raise MalformedXmlError(f"{label}: malformed XML ({one_line(exc)})") from None
    except ValueError as exc:
        raise UrdfTreeError(f"{label}: not readable as XML ({one_line(exc)})") from None
    if document.docinfo.internalDTD is not None:
        raise UrdfTreeError(f"{label}: a DOCTYPE with entities is not accepted")
    return document


def _ancestors_cycle(
    joints: dict[str, Joint], parent_joint: dict[str, Joint], start: str
) -> list[str]:
    """The joint names around the cycle reached from link ``start`` going up."""
    seen: list[str] = []
    link = start
    while link in parent_joint:
        joint = parent_joint[link]
        if joint.name in seen:
            return seen[seen.index(joint.name) :]
        seen.append(joint.name)
        link = joint.parent
    return seen


def tree_from_document(
    document: etree._ElementTree, label: str, *, link_contents: bool = True, one_root: bool = True
) -> UrdfTree:
    """Links and joints of a parsed document, with the tree checks; errors name the element.

    ``link_contents`` False reads only the links' names (no inertial, visual or collision: what
    planning's joint tree needs, so a link it never looks at cannot stop it). ``one_root`` False
    lets links that no joint reaches stand as further roots (yourdfpy's reading; the tree's
    ``root`` is then the first such link), so the robot model can name the joint that is missing.
    """
    root_element = document.getroot()
    if root_element.tag != "robot":
        raise UrdfTreeError(f"{label}: the top element is <{root_element.tag}>, not <robot>")
    try:
        links: dict[str, Link] = {}
        for element in root_element.findall("link"):
            link = _link(element) if link_contents else _named_link(element)
            if link.name in links:
                raise UrdfTreeError(f"link {link.name} is defined twice")
            links[link.name] = link
        joints: dict[str, Joint] = {}
        for element in root_element.findall("joint"):
            joint = _joint(element)
            if joint.name in joints:
                raise UrdfTreeError(f"joint {joint.name} is defined twice")
            joints[joint.name] = joint
    except UrdfTreeError as exc:
        raise UrdfTreeError(f"{label}: {exc}") from None
    if not links:
        raise UrdfTreeError(f"{label}: the robot has no <link>")

    parent_joint: dict[str, Joint] = {}
    child_joints: dict[str, list[Joint]] = {name: [] for name in links}
    for joint in joints.values():
        for end in (joint.parent, joint.child):
            if end not in links:
                raise UrdfTreeError(f"{label}: joint {joint.name}: link {end} is not defined")
        if joint.parent == joint.child:
            raise UrdfTreeError(
                f"{label}: joint {joint.name}: its parent and child are both link {joint.child}"
            )
        if joint.child in parent_joint:
            other = parent_joint[joint.child].name
            raise UrdfTreeError(
                f"{label}: link {joint.child} is the child of two joints, {other} and "
                f"{joint.name} (a joint cycle or a second parent)"
            )
        parent_joint[joint.child] = joint
        child_joints[joint.parent].append(joint)

    roots = [name for name in links if name not in parent_joint]
    if not roots:
        cycle = _ancestors_cycle(joints, parent_joint, next(iter(links)))
        raise UrdfTreeError(f"{label}: the joints form a cycle ({' -> '.join(cycle)})")
    if len(roots) > 1 and one_root:
        raise UrdfTreeError(
            f"{label}: two base links, {roots[0]} and {roots[1]}: every link but the base must "
            "be the child of a joint"
        )
    reached = set(roots)
    stack = list(roots)
    while stack:
        for joint in child_joints[stack.pop()]:
            reached.add(joint.child)
            stack.append(joint.child)
    if len(reached) != len(links):
        stray = next(name for name in links if name not in reached)
        cycle = _ancestors_cycle(joints, parent_joint, stray)
        raise UrdfTreeError(f"{label}: the joints form a cycle ({' -> '.join(cycle)})")
    return UrdfTree(
        name=root_element.get("name") or "",
        root=roots[0],
        links=links,
        joints=joints,
        document=document,
        child_joints={name: tuple(js) for name, js in child_joints.items()},
        parent_joint=parent_joint,
    )
