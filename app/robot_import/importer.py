"""Import a 12-servo quadruped URDF (or xacro) as a Trotter robot folder.

``import_urdf`` reads the file (``source``, ``urdf_read``), finds and labels the legs
(``legs``), finds the feet (``feet``), checks masses and inertias (``masses``), resolves the
meshes (``mesh_paths``, ``shape_edits``) and builds the folder contents: the URDF rewritten so
every file it names is inside the folder, ``robot.json`` (base link, forward, joint map, feet,
servo), the default servo map and an ``import_report.json`` with everything found and every
warning. Nothing is written until ``ImportResult.save``. Any problem with the input is a
``RobotImportError`` naming the element.
"""

from __future__ import annotations

import dataclasses
import io
from collections.abc import Iterable, Mapping
from itertools import pairwise
from pathlib import Path

import numpy as np
import yourdfpy

from app.model.geometry import JOINTS, LEGS
from app.model.robot_files import ROBOT_FILE
from app.model.servo_library import DEFAULT_SERVO, ServoLibraryError, ServoModel, servo_model
from app.model.urdf_tree import UrdfTree
from app.robot_import.context import ImportContext
from app.robot_import.errors import RobotImportError, one_line
from app.robot_import.feet import find_foot
from app.robot_import.folder import RobotFolder, json_text
from app.robot_import.legs import LegLabels, base_rotation, find_chains, label_legs
from app.robot_import.masses import check_masses
from app.robot_import.mesh_paths import MeshResolver
from app.robot_import.names import check_robot_name, robot_name_from
from app.robot_import.packages import PackagePaths, missing_package_message
from app.robot_import.result import URDF_FILE, ImportResult, LegReport
from app.robot_import.servo_map import default_servo_maps
from app.robot_import.shape_edits import add_contact_spheres, place_meshes
from app.robot_import.source import read_urdf_source
from app.robot_import.urdf_edit import make_revolute, serialize, set_inertial, set_joint_limits
from app.robot_import.urdf_read import read_tree, reread_tree

REPORT_FILE = "import_report.json"


def _limits(labels: LegLabels) -> dict[str, dict[str, float | None]]:
    limits = {}
    for leg in LEGS:
        for k, role in enumerate(JOINTS):
            joint = labels.chains[leg].joints[k]
            limits[f"{leg}_{role}"] = {
                "lower_rad": joint.lower,
                "upper_rad": joint.upper,
                "velocity_rad_s": joint.velocity,
                "effort_nm": joint.effort,
            }
    return limits


def _ranges(labels: LegLabels) -> dict[str, tuple[float, float]]:
    """Our joint name -> the URDF joint's (lower, upper) limits (rad); ``legs`` checked both."""
    ranges = {}
    for leg in LEGS:
        for k, role in enumerate(JOINTS):
            joint = labels.chains[leg].joints[k]
            ranges[f"{leg}_{role}"] = (float(joint.lower or 0.0), float(joint.upper or 0.0))
    return ranges


def _check_with_yourdfpy(urdf: bytes, label: str) -> None:
    """The written URDF must load where Trotter loads it: yourdfpy, meshes not read."""
    try:
        yourdfpy.URDF.load(io.BytesIO(urdf), load_meshes=False, build_scene_graph=True)
    except Exception as exc:  # yourdfpy raises many kinds; the user gets one line
        raise RobotImportError(
            f"{label}: yourdfpy cannot read it ({one_line(exc)[:200]})"
        ) from None


def _rounded(values: Iterable[float]) -> tuple[float, float, float]:
    """Three numbers rounded to 1 nm (or 1e-9 of whatever unit), without -0."""
    x, y, z = (round(float(v), 9) + 0.0 for v in values)
    return (x, y, z)


