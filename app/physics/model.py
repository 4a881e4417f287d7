"""The MuJoCo model of a robot, built in code from its URDF so the URDF stays the single source.

Every link becomes a body with the URDF's ``<inertial>`` (mass, centre of mass, full inertia),
every revolute joint a hinge with the URDF's origin, axis and limits, and every ``<collision>``
box, sphere or cylinder a geom (meshes are skipped). The URDF's root link gets a free joint, the
world a ground plane. Each foot is the collision sphere of its foot link nearest the foot point
(for a link without one, a sphere of the foot's radius centred on the foot point, 1 cm for a
point foot) and a site at the foot point (a sphere foot's centre).
The 12 leg joints keep the URDF's names (``Robot.joint_map``); each gets a position actuator,
named by Trotter's joint name, modelled on the robot's hobby servo
(``app.model.robot.ServoSpec``), a DC motor behind a proportional position loop:

    drive  = clip(kp · (target - angle), -stall, +stall)    the <position> actuator
    torque = drive - kv · speed                             kv as joint damping (back-EMF)

with kp = stall / full-torque error and kv = stall / top speed by default, so an unloaded servo
tops out at the datasheet speed and a stalled one gives the datasheet torque. The motor's rotor
inertia, reflected through the gearbox, is the joint armature.

A ``MassDistribution`` perturbs the URDF's masses for a check against model error: every link's
mass and inertia scaled, a payload spread over the base link like its own mass, and the base
link's centre of mass moved so that the whole robot's moves by ``com_offset_m``. The default
changes nothing and writes the same MJCF text.

Only robot-against-ground contacts exist (contype/conaffinity): the leg links overlap the body
and each other at the joints by design, so self-collision is off.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import mujoco
import numpy as np
import numpy.typing as npt

from app.model.errors import RobotModelError
from app.model.geometry import LEGS, Robot
from app.model.urdf_loading import load_urdf
from app.physics.metrics import quat_multiply
from app.physics.mujoco_log import route_warnings
from app.physics.settings import MassDistribution

if TYPE_CHECKING:
    import yourdfpy

GROUND_GEOM = "ground"
BASE_JOINT = "base_free"
# A point foot's link without a collision sphere gets one this big, centred on the foot point (m).
DEFAULT_FOOT_RADIUS_M = 0.01
# Contact filter: a pair collides when (contype1 & conaffinity2) or (contype2 & conaffinity1).
_ROBOT_CONTYPE, _ROBOT_CONAFFINITY = 0, 1
_GROUND_CONTYPE, _GROUND_CONAFFINITY = 1, 0


@dataclass(frozen=True)
class ContactSettings:
    """Ground contact: Coulomb friction between the feet (and body) and the ground."""

    friction: float = 0.8  # sliding friction coefficient (rubber foot on a hard floor)
    torsional_friction_m: float = 0.005  # MuJoCo's spin friction (m)
    rolling_friction_m: float = 0.0001  # MuJoCo's rolling friction (m)


def _link_mass_kg(link: yourdfpy.Link) -> float:
    """The link's mass; 0 for a link with none (allowed only where it is welded)."""
    inertial = link.inertial
    if inertial is None or inertial.mass is None or inertial.mass <= 0:
        return 0.0
    return float(inertial.mass)


def robot_mass_kg(robot: Robot) -> float:
    """The robot's total mass from its URDF links (kg)."""
    urdf = load_urdf(robot.urdf_path)
    return sum(_link_mass_kg(link) for link in urdf.robot.links)


def _fmt(values: npt.ArrayLike) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.atleast_1d(values))


def _pose_attributes(transform: np.ndarray | None) -> dict[str, str]:
    T = np.eye(4) if transform is None else np.asarray(transform, dtype=float)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T[:3, :3]).reshape(9))
    attributes = {"pos": _fmt(T[:3, 3])}
    if not np.allclose(quat, (1.0, 0.0, 0.0, 0.0)):
        attributes["quat"] = _fmt(quat)
    return attributes


