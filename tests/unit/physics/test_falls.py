"""Falls are judged by what a fall is: the body's attitude and height, or the body itself
touching down. A leg grazing the ground beside its own foot is not a fall, and no stand-in shape
of the importer reaches past a foot's contact sphere.

The robots are Mini Pupper-sized imports (legs about 11 cm, 0.6 kg, SG90-class servos) whose
feet are a missing mesh, a box, a sphere or a found mesh, at the end of short and long shins;
the gait is a hand-picked one for the Mini Pupper (body 7 cm, stride 3 cm, swing 1.5 cm,
period 0.5 s).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yourdfpy

from app.model.robot import LEGS, Robot, load_robot
from app.physics import SimulationSettings, simulate
from app.physics.metrics import FALL_HEIGHT_SHARE, compute_metrics
from app.planning.gait import GaitParams, plan
from app.robot_import import import_urdf
from tests.unit.physics.test_metrics import _about, _standing_record

PUPPER_GAIT = GaitParams(
    body_height_m=0.07, stride_m=0.03, swing_height_m=0.015, period_s=0.5, keyframes=20
)
SIDES = {"LF": (1, 1), "RF": (1, -1), "RH": (-1, -1), "LH": (-1, 1)}


@dataclass(frozen=True)
class Pupper:
    """A Mini Pupper-sized quadruped: hips at (±b, ±w), a lateral hip offset, thigh and shin
    straight down at zero, a foot link fixed at the shin's end holding ``foot``: a ``missing``
    mesh (foot.stl, not shipped), a 16 mm ``box``, a 10 mm ``sphere`` or a found ``mesh``.
    Every other link's meshes are missing, so the importer gives them stand-ins."""

    foot: str = "missing"
    thigh_m: float = 0.05
    shin_m: float = 0.06
    b_m: float = 0.06
    w_m: float = 0.04
    hip_offset_m: float = 0.02

    def _inertial(self, mass: float, size: tuple[float, float, float], z: float = 0.0) -> str:
        x, y, h = size
        i = (mass * (y * y + h * h) / 12, mass * (x * x + h * h) / 12, mass * (x * x + y * y) / 12)
        return (
            f'<inertial><origin xyz="0 0 {z}"/><mass value="{mass}"/><inertia ixx="{i[0]:.3e}" '
            f'ixy="0" ixz="0" iyy="{i[1]:.3e}" iyz="0" izz="{i[2]:.3e}"/></inertial>'
        )

    @staticmethod
    def _missing(part: str) -> str:
        mesh = f'<geometry><mesh filename="meshes/{part}.stl"/></geometry>'
        return f"<visual>{mesh}</visual><collision>{mesh}</collision>"

    def _foot(self) -> str:
        shape = {
            "missing": None,
            "box": '<box size="0.016 0.016 0.016"/>',
            "sphere": '<sphere radius="0.01"/>',
            "mesh": '<mesh filename="meshes/found_foot.stl"/>',
        }[self.foot]
        if shape is None:
            return self._missing("foot")
        geometry = f"<geometry>{shape}</geometry>"
        return f"<visual>{geometry}</visual><collision>{geometry}</collision>"

    @staticmethod
    def _joint(name: str, parent: str, child: str, xyz: str, axis: str, limits: str) -> str:
        return (
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}"/><axis xyz="{axis}"/>'
            f'<limit lower="{limits.split()[0]}" upper="{limits.split()[1]}" effort="0.2" '
            'velocity="10"/></joint>'
        )

    def urdf(self) -> str:
        parts = [
            f'<link name="base_link">{self._missing("body")}'
            f"{self._inertial(0.38, (0.2, 0.1, 0.05))}</link>"
        ]
        for leg, (sx, sy) in SIDES.items():
            p = leg.lower()
            parts += [
                self._joint(
                    f"{p}_hip_joint",
                    "base_link",
                    f"{p}_hip",
                    f"{sx * self.b_m} {sy * self.w_m} 0",
                    "1 0 0",
                    "-0.8 0.8",
                ),
                f'<link name="{p}_hip">{self._missing("hip")}'
                f"{self._inertial(0.025, (0.03, 0.02, 0.02))}</link>",
                self._joint(
                    f"{p}_upper_leg_joint",
                    f"{p}_hip",
                    f"{p}_upper_leg",
                    f"0 {sy * self.hip_offset_m} 0",
                    "0 1 0",
                    "-2.4 2.4",
                ),
                f'<link name="{p}_upper_leg">{self._missing("upper_leg")}'
                f"{self._inertial(0.025, (0.015, 0.015, self.thigh_m), -self.thigh_m / 2)}</link>",
                self._joint(
                    f"{p}_lower_leg_joint",
                    f"{p}_upper_leg",
                    f"{p}_lower_leg",
                    f"0 0 {-self.thigh_m}",
                    "0 1 0",
                    "-2.6 0.0",
                ),
                f'<link name="{p}_lower_leg">{self._missing("lower_leg")}'
                f"{self._inertial(0.012, (0.01, 0.01, self.shin_m), -self.shin_m / 2)}</link>",
                f'<joint name="{p}_foot_joint" type="fixed"><parent link="{p}_lower_leg"/>'
                f'<child link="{p}_foot"/><origin xyz="0 0 {-self.shin_m}"/></joint>',
                f'<link name="{p}_foot">{self._foot()}</link>',
            ]
        return f'<?xml version="1.0"?>\n<robot name="pupper">{"".join(parts)}</robot>\n'

    def write(self, folder: Path) -> Path:
        folder.mkdir(parents=True, exist_ok=True)
        if self.foot == "mesh":
            (folder / "meshes").mkdir(exist_ok=True)
            foot = trimesh.creation.icosphere(subdivisions=2, radius=0.009)
            foot.apply_translation([0.0, 0.0, -0.002])
            foot.export(folder / "meshes" / "found_foot.stl")
        path = folder / "pupper.urdf"
        path.write_text(self.urdf())
        return path