def _find_feet(ctx: ImportContext, labels: LegLabels, label: str) -> dict[str, LegReport]:
    """Each leg's foot, and its geometry at the zero pose in Trotter's body frame."""
    rotation = base_rotation(labels.forward)
    legs: dict[str, LegReport] = {}
    for leg in LEGS:
        chain = labels.chains[leg]
        try:
            foot = find_foot(ctx.tree, leg, chain.last_link, ctx.poses, ctx.mesh_of)
        except RobotImportError as exc:
            raise RobotImportError(f"{label}: {exc}") from None
        foot_base = foot.contact_base_m(ctx.poses[foot.link])  # at the zero pose
        points = [(ctx.poses[j.parent] @ j.origin)[:3, 3] for j in chain.joints] + [foot_base]
        legs[leg] = LegReport(
            joints={role: chain.joints[k].name for k, role in enumerate(JOINTS)},
            hip_xyz_m=_rounded(rotation @ chain.hip_xyz_m),
            link_lengths_m=_rounded(float(np.linalg.norm(b - a)) for a, b in pairwise(points)),
            foot=foot,
            foot_body_m=_rounded(rotation @ foot_base),
        )
    return legs


def _model(servo: str | ServoModel) -> ServoModel:
    if isinstance(servo, ServoModel):
        return servo
    try:
        return servo_model(servo)
    except ServoLibraryError as exc:
        raise RobotImportError(str(exc)) from None


def _limit_continuous(
    tree: UrdfTree, servo: ServoModel, label: str
) -> tuple[UrdfTree, list[str], set[str]]:
    """Give each continuous joint without limits the servo's travel, centred on the joint's
    zero (the servo map puts the middle of the pulse range there); the tree read anew."""
    half = servo.travel_rad / 2.0
    limited = {
        joint.name
        for joint in tree.joints.values()
        if joint.type == "continuous" and joint.lower is None and joint.upper is None
    }
    if not limited:
        return tree, [], limited
    for name in sorted(limited):
        set_joint_limits(
            tree.joints[name].element,
            -half,
            half,
            servo.stall_torque_nm,
            servo.top_speed_rad_s,
            f"continuous joint: limited to the {servo.key}'s {servo.travel_deg:.0f}° travel "
            "centred on its zero",
        )
    warnings = [
        f"joint {name}: continuous (a full turn) without limits; limited to the {servo.key}'s "
        f"{servo.travel_deg:.0f}° travel centred on its zero ({-servo.travel_deg / 2:.0f}° to "
        f"{servo.travel_deg / 2:.0f}°) and written as revolute: mount its servo with the middle "
        "of its travel at the joint's zero"
        for name in sorted(limited)
    ]
    return reread_tree(tree.document, label), warnings, limited


