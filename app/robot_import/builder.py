"""Build a robot folder from the paper's dimensions b, w, h, L1, L2, L3 (Fig. 2).

``build_robot`` returns the folder contents (URDF, meshes, ``robot.json``, servo map) without
writing anything, fast enough to regenerate while a slider moves; ``.save()`` writes it into
the user's robot library. The layout is ``paper_urdf``'s, so the built-in robot's numbers
give the built-in robot's geometry.

Masses default to the built-in robot's model for the chosen servo: body 0.40 kg plus the four
hip servos, hip link = servo + 15 g bracket, thigh = servo + 20 g bracket, shank 20 g, foot
5 g (1.36 kg with DS3218MGs); ``mass_kg`` scales them all to a total. Each link's inertia is
its mesh's at uniform density. Joint limits default to the built-in robot's, narrowed to the
servo's travel; limits wider than the travel are refused.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

import trimesh

from app.model.geometry import JOINTS, LEGS
from app.model.robot_files import ROBOT_FILE
from app.model.servo_library import DEFAULT_SERVO, ServoLibraryError, ServoModel, servo_model
from app.robot_import.dimensions import DIMENSION_RANGES_M
from app.robot_import.errors import RobotBuildError
from app.robot_import.folder import RobotFolder, json_text
from app.robot_import.names import check_robot_name
from app.robot_import.paper_urdf import (
    LinkInertial,
    body_size_m,
    mesh_inertial,
    paper_meshes,
    paper_urdf,
    stl_bytes,
)
from app.robot_import.servo_map import default_servo_maps

URDF_FILE = "robot.urdf"
DEFAULT_LIMITS_RAD: dict[str, tuple[float, float]] = {
    "hip": (-0.785, 0.785),
    "shoulder": (-1.571, 1.571),
    "knee": (-2.356, 2.356),
}
_BRACKETS_KG = {"hip": 0.015, "thigh": 0.020}
_BODY_WITHOUT_SERVOS_KG = 0.40
_SHANK_KG, _FOOT_KG = 0.020, 0.005


@dataclass(frozen=True)
class LinkMasses:
    """Masses (kg) of the body and of each leg's links."""

    body_kg: float
    hip_kg: float
    thigh_kg: float
    shank_kg: float
    foot_kg: float

    @classmethod
    def for_servo(cls, servo: ServoModel) -> LinkMasses:
        servo_kg = servo.mass_g / 1000.0
        return cls(
            body_kg=_BODY_WITHOUT_SERVOS_KG + 4 * servo_kg,
            hip_kg=servo_kg + _BRACKETS_KG["hip"],
            thigh_kg=servo_kg + _BRACKETS_KG["thigh"],
            shank_kg=_SHANK_KG,
            foot_kg=_FOOT_KG,
        )

    @property
    def total_kg(self) -> float:
        return self.body_kg + 4 * (self.hip_kg + self.thigh_kg + self.shank_kg + self.foot_kg)

    def scaled_to(self, total_kg: float) -> LinkMasses:
        k = total_kg / self.total_kg
        return replace(self, **{f.name: getattr(self, f.name) * k for f in fields(self)})


