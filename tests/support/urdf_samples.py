"""Synthetic quadruped URDFs in the naming styles and quirks of real robots, for import tests.

``Sample`` describes one robot in Trotter's body frame (x forward, y left, z up); ``urdf()``
writes it in its own base frame (``base_forward``: the base axis the robot faces) with its own
joint and link names, axis signs, zero pose, foot style, meshes and inertias. ``expected_map``
is the joint map an importer should find. Styles:

- ``unitree``: ``FL_hip_joint`` / ``FL_thigh_joint`` / ``FL_calf_joint``, an empty ``base``
  root fixed to ``trunk``, a lateral thigh offset, knees that bend only to negative angles and
  a fixed ``FL_foot`` with a collision sphere;
- ``spotmicro``: ``front_left_shoulder`` / ``front_left_leg`` / ``front_left_foot`` and a fixed
  ``front_left_toe`` link without geometry;
- ``anymal``: ``lf_haa`` / ``lf_hfe`` / ``lf_kfe``, the foot a sphere on the shank;
- ``numbered``: ``leg1_j1`` … (no leg words at all).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

LEGS = ("LF", "RF", "RH", "LH")
SIGN_X = {"LF": 1.0, "RF": 1.0, "RH": -1.0, "LH": -1.0}
SIGN_Y = {"LF": 1.0, "RF": -1.0, "RH": -1.0, "LH": 1.0}

_WORDS = {
    "unitree": {"LF": "FL", "RF": "FR", "RH": "RR", "LH": "RL"},
    "spotmicro": {
        "LF": "front_left",
        "RF": "front_right",
        "RH": "rear_right",
        "LH": "rear_left",
    },
    "anymal": {"LF": "lf", "RF": "rf", "RH": "rh", "LH": "lh"},
    "numbered": {"LF": "leg1", "RF": "leg2", "RH": "leg3", "LH": "leg4"},
}


def joint_names(style: str, leg: str) -> tuple[str, str, str]:
    w = _WORDS[style][leg]
    return {
        "unitree": (f"{w}_hip_joint", f"{w}_thigh_joint", f"{w}_calf_joint"),
        "spotmicro": (f"{w}_shoulder", f"{w}_leg", f"{w}_foot"),
        "anymal": (f"{w}_haa", f"{w}_hfe", f"{w}_kfe"),
        "numbered": (f"{w}_j1", f"{w}_j2", f"{w}_j3"),
    }[style]


def link_names(style: str, leg: str) -> tuple[str, str, str, str]:
    """hip link, thigh link, shank link, foot link (if any)."""
    w = _WORDS[style][leg]
    return {
        "unitree": (f"{w}_hip", f"{w}_thigh", f"{w}_calf", f"{w}_foot"),
        "spotmicro": (
            f"{w}_shoulder_link",
            f"{w}_leg_link",
            f"{w}_foot_link",
            f"{w}_toe_link",
        ),
        "anymal": (f"{w}_hip", f"{w}_thigh", f"{w}_shank", f"{w}_foot"),
        "numbered": (f"{w}_link1", f"{w}_link2", f"{w}_link3", f"{w}_tip"),
    }[style]


FOOT_STYLE = {
    "unitree": "foot_link_sphere",
    "spotmicro": "foot_link",
    "anymal": "collision_sphere",
    "numbered": "foot_link",
}


@dataclass(frozen=True)
class Sample:
    style: str = "unitree"
    robot: str = "sample_dog"
    base_forward: str = "+x"  # the base axis the robot faces
    b_m: float = 0.19
    w_m: float = 0.05
    hip_z_m: float = 0.0
    l1_m: float = 0.08  # lateral hip-to-thigh offset (outwards, along y)
    l2_m: float = 0.2
    l3_m: float = 0.2
    foot_radius_m: float = 0.02
    knee_bend_rad: float = 0.0  # the shank's zero pose: rotated backwards about the pitch axis
    flip_right_axes: bool = False  # right legs' hip and pitch axes point the other way
    knee_limits_rad: tuple[float, float] = (-2.7, -0.8)
    meshes: str = "none"  # "none" | "missing" | "package"
    inertia: str = "ok"  # "ok" | "placeholder" | "missing_mass"
    dummy_root: bool | None = None  # an empty root link fixed to the trunk; default: unitree
    package: str = "sample_description"
    extra: str = ""  # raw XML added inside <robot>
    mass_kg: dict[str, float] = field(
        default_factory=lambda: {"trunk": 4.0, "hip": 0.6, "thigh": 0.9, "shank": 0.2}
    )

    def with_(self, **changes) -> Sample:
        return replace(self, **changes)

    # -- frames -----------------------------------------------------------------------------
    @property
    def to_base(self) -> np.ndarray:
        """3x3 taking body-frame vectors into the base frame."""
        f = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0)}
        fwd = np.array(f[self.base_forward], dtype=float)
        left = np.cross([0.0, 0.0, 1.0], fwd)
        body_to_base_rows = np.stack([fwd, left, [0.0, 0.0, 1.0]])
        return body_to_base_rows.T

    def vec(self, body_xyz) -> str:
        v = self.to_base @ np.asarray(body_xyz, dtype=float)
        return " ".join(f"{c + 0.0:.9g}" for c in v)

    @property
    def base_link(self) -> str:
        return "trunk" if self.style == "unitree" else "base_link"

    def expected_map(self) -> dict[str, str]:
        return {
            f"{leg}_{role}": name
            for leg in LEGS
            for role, name in zip(
                ("hip", "shoulder", "knee"), joint_names(self.style, leg), strict=True
            )
        }

    def expected_foot_link(self, leg: str) -> str:
        _, _, shank, foot = link_names(self.style, leg)
        return shank if FOOT_STYLE[self.style] == "collision_sphere" else foot

    def foot_body_m(self, leg: str) -> np.ndarray:
        """Where the foot point is at the zero pose, body frame (the ground contact)."""
        sx, sy = SIGN_X[leg], SIGN_Y[leg]
        hip = np.array([sx * self.b_m, sy * self.w_m, self.hip_z_m])
        shank = np.array(
            [
                -self.l3_m * math.sin(self.knee_bend_rad),
                0.0,
                -self.l3_m * math.cos(self.knee_bend_rad),
            ]
        )
        foot = hip + np.array([0.0, sy * self.l1_m, -self.l2_m]) + shank
        if FOOT_STYLE[self.style] in ("foot_link_sphere", "collision_sphere"):
            foot = foot + np.array([0.0, 0.0, -self.foot_radius_m])
        return foot

    # -- XML --------------------------------------------------------------------------------
    def _inertial(self, kind: str, length_m: float) -> str:
        mass = self.mass_kg[kind]
        if self.inertia == "missing_mass" and kind in ("thigh", "shank"):
            return ""
        if self.inertia == "placeholder" and kind in ("hip", "shank"):
            i = {"hip": (100.0, 100.0, 100.0), "shank": (1.0, 1.0, 3.0)}[kind]
        elif self.inertia == "placeholder" and kind == "thigh":
            i = (0.0, 0.0, 0.0)
        else:
            side = 0.04 if kind != "trunk" else 0.15
            long = max(length_m, 0.02)
            ixx = mass * (side**2 + long**2) / 12
            izz = mass * (side**2 + side**2) / 12
            i = (
                (ixx, ixx, izz)
                if kind != "trunk"
                else (
                    mass * (0.1**2 + 0.1**2) / 12,
                    mass * (0.38**2 + 0.1**2) / 12,
                    mass * (0.38**2 + 0.1**2) / 12,
                )
            )
        com = "0 0 0" if kind in ("trunk", "hip") else self.vec((0, 0, -length_m / 2))
        return (
            f'<inertial><origin xyz="{com}" rpy="0 0 0"/><mass value="{mass}"/>'
            f'<inertia ixx="{i[0]}" ixy="0" ixz="0" iyy="{i[1]}" iyz="0" izz="{i[2]}"/>'
            "</inertial>"
        )

    def _visual(self, mesh: str) -> str:
        if self.meshes == "none":
            return ""
        if self.meshes == "package":
            filename = f"package://{self.package}/meshes/{mesh}.stl"
        else:
            filename = f"../meshes/does_not_exist_{mesh}.dae"
        return f'<visual><geometry><mesh filename="{filename}"/></geometry></visual>'

    def _joint(self, name, parent, child, xyz_body, axis_body, limits) -> str:
        return (
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{self.vec(xyz_body)}" rpy="0 0 0"/>'
            f'<axis xyz="{self.vec(axis_body)}"/>'
            f'<limit lower="{limits[0]}" upper="{limits[1]}" effort="20" velocity="20"/></joint>'
        )

    def _leg(self, leg: str) -> str:
        sx, sy = SIGN_X[leg], SIGN_Y[leg]
        names = joint_names(self.style, leg)
        hip_l, thigh_l, shank_l, foot_l = link_names(self.style, leg)
        flip = -1.0 if (self.flip_right_axes and sy < 0) else 1.0
        roll_axis = (flip, 0, 0)
        pitch_axis = (0, flip, 0)
        bend = self.knee_bend_rad
        shank_end = (-self.l3_m * math.sin(bend), 0.0, -self.l3_m * math.cos(bend))
        parts = [
            self._joint(
                names[0],
                self.base_link,
                hip_l,
                (sx * self.b_m, sy * self.w_m, self.hip_z_m),
                roll_axis,
                (-0.8, 0.8),
            ),
            f'<link name="{hip_l}">{self._visual("hip")}{self._inertial("hip", 0.04)}</link>',
            self._joint(names[1], hip_l, thigh_l, (0, sy * self.l1_m, 0), pitch_axis, (-1.5, 3.4)),
            f'<link name="{thigh_l}">{self._visual("thigh")}'
            f"{self._inertial('thigh', self.l2_m)}</link>",
            self._joint(
                names[2],
                thigh_l,
                shank_l,
                (0, 0, -self.l2_m),
                pitch_axis,
                tuple(flip * v for v in self.knee_limits_rad)[:: int(flip)],
            ),
        ]
        shank_collision = ""
        foot_style = FOOT_STYLE[self.style]
        r = self.foot_radius_m
        if foot_style == "collision_sphere":
            shank_collision = (
                f'<collision><origin xyz="{self.vec(shank_end)}" rpy="0 0 0"/>'
                f'<geometry><sphere radius="{r}"/></geometry></collision>'
            )
        parts.append(
            f'<link name="{shank_l}">{self._visual("shank")}'
            f"{self._inertial('shank', self.l3_m)}{shank_collision}</link>"
        )
        if foot_style in ("foot_link", "foot_link_sphere"):
            collision = (
                f'<collision><geometry><sphere radius="{r}"/></geometry></collision>'
                if foot_style == "foot_link_sphere"
                else ""
            )
            parts += [
                f'<joint name="{foot_l}_fixed" type="fixed"><parent link="{shank_l}"/>'
                f'<child link="{foot_l}"/><origin xyz="{self.vec(shank_end)}" rpy="0 0 0"/>'
                "</joint>",
                f'<link name="{foot_l}">{collision}</link>',
            ]
        return "".join(parts)

    def urdf(self) -> str:
        dummy = self.style == "unitree" if self.dummy_root is None else self.dummy_root
        head = ""
        if dummy:
            head = (
                '<link name="base"/>'
                f'<joint name="floating_base" type="fixed"><parent link="base"/>'
                f'<child link="{self.base_link}"/></joint>'
            )
        trunk = (
            f'<link name="{self.base_link}">{self._visual("trunk")}'
            f"{self._inertial('trunk', 0.0)}"
            f'<collision><geometry><box size="{self.box_size()}"/></geometry></collision></link>'
        )
        legs = "".join(self._leg(leg) for leg in LEGS)
        return (
            f'<?xml version="1.0"?>\n<robot name="{self.robot}">{head}{trunk}{legs}'
            f"{self.extra}</robot>\n"
        )

    def box_size(self) -> str:
        size = np.abs(self.to_base @ np.array([2 * self.b_m + 0.05, 2 * self.w_m, 0.1]))
        return " ".join(f"{v:.9g}" for v in size)


def write_package(root, sample: Sample) -> None:
    """A ROS-style package next to the URDF: ``root/<package>/{package.xml,meshes/*.stl}``."""
    import trimesh

    folder = root / sample.package
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    (folder / "package.xml").write_text(
        f"<package format='2'><name>{sample.package}</name><version>1.0.0</version></package>"
    )
    for mesh in ("trunk", "hip", "thigh", "shank"):
        extents = {"trunk": (0.4, 0.1, 0.1)}.get(mesh, (0.04, 0.04, 0.2))
        trimesh.creation.box(extents=extents).export(folder / "meshes" / f"{mesh}.stl")


XACRO_LEGS = """<?xml version="1.0"?>
<robot name="xacro_dog" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="b" value="0.15"/>
  <xacro:property name="w" value="0.06"/>
  <xacro:property name="thigh" value="0.12"/>
  <xacro:property name="shank" value="0.13"/>
  <xacro:include filename="parts/foot.xacro"/>
  <link name="base_link">
    <inertial><mass value="1.5"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.012"/></inertial>
    <collision><geometry><box size="0.34 0.12 0.06"/></geometry></collision>
  </link>
  <xacro:macro name="leg" params="prefix fx fy">
    <joint name="${prefix}_hip_joint" type="revolute">
      <parent link="base_link"/><child link="${prefix}_hip"/>
      <origin xyz="${fx*b} ${fy*w} 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
      <limit lower="-0.7" upper="0.7" effort="3" velocity="7"/>
    </joint>
    <link name="${prefix}_hip">
      <inertial><mass value="0.08"/>
        <inertia ixx="2e-5" ixy="0" ixz="0" iyy="2e-5" iyz="0" izz="2e-5"/></inertial>
    </link>
    <joint name="${prefix}_thigh_joint" type="revolute">
      <parent link="${prefix}_hip"/><child link="${prefix}_thigh"/>
      <origin xyz="0 ${fy*0.03} 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
      <limit lower="-1.5" upper="1.5" effort="3" velocity="7"/>
    </joint>
    <link name="${prefix}_thigh">
      <inertial><origin xyz="0 0 ${-thigh/2}"/><mass value="0.1"/>
        <inertia ixx="1.3e-4" ixy="0" ixz="0" iyy="1.3e-4" iyz="0" izz="2e-5"/></inertial>
    </link>
    <joint name="${prefix}_calf_joint" type="revolute">
      <parent link="${prefix}_thigh"/><child link="${prefix}_calf"/>
      <origin xyz="0 0 ${-thigh}" rpy="0 0 0"/><axis xyz="0 1 0"/>
      <limit lower="-2.6" upper="-0.5" effort="3" velocity="7"/>
    </joint>
    <link name="${prefix}_calf">
      <inertial><origin xyz="0 0 ${-shank/2}"/><mass value="0.03"/>
        <inertia ixx="4e-5" ixy="0" ixz="0" iyy="4e-5" iyz="0" izz="2e-6"/></inertial>
    </link>
    <xacro:foot prefix="${prefix}" drop="${shank}"/>
  </xacro:macro>
  <xacro:leg prefix="FL" fx="1" fy="1"/>
  <xacro:leg prefix="FR" fx="1" fy="-1"/>
  <xacro:leg prefix="RL" fx="-1" fy="1"/>
  <xacro:leg prefix="RR" fx="-1" fy="-1"/>
</robot>
"""

XACRO_FOOT = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="foot" params="prefix drop">
    <joint name="${prefix}_foot_fixed" type="fixed">
      <parent link="${prefix}_calf"/><child link="${prefix}_foot"/>
      <origin xyz="0 0 ${-drop}" rpy="0 0 0"/>
    </joint>
    <link name="${prefix}_foot">
      <collision><geometry><sphere radius="0.015"/></geometry></collision>
    </link>
  </xacro:macro>
</robot>
"""