def _inertial(
    body: ET.Element,
    link: yourdfpy.Link,
    moves: bool,
    scale: float = 1.0,
    com_shift_m: np.ndarray | None = None,
) -> None:
    """The link's ``<inertial>``: mass and inertia times ``scale``, its CoM moved by the shift.

    A link welded to its parent (or the root) may have none."""
    mass = _link_mass_kg(link)
    inertial = link.inertial
    if inertial is None or mass <= 0:
        if not moves:
            return
        raise RobotModelError(f"link {link.name}: needs an <inertial> with a positive mass")
    inertia = np.asarray(inertial.inertia, dtype=float)
    origin = None if inertial.origin is None else np.array(inertial.origin, dtype=float)
    if scale != 1.0:
        mass, inertia = mass * scale, inertia * scale
    if com_shift_m is not None:
        origin = np.eye(4) if origin is None else origin
        origin[:3, 3] += com_shift_m
    ET.SubElement(
        body,
        "inertial",
        {
            "mass": _fmt(mass),
            "fullinertia": _fmt(
                [inertia[k] for k in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))]
            ),
            **_pose_attributes(origin),
        },
    )


def _geom_attributes(contact: ContactSettings) -> dict[str, str]:
    return {
        "contype": str(_ROBOT_CONTYPE),
        "conaffinity": str(_ROBOT_CONAFFINITY),
        "condim": "3",
        "friction": _fmt(
            [contact.friction, contact.torsional_friction_m, contact.rolling_friction_m]
        ),
    }


def _has_sphere(link: yourdfpy.Link) -> bool:
    return any(collision.geometry.sphere is not None for collision in link.collisions)


def _base_perturbation(
    urdf: yourdfpy.URDF, robot: Robot, mass: MassDistribution
) -> tuple[float, np.ndarray | None]:
    """The base link's mass factor and CoM shift that realise ``mass`` for the whole robot."""
    base = _link_mass_kg(urdf.link_map[robot.base_link]) * mass.mass_scale
    total = sum(_link_mass_kg(link) for link in urdf.robot.links) * mass.mass_scale
    carried = base + mass.payload_kg
    factor = mass.mass_scale * carried / base
    # Moving the base link's CoM by d moves the whole robot's by d · m_base / m_total.
    shift = np.asarray(mass.com_offset_m, dtype=float) * (total + mass.payload_kg) / carried
    return factor, (shift if shift.any() else None)


def _collision_geoms(body: ET.Element, link: yourdfpy.Link, contact: ContactSettings) -> None:
    for k, collision in enumerate(link.collisions):
        geometry = collision.geometry
        if geometry.box is not None:
            shape = {"type": "box", "size": _fmt(np.asarray(geometry.box.size) / 2.0)}
        elif geometry.sphere is not None:
            shape = {"type": "sphere", "size": _fmt(geometry.sphere.radius)}
        elif geometry.cylinder is not None:
            cylinder = geometry.cylinder
            shape = {"type": "cylinder", "size": _fmt([cylinder.radius, cylinder.length / 2.0])}
        else:
            continue  # meshes: the physics check uses primitive shapes only
        ET.SubElement(
            body,
            "geom",
            {
                "name": f"{link.name}_collision{k}",
                **_geom_attributes(contact),
                **shape,
                **_pose_attributes(collision.origin),
            },
        )


def _hinge(body: ET.Element, joint: yourdfpy.Joint, robot: Robot) -> None:
    servo = robot.servo
    attributes = {
        "name": joint.name,
        "type": "hinge",
        "axis": _fmt(joint.axis),
        "damping": _fmt(servo.effective_damping_nm_s_per_rad),
        "armature": _fmt(servo.armature_kg_m2),
    }
    if joint.type == "revolute":
        attributes["range"] = _fmt([joint.limit.lower, joint.limit.upper])
    ET.SubElement(body, "joint", **attributes)


