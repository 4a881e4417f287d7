"""The paper's leg layout (Fig. 2, equations (1)-(7)) written as a URDF with its visual meshes.

Each leg: ``<LEG>_hip`` rolls about ±x at (±b, ±w, -h) from the body centre, ``<LEG>_shoulder``
pitches about -y at L1 below it, ``<LEG>_knee`` about -y at L2 below that, and the fixed
``<LEG>_foot_joint`` puts ``<LEG>_foot`` at L3 below the knee: the layout ``app.model.robot`` reads.
Every link frame sits on its joint axis and the meshes hang along -z from it, so the legs hang
straight at zero angles and the foot's lowest point is the foot link's origin.

The built-in robot's meshes (``assets/robots/little_quadruped/build_meshes.py``) and robots
built from dimensions (``builder``) both come from ``paper_meshes``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from app.robot_import.urdf_read import read_tree

DECK_SIZE_M = (0.10, 0.07, 0.012)  # controller board and battery on top of the body
SERVO_SIZE_M = (0.040, 0.020, 0.038)  # a standard-size hobby servo
FOOT_RADIUS_M = 0.009
BODY_HEIGHT_M = 0.05
BODY_OVERHANG_M = 0.03  # the body reaches this far beyond the front and hind hip axes
HIP_INSET_M = 0.015  # the body's side is this far inside the hip axis

MESH_FILES = {
    "base_link": "body",
    "hip_left": "hip_left",
    "hip_right": "hip_right",
    "thigh": "thigh",
    "shank": "shank",
    "foot": "foot",
}


def body_size_m(b_m: float, w_m: float) -> tuple[float, float, float]:
    """The body box: 23 x 11 x 5 cm for the paper's b = 8.5 cm, w = 7 cm."""
    return (2.0 * (b_m + BODY_OVERHANG_M), 2.0 * (w_m - HIP_INSET_M), BODY_HEIGHT_M)


def box(size: Sequence[float], center: Sequence[float]) -> trimesh.Trimesh:
    return trimesh.creation.box(
        extents=size, transform=trimesh.transformations.translation_matrix(center)
    )


def cylinder_y(radius: float, length: float, center: Sequence[float]) -> trimesh.Trimesh:
    rotate = trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0))
    rotate[:3, 3] = center
    return trimesh.creation.cylinder(radius=radius, height=length, transform=rotate, sections=24)


def cylinder_x(radius: float, length: float, center: Sequence[float]) -> trimesh.Trimesh:
    rotate = trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0))
    rotate[:3, 3] = center
    return trimesh.creation.cylinder(radius=radius, height=length, transform=rotate, sections=24)


def paper_meshes(
    l1_m: float, l2_m: float, l3_m: float, body_m: tuple[float, float, float]
) -> dict[str, trimesh.Trimesh]:
    """The visual meshes, by file stem (``body``, ``hip_left`` … ``foot``)."""
    l1, l2, l3 = l1_m, l2_m, l3_m
    body_top = body_m[2] / 2
    meshes = {
        "body": trimesh.util.concatenate(
            [
                box(body_m, (0, 0, 0)),
                box(DECK_SIZE_M, (0, 0, body_top + DECK_SIZE_M[2] / 2)),
            ]
        ),
        "thigh": trimesh.util.concatenate(
            [
                box((0.022, 0.016, l2), (0, 0, -l2 / 2)),
                cylinder_y(0.013, 0.024, (0, 0, -l2)),  # knee servo horn
            ]
        ),
        "shank": box((0.012, 0.010, l3 - FOOT_RADIUS_M), (0, 0, -(l3 - FOOT_RADIUS_M) / 2)),
        "foot": trimesh.creation.icosphere(subdivisions=2, radius=FOOT_RADIUS_M).apply_translation(
            (0, 0, FOOT_RADIUS_M)
        ),
    }
    for side, sign in (("left", 1.0), ("right", -1.0)):
        meshes[f"hip_{side}"] = trimesh.util.concatenate(
            [
                cylinder_x(0.010, 0.03, (0, 0, 0)),  # hip roll horn
                box(SERVO_SIZE_M, (0, sign * 0.004, -l1 / 2)),  # shoulder servo
                cylinder_y(0.012, 0.01, (0, sign * 0.017, -l1)),  # shoulder horn
            ]
        )
    return meshes