def _imported(tmp_path: Path, pupper: Pupper) -> Robot:
    source = pupper.write(tmp_path / "source")
    result = import_urdf(source, name="pupper", servo="SG90")
    return load_robot(result.save(robots_dir=tmp_path / "library"))


def _walk(robot: Robot, params: GaitParams = PUPPER_GAIT, **settings):
    gait = plan(params, robot)
    assert gait.feasible, gait.problems[:2]
    return simulate(gait, SimulationSettings(cycles=4, **settings))


@pytest.fixture(scope="module")
def pupper(tmp_path_factory) -> Robot:
    return _imported(tmp_path_factory.mktemp("pupper"), Pupper())


def test_the_missing_foot_mesh_leaves_the_contact_sphere_as_the_foot(pupper):
    urdf = yourdfpy.URDF.load(str(pupper.urdf_path), load_meshes=False)
    for i, leg in enumerate(LEGS):
        foot = urdf.link_map[pupper.foot_links[i]]
        assert [c.geometry.sphere is not None for c in foot.collisions] == [True], leg
        (sphere,) = foot.collisions
        np.testing.assert_allclose(sphere.origin[:3, 3], pupper.foot_points_m[i], atol=1e-12)
        assert sphere.geometry.sphere.radius == pupper.foot_radius_m[i] == 0.008
        # Drawn as the sphere too: no stand-in box around it.
        assert [v.geometry.sphere is not None for v in foot.visuals] == [True]


def test_no_stand_in_reaches_below_the_contact_sphere(pupper):
    """Over every frame of the plan, every collision shape of every leg link stays half a foot
    radius above the ground the feet's spheres touch (yourdfpy FK; the shapes as meshes)."""
    from app.robot_import.geometry import primitive_mesh

    urdf = yourdfpy.URDF.load(str(pupper.urdf_path), load_meshes=False)
    gait = plan(PUPPER_GAIT, pupper)
    lowest_leg_shape = np.inf
    for k in range(gait.frames):
        q = gait.joint_angles_rad[k].reshape(12).tolist()
        urdf.update_cfg(dict(zip(pupper.urdf_joint_names, q, strict=True)))
        for link in urdf.link_map.values():
            if link.name == pupper.base_link:
                continue
            pose = pupper.root_in_body @ urdf.get_transform(link.name, urdf.base_link)
            for collision in link.collisions:
                g = collision.geometry
                if g.sphere is not None:
                    continue  # the feet themselves
                kind, size = (
                    ("box", tuple(g.box.size))
                    if g.box is not None
                    else ("cylinder", (g.cylinder.radius, g.cylinder.length))
                )
                origin = np.eye(4) if collision.origin is None else collision.origin
                mesh = primitive_mesh(kind, size, pose @ origin)
                lowest_leg_shape = min(
                    lowest_leg_shape, mesh.vertices[:, 2].min() + PUPPER_GAIT.body_height_m
                )
    assert lowest_leg_shape > 0.5 * pupper.foot_radius_m.min() - 1e-9