def mjcf_from_robot(
    robot: Robot,
    contact: ContactSettings | None = None,
    timestep_s: float = 0.001,
    mass: MassDistribution | None = None,
) -> str:
    """The MJCF text of ``robot``: URDF bodies, a free base, a ground plane, 12 servos."""
    contact = contact or ContactSettings()
    mass = mass or MassDistribution()
    urdf = load_urdf(robot.urdf_path)
    base_factor, base_shift = 1.0, None
    if not mass.is_nominal:
        base_factor, base_shift = _base_perturbation(urdf, robot, mass)
    children: dict[str, list] = {}
    for joint in urdf.robot.joints:
        children.setdefault(joint.parent, []).append(joint)

    root = ET.Element("mujoco", model=urdf.robot.name or robot.name)
    ET.SubElement(root, "compiler", angle="radian", autolimits="true", inertiafromgeom="false")
    ET.SubElement(root, "option", timestep=_fmt(timestep_s), integrator="implicitfast")
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(
        world,
        "geom",
        name=GROUND_GEOM,
        type="plane",
        size="0 0 0.05",
        contype=str(_GROUND_CONTYPE),
        conaffinity=str(_GROUND_CONAFFINITY),
        condim="3",
        friction=_fmt([contact.friction, contact.torsional_friction_m, contact.rolling_friction_m]),
    )

    def add_link(parent: ET.Element, link_name: str, joint: yourdfpy.Joint | None) -> None:
        link = urdf.link_map[link_name]
        pose = _pose_attributes(None if joint is None else joint.origin)
        body = ET.SubElement(parent, "body", {"name": link_name, **pose})
        if joint is None:
            ET.SubElement(body, "freejoint", name=BASE_JOINT)
        elif joint.type in ("revolute", "continuous"):
            _hinge(body, joint, robot)
        elif joint.type != "fixed":
            raise RobotModelError(f"joint {joint.name}: type {joint.type!r} is not supported")
        moves = joint is not None and joint.type != "fixed"
        if link_name == robot.base_link:
            _inertial(body, link, moves, base_factor, base_shift)
        else:
            _inertial(body, link, moves, mass.mass_scale)
        _collision_geoms(body, link, contact)
        for i in [k for k, foot in enumerate(robot.foot_links) if foot == link_name]:
            point = _fmt(robot.foot_points_m[i])
            ET.SubElement(body, "site", name=foot_site(i), pos=point, size="0.002")
            if not _has_sphere(link):
                ET.SubElement(
                    body,
                    "geom",
                    {
                        "name": f"{LEGS[i]}_foot_sphere",
                        "type": "sphere",
                        "size": _fmt(robot.foot_radius_m[i] or DEFAULT_FOOT_RADIUS_M),
                        "pos": point,
                        **_geom_attributes(contact),
                    },
                )
        for child in children.get(link_name, []):
            add_link(body, child.child, child)

    add_link(world, urdf.base_link, None)

    servo = robot.servo
    actuators = ET.SubElement(root, "actuator")
    names = zip(robot.joint_names, robot.urdf_joint_names, strict=True)
    for k, (name, urdf_name) in enumerate(names):
        i, j = divmod(k, 3)
        ET.SubElement(
            actuators,
            "position",
            name=name,
            joint=urdf_name,
            kp=_fmt(servo.stiffness_nm_per_rad),
            forcerange=_fmt([-servo.stall_torque_nm, servo.stall_torque_nm]),
            ctrlrange=_fmt([robot.joint_lower_rad[i, j], robot.joint_upper_rad[i, j]]),
        )
    return ET.tostring(root, encoding="unicode")


def foot_site(leg_index: int) -> str:
    """The MJCF site at a leg's foot point."""
    return f"{LEGS[leg_index]}_foot_point"