def stl_bytes(mesh: trimesh.Trimesh) -> bytes:
    data = mesh.export(file_type="stl")
    return data if isinstance(data, bytes) else str(data).encode()


@dataclass(frozen=True)
class LinkInertial:
    mass_kg: float
    com_m: tuple[float, float, float]
    inertia: np.ndarray  # 3x3 about the centre of mass


def mesh_inertial(mesh: trimesh.Trimesh, mass_kg: float) -> LinkInertial:
    """Uniform density over the mesh (its convex hull if it is not a closed volume)."""
    solid = mesh if mesh.is_volume else mesh.convex_hull
    volume = float(solid.volume)
    x, y, z = (float(v) for v in solid.center_mass)
    return LinkInertial(mass_kg, (x, y, z), solid.moment_inertia / volume * mass_kg)


_LEGS = (("LF", 1.0, 1.0), ("RF", 1.0, -1.0), ("RH", -1.0, -1.0), ("LH", -1.0, 1.0))


def _f(value: float) -> str:
    value = float(value)
    text = f"{0.0 if abs(value) < 1e-12 else value:.9g}"
    return "0" if text == "-0" else text


def _v(values: Sequence[float]) -> str:
    return " ".join(_f(v) for v in values)


def _inertial_xml(inertial: LinkInertial, indent: str) -> str:
    t = inertial.inertia
    moments = " ".join(
        f'{key}="{_f(t[i, j])}"'
        for key, (i, j) in zip(
            ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
            ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)),
            strict=True,
        )
    )
    return (
        f"{indent}<inertial>\n"
        f'{indent}  <origin xyz="{_v(inertial.com_m)}" rpy="0 0 0"/>\n'
        f'{indent}  <mass value="{_f(inertial.mass_kg)}"/>\n'
        f"{indent}  <inertia {moments}/>\n"
        f"{indent}</inertial>\n"
    )


def _visual_xml(mesh_stem: str, material: str) -> str:
    return (
        "    <visual>\n"
        '      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        f'      <geometry><mesh filename="meshes/{mesh_stem}.stl"/></geometry>\n'
        f'      <material name="{material}"/>\n'
        "    </visual>\n"
    )


def _limit_xml(lower: float, upper: float, effort_nm: float, velocity_rad_s: float) -> str:
    return (
        f'    <limit lower="{_f(lower)}" upper="{_f(upper)}" effort="{_f(effort_nm)}" '
        f'velocity="{_f(velocity_rad_s)}"/>\n'
    )


