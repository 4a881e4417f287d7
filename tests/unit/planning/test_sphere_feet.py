"""Sphere feet are planned at their true contact: the sphere's centre one radius straight above
the ground target, so its lowest point is on the target whatever the foot link's tilt.

Checked against yourdfpy's FK of the imported URDFs on two robots whose feet tilt with the knee:
a SpotMicro-style one with a 20 mm toe sphere on a toe link tilted at the end of a bent shank,
and a Unitree-style one with a 10 mm foot sphere. The planned ground point, the swing clearance
and the stance contact all come out exact (0.1 mm), where a point fixed on the foot link (what a
foot point used to be) misses by several millimetres.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yourdfpy
from lxml import etree

from app.model.kinematics import forward_kinematics, inverse_kinematics
from app.model.robot import LEGS, Robot, RobotModelError, default_robot, load_robot
from app.planning.gait import GaitPlan, plan, pose_at
from app.robot_import import import_urdf
from tests.support.urdf_samples import Sample
from tests.unit.planning.test_gait_general import sensible_gait

CONTACT_TOLERANCE_M = 1e-4


def _tilted_toes(urdf: str, radius_m: float, tilt_rad: float) -> str:
    """SpotMicro-style toes: each toe link turned by ``tilt_rad`` about its y axis, with a
    collision sphere a little way along the toe's own -z."""
    root = etree.fromstring(urdf.encode())
    for joint in root.iter("joint"):
        if joint.get("type") == "fixed" and joint.find("child").get("link").endswith("_toe_link"):
            joint.find("origin").set("rpy", f"0 {tilt_rad} 0")
    for link in root.iter("link"):
        if link.get("name").endswith("_toe_link"):
            collision = etree.SubElement(link, "collision")
            etree.SubElement(collision, "origin", xyz="0.004 0 -0.006", rpy="0 0 0")
            geometry = etree.SubElement(collision, "geometry")
            etree.SubElement(geometry, "sphere", radius=str(radius_m))
    return etree.tostring(root, encoding="unicode")


LIGHT_KG = {"trunk": 0.8, "hip": 0.06, "thigh": 0.08, "shank": 0.02}
ROBOTS = {
    "spotmicro 20 mm toe": lambda: _tilted_toes(
        Sample(style="spotmicro", knee_bend_rad=0.6, l2_m=0.11, l3_m=0.12, mass_kg=LIGHT_KG).urdf(),
        0.02,
        0.5,
    ),
    "unitree 10 mm foot": lambda: Sample(style="unitree", foot_radius_m=0.01).urdf(),
}


@pytest.fixture(scope="module", params=sorted(ROBOTS))
def imported(request, tmp_path_factory) -> tuple[Robot, yourdfpy.URDF]:
    folder = tmp_path_factory.mktemp("sphere_feet")
    source = folder / "robot.urdf"
    source.write_text(ROBOTS[request.param]())
    saved = import_urdf(source, name="sphere_dog").save(robots_dir=folder / "library")
    robot = load_robot(saved)
    return robot, yourdfpy.URDF.load(str(robot.urdf_path), load_meshes=False)


def _foot_sphere(urdf: yourdfpy.URDF, link: str) -> tuple[np.ndarray, float]:
    """The URDF's own collision sphere on the foot link: its centre (link frame) and radius."""
    spheres = [c for c in urdf.link_map[link].collisions if c.geometry.sphere is not None]
    assert len(spheres) == 1, link
    origin = np.eye(4) if spheres[0].origin is None else spheres[0].origin
    return origin[:3, 3], float(spheres[0].geometry.sphere.radius)


def _world_from_body(body_m: np.ndarray, yaw_rad: float) -> np.ndarray:
    T = np.eye(4)
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = body_m
    return T