def _check_number(name: str, value: object, low: float, high: float, unit: str, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise RobotBuildError(f"{name} must be a number ({what}), not {value!r}")
    if not low <= value <= high:
        raise RobotBuildError(
            f"{name}: {value:g} {unit} is outside {low:g}-{high:g} {unit} ({what})"
        )
    return float(value)


def _limits(
    given: Mapping[str, tuple[float, float]] | None, servo: ServoModel
) -> dict[str, tuple[float, float]]:
    half = servo.travel_rad / 2.0
    limits = {
        joint: (max(lower, -half), min(upper, half))
        for joint, (lower, upper) in DEFAULT_LIMITS_RAD.items()
    }
    for joint, pair in (given or {}).items():
        if joint not in JOINTS:
            raise RobotBuildError(f"limits: {joint!r} is not one of {', '.join(JOINTS)}")
        try:
            lower, upper = pair
        except (TypeError, ValueError):
            raise RobotBuildError(f"limits: {joint} needs (lower, upper) in rad") from None
        lower = _check_number(f"{joint} lower limit", lower, -math.pi, math.pi, "rad", "joint")
        upper = _check_number(f"{joint} upper limit", upper, -math.pi, math.pi, "rad", "joint")
        if not lower < upper:
            raise RobotBuildError(
                f"{joint} limits: lower {lower:g} rad is not below upper {upper:g}"
            )
        if upper - lower > servo.travel_rad + 1e-9:
            raise RobotBuildError(
                f"{joint} limits span {math.degrees(upper - lower):.0f}°, more than the "
                f"{servo.key}'s {servo.travel_deg:.0f}° travel"
            )
        limits[joint] = (lower, upper)
    return limits


def _inertials(
    meshes: Mapping[str, trimesh.Trimesh], masses: LinkMasses
) -> dict[str, LinkInertial]:
    return {
        "body": mesh_inertial(meshes["body"], masses.body_kg),
        "hip_left": mesh_inertial(meshes["hip_left"], masses.hip_kg),
        "hip_right": mesh_inertial(meshes["hip_right"], masses.hip_kg),
        "thigh": mesh_inertial(meshes["thigh"], masses.thigh_kg),
        "shank": mesh_inertial(meshes["shank"], masses.shank_kg),
        "foot": mesh_inertial(meshes["foot"], masses.foot_kg),
    }


def build_robot(
    name: str,
    b_m: float,
    w_m: float,
    h_m: float,
    l1_m: float,
    l2_m: float,
    l3_m: float,
    servo: str | ServoModel = DEFAULT_SERVO,
    mass_kg: float | None = None,
    limits_rad: Mapping[str, tuple[float, float]] | None = None,
    masses: LinkMasses | None = None,
) -> RobotFolder:
    """The robot folder of a paper-layout robot with these dimensions (m) and servo."""
    name = check_robot_name(name)
    given = {"b_m": b_m, "w_m": w_m, "h_m": h_m, "l1_m": l1_m, "l2_m": l2_m, "l3_m": l3_m}
    dims = {
        key: _check_number(
            key, value, *DIMENSION_RANGES_M[key][:2], "m", DIMENSION_RANGES_M[key][2]
        )
        for key, value in given.items()
    }
    try:
        model = servo if isinstance(servo, ServoModel) else servo_model(servo)
    except ServoLibraryError as exc:
        raise RobotBuildError(str(exc)) from None
    link_masses = masses or LinkMasses.for_servo(model)
    for f in fields(link_masses):
        _check_number(f.name, getattr(link_masses, f.name), 1e-4, 50.0, "kg", "link mass")
    if mass_kg is not None:
        total = _check_number("mass_kg", mass_kg, 0.01, 100.0, "kg", "the whole robot")
        link_masses = link_masses.scaled_to(total)
    limits = _limits(limits_rad, model)

    body = body_size_m(dims["b_m"], dims["w_m"])
    meshes = paper_meshes(dims["l1_m"], dims["l2_m"], dims["l3_m"], body)
    short = {key.removesuffix("_m"): value for key, value in dims.items()}
    urdf = paper_urdf(
        name,
        short,
        limits,
        _inertials(meshes, link_masses),
        effort_nm=model.stall_torque_nm,
        velocity_rad_s=model.top_speed_rad_s,
        comment=(
            f"Built by Trotter from its dimensions: b {b_m:g} m, w {w_m:g} m, h {h_m:g} m, "
            f"L1 {l1_m:g} m, L2 {l2_m:g} m, L3 {l3_m:g} m; {model.key} servos; "
            f"{link_masses.total_kg:.3g} kg; inertias from the meshes at uniform density"
        ),
    )
    joint_names = [f"{leg}_{joint}" for leg in LEGS for joint in JOINTS]
    maps, _ = default_servo_maps(name, model, {n: limits[n.split("_", 1)[1]] for n in joint_names})
    robot_json = {
        "name": name,
        "urdf": URDF_FILE,
        "servo": model.robot_json(),
        "base_link": "base_link",
        "forward": "+x",
        "joint_map": {n: n for n in joint_names},
        "feet": {leg: {"link": f"{leg}_foot", "xyz_m": [0.0, 0.0, 0.0]} for leg in LEGS},
    }
    files: dict[str, str | bytes] = {
        URDF_FILE: urdf,
        ROBOT_FILE: json_text(robot_json),
        **{path: json_text(document) for path, document in maps.items()},
        **{f"meshes/{stem}.stl": stl_bytes(mesh) for stem, mesh in meshes.items()},
    }
    return RobotFolder(name, files)