@dataclass(frozen=True)
class QuadrupedModel:
    """A compiled MuJoCo model of the robot plus the indices the simulation reads."""

    robot: Robot
    model: mujoco.MjModel
    contact: ContactSettings

    @cached_property
    def joint_qpos_index(self) -> np.ndarray:
        """(12,) qpos addresses of the joints in ``Robot.joint_names`` order."""
        return np.array(
            [self.model.joint(name).qposadr[0] for name in self.robot.urdf_joint_names], dtype=int
        )

    @cached_property
    def joint_dof_index(self) -> np.ndarray:
        return np.array(
            [self.model.joint(name).dofadr[0] for name in self.robot.urdf_joint_names], dtype=int
        )

    @cached_property
    def actuator_index(self) -> np.ndarray:
        return np.array(
            [self.model.actuator(name).id for name in self.robot.joint_names], dtype=int
        )

    @cached_property
    def base_body(self) -> int:
        return int(self.model.jnt_bodyid[self.model.joint(BASE_JOINT).id])

    @cached_property
    def foot_geoms(self) -> np.ndarray:
        """(4,) the sphere geom of each foot link nearest its foot point, in ``LEGS`` order."""
        ids = []
        for i in range(4):
            body = self.foot_bodies[i]
            spheres = [
                g
                for g in range(self.model.ngeom)
                if self.model.geom_bodyid[g] == body
                and self.model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
            ]
            point = self.robot.foot_points_m[i]
            ids.append(min(spheres, key=lambda g: np.linalg.norm(self.model.geom_pos[g] - point)))
        return np.array(ids, dtype=int)

    @cached_property
    def foot_radius_m(self) -> np.ndarray:
        return self.model.geom_size[self.foot_geoms, 0].copy()

    @cached_property
    def foot_bodies(self) -> np.ndarray:
        return np.array([self.model.body(link).id for link in self.robot.foot_links], dtype=int)

    @cached_property
    def foot_sites(self) -> np.ndarray:
        """(4,) the site at each foot point, in ``LEGS`` order."""
        return np.array([self.model.site(foot_site(i)).id for i in range(4)], dtype=int)

    @cached_property
    def root_in_body(self) -> np.ndarray | None:
        """(4, 4) the free body (the URDF's root) in Trotter's body frame; None: the same."""
        pose = self.robot.root_in_body
        return None if np.array_equal(pose, np.eye(4)) else pose

    def root_quat_wxyz(self) -> np.ndarray:
        """The free body's orientation (w, x, y, z) when the body frame is the world's."""
        quat = np.array([1.0, 0.0, 0.0, 0.0])
        if self.root_in_body is not None:
            mujoco.mju_mat2Quat(quat, np.ascontiguousarray(self.root_in_body[:3, :3]).reshape(9))
        return quat

    def body_pose(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Trotter's body frame in the world, (..., 3) and (..., 4) wxyz, from free-body qpos."""
        position, quat = qpos[..., :3], qpos[..., 3:7]
        if self.root_in_body is None:
            return position, quat
        body_in_root = np.linalg.inv(self.root_in_body)
        turn = np.zeros(4)
        mujoco.mju_mat2Quat(turn, np.ascontiguousarray(body_in_root[:3, :3]).reshape(9))
        w, x, y, z = np.moveaxis(quat, -1, 0)
        rotation = np.stack(
            [
                np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
            ],
            axis=-2,
        )
        return position + rotation @ body_in_root[:3, 3], quat_multiply(quat, turn)

    @cached_property
    def ground_geom(self) -> int:
        return int(self.model.geom(GROUND_GEOM).id)

    @cached_property
    def body_geom_mask(self) -> np.ndarray:
        """(ngeom,) bool: the body's geoms, on the free body and the links welded to it (not
        the legs): their ground contact means the robot fell."""
        welded = self.model.body_weldid[self.model.geom_bodyid]
        mask = welded == self.model.body_weldid[self.base_body]
        mask[self.ground_geom] = False
        return mask


def build_model(
    robot: Robot,
    contact: ContactSettings | None = None,
    timestep_s: float = 0.001,
    mass: MassDistribution | None = None,
) -> QuadrupedModel:
    """Compile the robot's MuJoCo model (a fresh one per call: MjModel is not shared)."""
    route_warnings()
    contact = contact or ContactSettings()
    xml = mjcf_from_robot(robot, contact, timestep_s, mass)
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise RobotModelError(f"{robot.urdf_path.name}: MuJoCo cannot compile it ({exc})") from exc
    return QuadrupedModel(robot=robot, model=model, contact=contact)