def test_the_mini_pupper_gait_walks_without_a_fall(pupper):
    result = _walk(pupper)
    metrics = result.metrics
    assert not metrics.fell, metrics.fall_reason
    assert not result.record.leg_contact.any()  # the stand-ins never touch the ground
    assert metrics.speed_ratio is not None and 0.5 < metrics.speed_ratio < 1.5
    assert metrics.roll_rms_rad < np.radians(5.0)


FEET = ["box", "sphere", "mesh"]
# Shin length (m) and the body height (m) the gait stands at with it.
SHINS = {"short": (0.045, 0.07), "long": (0.08, 0.1)}


@pytest.mark.parametrize("shin", sorted(SHINS))
@pytest.mark.parametrize("foot", FEET)
def test_feet_of_every_kind_walk_without_a_fall(tmp_path, foot, shin):
    shin_m, height_m = SHINS[shin]
    robot = _imported(tmp_path, Pupper(foot=foot, shin_m=shin_m))
    assert robot.sphere_feet
    result = _walk(robot, PUPPER_GAIT.updated(body_height_m=height_m))
    assert not result.metrics.fell, result.metrics.fall_reason
    # It walks forward (a box edge catching the ground slows it, it does not stop it).
    assert result.metrics.speed_ratio is not None and result.metrics.speed_ratio > 0.3


def test_a_box_foot_grazing_the_ground_is_not_a_fall(tmp_path):
    """The box tilts with the long shin and its edge dips below the contact sphere: the leg
    touches the ground beside its foot, and the robot walks on."""
    shin_m, height_m = SHINS["long"]
    robot = _imported(tmp_path, Pupper(foot="box", shin_m=shin_m))
    result = _walk(robot, PUPPER_GAIT.updated(body_height_m=height_m))
    assert result.record.leg_contact.any()
    assert not result.metrics.fell


def test_servos_too_weak_to_hold_the_body_up_are_a_fall(pupper):
    result = _walk(pupper, stall_torque_scale=0.1)
    assert result.metrics.fell
    assert result.metrics.fall_reason in (
        "the body touched the ground",
        f"the body sank below {FALL_HEIGHT_SHARE:.0%} of its planned height",
    )


def test_a_robot_tipped_over_by_its_load_is_a_fall(pupper):
    result = _walk(pupper, com_offset_m=(0.0, 0.05, 0.0), payload_kg=1.0)
    assert result.metrics.fell


def _verdict(record, planned_height_m: float = 0.14):
    return compute_metrics(
        record,
        planned_speed_mps=0.0,
        planned_body_height_m=planned_height_m,
        period_s=0.1,
        cycles=1,
        stall_torque_nm=1.0,
        fall_tilt_rad=np.radians(45.0),
    )


def test_a_leg_touching_is_not_a_fall_the_body_touching_is():
    level = _about(0, np.zeros(40))
    touching = np.zeros(40, dtype=bool)
    touching[10:] = True
    assert not _verdict(_standing_record(level, leg_contact=touching)).fell
    body = _verdict(_standing_record(level, body_contact=touching))
    assert body.fell and body.fall_reason == "the body touched the ground"
    assert body.fell_at_s == pytest.approx(10 * 0.005)


def test_a_body_sunk_below_half_its_height_fell():
    level = _about(0, np.zeros(40))
    height = np.linspace(0.14, 0.05, 40)
    metrics = _verdict(_standing_record(level, height_m=height))
    assert metrics.fell
    assert metrics.fall_reason == "the body sank below 50% of its planned height"
    first = int(np.argmax(height < 0.07))
    assert metrics.fell_at_s == pytest.approx(first * 0.005)
    assert not _verdict(_standing_record(level, height_m=np.full(40, 0.071))).fell