def paper_urdf(
    name: str,
    dims_m: dict[str, float],
    limits_rad: dict[str, tuple[float, float]],
    inertials: dict[str, LinkInertial],
    effort_nm: float,
    velocity_rad_s: float,
    comment: str,
) -> str:
    """The URDF text: ``dims_m`` has b, w, h, l1, l2, l3 (m); ``limits_rad`` hip, shoulder,
    knee (lower, upper); ``inertials`` body, hip, thigh, shank, foot."""
    b, w, h = dims_m["b"], dims_m["w"], dims_m["h"]
    l1, l2, l3 = dims_m["l1"], dims_m["l2"], dims_m["l3"]
    body = body_size_m(b, w)
    parts = [
        '<?xml version="1.0"?>\n',
        f"<!-- {comment.replace('--', '-')} -->\n",
        f'<robot name="{name}">\n',
        '  <material name="body"><color rgba="0.20 0.45 0.75 1"/></material>\n',
        '  <material name="servo"><color rgba="0.12 0.12 0.12 1"/></material>\n',
        '  <material name="link"><color rgba="0.85 0.85 0.85 1"/></material>\n',
        '  <material name="foot"><color rgba="0.95 0.55 0.15 1"/></material>\n',
        '  <link name="base_link">\n',
        _visual_xml("body", "body"),
        _inertial_xml(inertials["body"], "    "),
        "    <collision>\n",
        '      <origin xyz="0 0 0" rpy="0 0 0"/>\n',
        f'      <geometry><box size="{_v(body)}"/></geometry>\n',
        "    </collision>\n",
        "  </link>\n",
    ]

    def joint(
        name: str,
        kind: str,
        parent: str,
        child: str,
        xyz: Sequence[float],
        axis: Sequence[float] | None = None,
        limit: tuple[float, float] | None = None,
    ) -> str:
        text = (
            f'  <joint name="{name}" type="{kind}">\n'
            f'    <parent link="{parent}"/>\n'
            f'    <child link="{child}"/>\n'
            f'    <origin xyz="{_v(xyz)}" rpy="0 0 0"/>\n'
        )
        if axis is not None:
            text += f'    <axis xyz="{_v(axis)}"/>\n'
        if limit is not None:
            text += _limit_xml(limit[0], limit[1], effort_nm, velocity_rad_s)
        return text + "  </joint>\n"

    def link(
        name: str, mesh_stem: str, material: str, inertial: LinkInertial, extra: str = ""
    ) -> str:
        return (
            f'  <link name="{name}">\n'
            + _visual_xml(mesh_stem, material)
            + _inertial_xml(inertial, "    ")
            + extra
            + "  </link>\n"
        )

    foot_collision = (
        "    <collision>\n"
        f'      <origin xyz="0 0 {_f(FOOT_RADIUS_M)}" rpy="0 0 0"/>\n'
        f'      <geometry><sphere radius="{_f(FOOT_RADIUS_M)}"/></geometry>\n'
        "    </collision>\n"
    )
    for leg, sx, sy in _LEGS:
        side = "left" if sy > 0 else "right"
        parts += [
            joint(
                f"{leg}_hip",
                "revolute",
                "base_link",
                f"{leg}_hip_link",
                (sx * b, sy * w, -h),
                (sy, 0, 0),
                limits_rad["hip"],
            ),
            link(f"{leg}_hip_link", f"hip_{side}", "servo", inertials[f"hip_{side}"]),
            joint(
                f"{leg}_shoulder",
                "revolute",
                f"{leg}_hip_link",
                f"{leg}_thigh",
                (0, 0, -l1),
                (0, -1, 0),
                limits_rad["shoulder"],
            ),
            link(f"{leg}_thigh", "thigh", "link", inertials["thigh"]),
            joint(
                f"{leg}_knee",
                "revolute",
                f"{leg}_thigh",
                f"{leg}_shank",
                (0, 0, -l2),
                (0, -1, 0),
                limits_rad["knee"],
            ),
            link(f"{leg}_shank", "shank", "link", inertials["shank"]),
            joint(f"{leg}_foot_joint", "fixed", f"{leg}_shank", f"{leg}_foot", (0, 0, -l3)),
            link(f"{leg}_foot", "foot", "foot", inertials["foot"], foot_collision),
        ]
    parts.append("</robot>\n")
    return "".join(parts)


def paper_dimensions(urdf_path: Path | str) -> dict:
    """L1-L3 (m) of the LF leg and the base link's collision box, read from a paper-layout
    URDF: what ``paper_meshes`` needs to redraw it."""
    path = Path(urdf_path)
    tree = read_tree(path.read_bytes(), path.name)
    lengths = [-float(tree.joints[f"LF_{j}"].origin[2, 3]) for j in ("shoulder", "knee")]
    lengths.append(-float(tree.joints["LF_foot_joint"].origin[2, 3]))
    boxes = [c.size_m for c in tree.links["base_link"].collisions if c.kind == "box"]
    return {"l1": lengths[0], "l2": lengths[1], "l3": lengths[2], "body": tuple(boxes[0])}