def _yourdfpy_feet_world(
    robot: Robot,
    urdf: yourdfpy.URDF,
    angles_rad: np.ndarray,
    body_m: np.ndarray,
    yaw_rad: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(frames, 4, 3) each foot sphere's lowest point in the world by yourdfpy's FK, and where
    the point fixed on the foot link at the zero pose's lowest point of the sphere is."""
    spheres = [_foot_sphere(urdf, link) for link in robot.foot_links]
    urdf.update_cfg(dict.fromkeys(robot.urdf_joint_names, 0.0))
    fixed_points = []
    for link, (centre, radius) in zip(robot.foot_links, spheres, strict=True):
        to_body = robot.root_in_body @ urdf.get_transform(link, urdf.base_link)
        fixed_points.append(centre + radius * (to_body[:3, :3].T @ [0.0, 0.0, -1.0]))
    lowest = np.empty(angles_rad.shape)
    fixed = np.empty(angles_rad.shape)
    for k, q in enumerate(angles_rad):
        urdf.update_cfg(dict(zip(robot.urdf_joint_names, q.reshape(12).tolist(), strict=True)))
        world = _world_from_body(body_m[k], float(yaw_rad[k])) @ robot.root_in_body
        for i, (link, (centre, radius)) in enumerate(zip(robot.foot_links, spheres, strict=True)):
            T = world @ urdf.get_transform(link, urdf.base_link)
            lowest[k, i] = T[:3, :3] @ centre + T[:3, 3] - [0.0, 0.0, radius]
            fixed[k, i] = T[:3, :3] @ fixed_points[i] + T[:3, 3]
    return lowest, fixed


def _check_plan(robot: Robot, urdf: yourdfpy.URDF, gait: GaitPlan) -> None:
    assert gait.feasible, gait.problems[:2]
    lowest, fixed = _yourdfpy_feet_world(
        robot, urdf, gait.joint_angles_rad, gait.body_world_m, gait.body_yaw_rad
    )
    np.testing.assert_allclose(lowest, gait.feet_world_m, atol=CONTACT_TOLERANCE_M)
    # A point fixed on the foot link would not be the contact: the feet really tilt.
    assert np.linalg.norm(fixed - gait.feet_world_m, axis=-1).max() > 0.003
    # Standing feet touch the ground at one point each; swinging feet clear it as planned.
    support = gait.contact
    np.testing.assert_allclose(lowest[support][:, 2], 0.0, atol=CONTACT_TOLERANCE_M)
    clearance = np.where(support, -np.inf, lowest[..., 2]).max(axis=0)
    np.testing.assert_allclose(clearance, gait.params.swing_height_m, atol=CONTACT_TOLERANCE_M)


def test_the_robots_have_sphere_feet(imported):
    robot, urdf = imported
    for i, link in enumerate(robot.foot_links):
        centre, radius = _foot_sphere(urdf, link)
        np.testing.assert_allclose(robot.foot_points_m[i], centre, atol=1e-12)
        assert robot.foot_radius_m[i] == pytest.approx(radius)
    assert robot.foot_radius_m[0] in (pytest.approx(0.02), pytest.approx(0.01))


def test_every_frame_of_a_trot_puts_the_sphere_on_its_planned_point(imported):
    robot, urdf = imported
    params = sensible_gait(robot).updated(keyframes=40)
    _check_plan(robot, urdf, plan(params, robot))


def test_a_turning_trot_lands_its_spheres_too(imported):
    robot, urdf = imported
    params = sensible_gait(robot).updated(keyframes=40, yaw_rate_rad_s=0.3, lateral_stride_m=0.01)
    _check_plan(robot, urdf, plan(params, robot))


def test_the_preview_between_keyframes_is_exact_too(imported):
    robot, urdf = imported
    params = sensible_gait(robot)
    times = np.linspace(0.0, params.period_s, 37)
    pose = pose_at(params, robot, times)
    assert pose.ok.all()
    lowest, _ = _yourdfpy_feet_world(
        robot, urdf, pose.joint_angles_rad, pose.body_world_m, pose.body_yaw_rad
    )
    np.testing.assert_allclose(lowest, pose.feet_world_m, atol=CONTACT_TOLERANCE_M)


def test_fk_and_ik_are_about_the_contact_point(imported):
    robot, _ = imported
    rng = np.random.default_rng(4)
    angles = rng.uniform(robot.joint_lower_rad, robot.joint_upper_rad, size=(50, 4, 3))
    contact = forward_kinematics(angles, robot)
    back = inverse_kinematics(contact, robot)
    solved = back.ok
    assert solved.mean() > 0.5
    again = forward_kinematics(back.angles_rad, robot)
    np.testing.assert_allclose(again[solved], contact[solved], atol=1e-9)


def test_the_stance_height_stands_the_spheres_on_the_ground(imported):
    robot, urdf = imported
    stance = robot.stance_anchor_m.copy()
    stance[:, 2] = -robot.default_body_height_m
    ik = inverse_kinematics(stance, robot)
    assert ik.ok.all()
    lowest, _ = _yourdfpy_feet_world(
        robot, urdf, ik.angles_rad[None], np.array([[0.0, 0.0, robot.default_body_height_m]]), [0]
    )
    np.testing.assert_allclose(lowest[0, :, 2], 0.0, atol=1e-9)


def test_the_built_in_robot_keeps_point_feet():
    robot = default_robot()
    assert not robot.sphere_feet and robot.paper is not None
    np.testing.assert_array_equal(robot.foot_contact_offset_m, 0.0)


def _robot_json_with(folder: Path, feet: dict) -> Path:
    source = default_robot().urdf_path.parent
    (folder / "little_quadruped.urdf").write_text((source / "little_quadruped.urdf").read_text())
    settings = json.loads((source / "robot.json").read_text())
    settings["feet"] = feet
    (folder / "robot.json").write_text(json.dumps(settings))
    return folder


def test_robot_json_gives_a_sphere_foot_by_centre_and_radius(tmp_path):
    feet = {leg: {"xyz_m": [0.0, 0.0, 0.009], "radius_m": 0.009} for leg in LEGS}
    robot = load_robot(_robot_json_with(tmp_path, feet))
    np.testing.assert_allclose(robot.foot_radius_m, 0.009)
    # Legs straight down, the sphere's lowest point is the built-in robot's foot point.
    zero = np.zeros((4, 3))
    np.testing.assert_allclose(
        forward_kinematics(zero, robot), forward_kinematics(zero, default_robot()), atol=1e-12
    )
    # Elsewhere the contact is the centre less the radius, and the IK finds it again.
    angles = np.random.default_rng(2).uniform(-0.5, 0.5, size=(30, 4, 3))
    contact = forward_kinematics(angles, robot)
    ik = inverse_kinematics(contact, robot)
    assert ik.ok.all()
    np.testing.assert_allclose(forward_kinematics(ik.angles_rad, robot), contact, atol=1e-9)


@pytest.mark.parametrize("radius", [-0.01, "big", True, 0.6])
def test_a_bad_foot_radius_is_one_line(tmp_path, radius):
    feet = {"LF": {"radius_m": radius}}
    with pytest.raises(RobotModelError, match=r"^robot.json: feet.LF.radius_m must be a radius"):
        load_robot(_robot_json_with(tmp_path, feet))