def import_document(
    data: bytes,
    label: str,
    urdf_dir: Path | None,
    name: str | None = None,
    forward: str | None = None,
    joint_map: Mapping[str, str] | None = None,
    servo: str | ServoModel = DEFAULT_SERVO,
    extra_warnings: list[str] | None = None,
    packages: PackagePaths | None = None,
) -> ImportResult:
    """Import URDF bytes; ``urdf_dir`` is where relative mesh paths start (None: nowhere);
    ``packages`` where its ``package://`` meshes are besides (default: ``ROS_PACKAGE_PATH``)."""
    model = _model(servo)
    if joint_map is not None and not isinstance(joint_map, Mapping):
        raise RobotImportError("map: must be a JSON object of our joint name -> URDF joint")
    tree = read_tree(data, label)
    tree, limit_warnings, limited = _limit_continuous(tree, model, label)
    folder_name = (
        check_robot_name(name) if name is not None else robot_name_from(tree.name or label)
    )
    ctx = ImportContext(tree, MeshResolver(urdf_dir, packages))
    ctx.warnings.extend(extra_warnings or [])
    ctx.warnings.extend(limit_warnings)
    try:
        labels = label_legs(tree, find_chains(tree, ctx.base, ctx.poses), forward, joint_map)
    except RobotImportError as exc:
        raise RobotImportError(f"{label}: {exc}") from None
    ctx.warnings.extend(labels.warnings)
    legs = _find_feet(ctx, labels, label)
    ctx.hips = np.stack([labels.chains[leg].hip_xyz_m for leg in LEGS])
    ctx.feet = {leg: report.foot for leg, report in legs.items()}

    estimates = check_masses(ctx)
    place_meshes(ctx)
    if ctx.resolver.missing_packages:
        raise RobotImportError(
            f"{label}: {missing_package_message(ctx.resolver.missing_packages[0])}"
        )
    add_contact_spheres(ctx)
    for chain in labels.chains.values():
        for joint in chain.joints:
            if joint.type == "continuous":
                make_revolute(joint.element)
                if joint.name not in limited:
                    ctx.warnings.append(
                        f"joint {joint.name}: continuous with limits; written as revolute"
                    )
    for item in estimates:
        set_inertial(tree.links[item.link].element, item)
    estimated = {item.link: item.mass_kg for item in estimates if item.mass_estimated}
    estimated_mass_kg = sum(estimated.values())
    mass_kg = sum(
        estimated.get(n, link.inertial.mass_kg if link.inertial else 0.0)
        for n, link in tree.links.items()
    )
    limits = _limits(labels)
    maps, notes = default_servo_maps(folder_name, model, _ranges(labels))
    ctx.warnings.extend(notes)
    urdf = serialize(
        tree.document, f"Imported by Trotter from {Path(label).name}; comments below mark changes"
    )
    _check_with_yourdfpy(urdf, label)

    result = ImportResult(
        name=folder_name,
        source=Path(label).name,
        urdf_robot_name=tree.name,
        base_link=ctx.base,
        forward=labels.forward,
        forward_source=labels.forward_source,
        label_source=labels.label_source,
        base_rotation=tuple(_rounded(row) for row in base_rotation(labels.forward)),
        joint_map=labels.joint_map(),
        legs=legs,
        joint_limits=limits,
        mass_kg=round(float(mass_kg), 9),
        estimated_mass_kg=round(float(estimated_mass_kg), 9),
        estimated_links=tuple(item.link for item in estimates),
        servo=model.key,
        warnings=tuple(ctx.warnings),
        folder=RobotFolder(folder_name, {}),
    )
    robot_json = {
        "name": folder_name,
        "urdf": URDF_FILE,
        "servo": model.robot_json(),
        "base_link": ctx.base,
        "forward": labels.forward,
        "joint_map": result.joint_map,
        "feet": result.feet,
    }
    files: dict[str, str | bytes | Path] = {
        URDF_FILE: urdf,
        ROBOT_FILE: json_text(robot_json),
        REPORT_FILE: json_text(result.to_dict()),
        **{path: json_text(document) for path, document in maps.items()},
        **ctx.resolver.copies(),
    }
    return dataclasses.replace(result, folder=RobotFolder(folder_name, files))


def import_urdf(
    path: Path | str,
    name: str | None = None,
    forward: str | None = None,
    joint_map: Mapping[str, str] | None = None,
    *,
    servo: str | ServoModel = DEFAULT_SERVO,
    packages: Mapping[str, Path | str] | None = None,
) -> ImportResult:
    """Import a ``.urdf`` or ``.xacro`` file; see the module docstring. Writes nothing.

    ``packages``: package name -> its folder, looked in first (``--package NAME=DIR``); then
    the file's own package, ``ROS_PACKAGE_PATH`` and the folders around the file."""
    path = Path(path)
    paths = PackagePaths.from_environment(packages)
    data, xacro_warnings = read_urdf_source(path, paths)
    return import_document(
        data, path.name, path.parent, name, forward, joint_map, servo, xacro_warnings, paths
    )


def import_urdf_text(
    text: str,
    name: str | None = None,
    forward: str | None = None,
    joint_map: Mapping[str, str] | None = None,
    *,
    servo: str | ServoModel = DEFAULT_SERVO,
) -> ImportResult:
    """Import URDF text from elsewhere (an upload): no xacro, and no file on this machine is
    read for its meshes, so every mesh becomes a stand-in shape."""
    return import_document(text.encode("utf-8"), "urdf", None, name, forward, joint_map, servo)


__all__ = ["ImportResult", "LegReport", "import_document", "import_urdf", "import_urdf_text"]
