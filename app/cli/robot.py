"""``trotter robot import | new | list | show``: the robot library.

``import`` reads a URDF or xacro, ``new`` builds a paper-layout robot from its dimensions; both
write a robot folder into the user's library (``<data dir>/robots/NAME/``) only once Trotter
can plan for it, and print what they found. ``list`` shows the built-in and the user's robots,
``show`` one robot's model. Any robot of the library is then ``--robot NAME`` everywhere.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from app.cli.common import Command, Parser, UserError
from app.core import errors
from app.model.geometry import JOINTS, LEGS, Robot
from app.model.robot import load_robot
from app.model.robot_library import is_builtin, list_robots, resolve_robot
from app.model.servo_library import (
    DEFAULT_SERVO,
    ServoLibraryError,
    ServoModel,
    resolve_servo,
    servo_library,
)
from app.planning.default_gait import DefaultGaitError, default_gait_line, robot_default_gait

FORWARD_CHOICES = ("+x", "-x", "+y", "-y")


# --- what we print ------------------------------------------------------------------------------


def _cm(value_m: float) -> str:
    return f"{100 * value_m:.1f} cm"


def _limits_lines(limits: dict[str, dict]) -> list[str]:
    lines = []
    for leg in LEGS:
        cells = []
        for joint in JOINTS:
            pair = limits[f"{leg}_{joint}"]
            lower, upper = pair.get("lower_rad"), pair.get("upper_rad")
            if lower is None or upper is None:
                cells.append(f"{joint} (no limits)")
            else:
                cells.append(f"{joint} {math.degrees(lower):.0f}..{math.degrees(upper):.0f}°")
        lines.append(f"    {leg}: " + ", ".join(cells))
    return lines


def _joint_map_lines(joint_map: dict[str, str]) -> list[str]:
    return [
        f"    {leg}: " + ", ".join(f"{joint} = {joint_map[f'{leg}_{joint}']}" for joint in JOINTS)
        for leg in LEGS
    ]


def robot_summary(robot: Robot, folder: Path) -> list[str]:
    """The loaded model, as ``robot show`` and ``robot new`` print it."""
    data = robot.to_dict()
    lines = [f"robot {folder.name}: {folder}" + (" (built-in)" if is_builtin(folder) else "")]
    if "b_m" in data:
        lines.append(
            "  dimensions (paper layout): "
            + ", ".join(
                f"{label} {_cm(data[key])}"
                for label, key in (
                    ("b", "b_m"),
                    ("w", "w_m"),
                    ("h", "h_m"),
                    ("L1", "l1_m"),
                    ("L2", "l2_m"),
                    ("L3", "l3_m"),
                )
            )
        )
    hips = robot.hip_positions_m
    lines.append(
        "  hips (body frame): "
        + ", ".join(
            f"{leg} ({', '.join(f'{v:+.3f}' for v in hips[i])}) m" for i, leg in enumerate(LEGS)
        )
    )
    lines.append(f"  base link: {data.get('base_link', 'base_link')}")
    joint_map = data.get("joint_map") or {name: name for name in robot.joint_names}
    lines.append("  joint map (ours = URDF):")
    lines += _joint_map_lines(joint_map)
    lines.append("  joint limits:")
    lines += _limits_lines(robot.limits_dict())
    servo = robot.servo
    lines.append(
        f"  servo: {servo.name} ({servo.seconds_per_60deg:g} s/60°, "
        f"{servo.stall_torque_nm:g} N·m stall)"
    )
    return lines


def mass_lines(robot: Robot, folder: Path) -> list[str]:
    """The robot's total mass (its URDF's links), and what an import estimated of it."""
    from app.model.mass import robot_mass_model

    total = robot_mass_model(robot).total_mass_kg
    line = f"  mass: {total:.3f} kg"
    try:
        report = json.loads((folder / "import_report.json").read_text(encoding="utf-8"))
        estimated = float(report["estimated_mass_kg"])
    except (OSError, ValueError, KeyError, TypeError):
        return [line]
    share = estimated / total if total > 0 else 0.0
    return [f"{line}, of which {estimated:.3f} kg ({100 * share:.0f} %) estimated at import"]


def servo_check_lines(robot: Robot) -> list[str]:
    """``app.servo.strength``'s check of the stand pose, or why there is none."""
    from app.servo.strength import check_servo

    try:
        return check_servo(robot).lines()
    except ValueError as exc:
        return [f"  servo check: none ({exc})"]


def import_lines(report: dict, path: Path) -> list[str]:
    """What an import found, from ``ImportResult.to_dict()``."""
    lines = [f"imported {report['source']} as robot {report['name']}: {path}"]
    lines.append(
        f"  base link {report['base_link']}, facing {report['forward']} "
        f"({report['forward_source']}), legs labelled from the {report['label_source']}"
    )
    lines.append("  legs (body frame, zero pose):")
    for leg in LEGS:
        item = report["legs"][leg]
        hip = ", ".join(f"{v:+.3f}" for v in item["hip_xyz_m"])
        lengths = " / ".join(_cm(v) for v in item["link_lengths_m"])
        lines.append(
            f"    {leg}: hip ({hip}) m, links {lengths}, foot {item['foot_link']} "
            f"({item['foot_source']})"
        )
    lines.append("  joint map (ours = URDF):")
    lines += _joint_map_lines(report["joint_map"])
    lines.append("  joint limits:")
    lines += _limits_lines(report["joint_limits"])
    total, estimated = report["mass_kg"], report.get("estimated_mass_kg", 0.0)
    share = estimated / total if total > 0 else 0.0
    lines.append(
        f"  mass: {total:.3f} kg, of which {estimated:.3f} kg ({100 * share:.0f} %) estimated "
        f"(links without a mass); servo {report['servo']}"
    )
    if report["estimated_links"]:
        lines.append(f"  inertia estimated for: {', '.join(report['estimated_links'])}")
    warnings = report["warnings"]
    lines.append(f"  {len(warnings)} warning(s)" + (":" if warnings else ""))
    lines += [f"    - {warning}" for warning in warnings]
    return lines


# --- import ------------------------------------------------------------------------------------


def _read_map(path: Path | None) -> dict | None:
    if path is None:
        return None
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise UserError(f"--map {path}: cannot read it ({reason})") from None
    except json.JSONDecodeError as exc:
        raise UserError(f"--map {path}: not valid JSON (line {exc.lineno})") from None
    if not isinstance(document, dict):
        raise UserError(f"--map {path}: must be a JSON object of our joint name -> URDF joint")
    return document


def add_import_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="FILE", help="a .urdf or .xacro file")
    parser.add_argument("--name", help="the robot's name in the library (default: the URDF's)")
    parser.add_argument(
        "--forward", choices=FORWARD_CHOICES, help="the base frame axis the robot faces"
    )
    parser.add_argument(
        "--map",
        type=Path,
        metavar="MAP.json",
        help='joint map file {"LF_hip": "<URDF joint>", ...} (a partial map is fine)',
    )
    _add_servo_argument(parser)
    parser.add_argument(
        "--package",
        action="append",
        default=[],
        metavar="NAME=DIR",
        help="where ROS package NAME is, for $(find NAME) and package://NAME/ (repeatable; "
        "looked in before the file's own package and ROS_PACKAGE_PATH)",
    )
    parser.add_argument("--overwrite", action="store_true", help="replace a robot of that name")


def _servo(spec: str) -> ServoModel:
    try:
        return resolve_servo(spec)
    except ServoLibraryError as exc:
        raise UserError(f"--servo: {exc}") from None


def _packages(flags: list[str]) -> dict[str, Path]:
    from app.robot_import import RobotImportError
    from app.robot_import.packages import parse_package_flag

    found: dict[str, Path] = {}
    for flag in flags:
        try:
            name, folder = parse_package_flag(flag)
        except RobotImportError as exc:
            raise UserError(str(exc)) from None
        if found.get(name, folder) != folder:
            raise UserError(f"--package {name}: given twice, as {found[name]} and {folder}")
        found[name] = folder
    return found


def run_import(args: argparse.Namespace) -> int:
    from app.robot_import import RobotFolderError, import_urdf
    from app.robot_import.checked import save_checked

    joint_map = _read_map(args.map)
    servo = _servo(args.servo)
    packages = _packages(args.package)
    try:
        result = import_urdf(
            args.file, args.name, args.forward, joint_map, servo=servo, packages=packages
        )
        path, robot = save_checked(result.folder, overwrite=args.overwrite)
    except RobotFolderError as exc:
        raise UserError(str(exc)) from None
    print("\n".join(import_lines(result.to_dict(), path)))
    print("\n".join([*servo_check_lines(robot), default_gait_line(robot)]))
    print(f"plan for it with: trotter plan --robot {result.name}")
    return 0


# --- new ---------------------------------------------------------------------------------------


def _add_servo_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--servo",
        default=DEFAULT_SERVO,
        metavar="SERVO",
        help=f"servo model, one of {', '.join(servo_library())}; or a servo file of your own "
        "(SERVO.json: the fields of an assets/servos.json entry)",
    )


def add_new_arguments(parser: argparse.ArgumentParser) -> None:
    from app.robot_import.dimensions import DIMENSION_RANGES_M

    parser.add_argument("name", metavar="NAME", help="the new robot's name in the library")
    group = parser.add_argument_group("dimensions (m, the paper's Fig. 2)")
    for key, (low, high, what) in DIMENSION_RANGES_M.items():
        flag = "--" + key.removesuffix("_m")
        group.add_argument(flag, type=float, required=True, help=f"{what} ({low:g}-{high:g} m)")
    _add_servo_argument(parser)
    parser.add_argument("--mass", type=float, help="total mass (kg; default: from the servo)")
    parser.add_argument("--overwrite", action="store_true", help="replace a robot of that name")


def _flag_named(message: str) -> str:
    """``b_m: 2 m is outside …`` -> ``--b: 2 m is outside …``: name the flag the user typed."""
    for field, flag in (
        *((k, "--" + k.removesuffix("_m")) for k in _DIMENSIONS),
        ("mass_kg", "--mass"),
    ):
        if message.startswith(f"{field}:") or message.startswith(f"{field} "):
            return flag + message[len(field) :]
    return message


_DIMENSIONS = ("b_m", "w_m", "h_m", "l1_m", "l2_m", "l3_m")


def run_new(args: argparse.Namespace) -> int:
    from app.robot_import import RobotFolderError
    from app.robot_import.builder import build_robot
    from app.robot_import.checked import save_checked

    servo = _servo(args.servo)
    try:
        folder = build_robot(
            args.name, args.b, args.w, args.h, args.l1, args.l2, args.l3,
            servo=servo, mass_kg=args.mass,
        )  # fmt: skip
        path, robot = save_checked(folder, overwrite=args.overwrite)
    except RobotFolderError as exc:
        raise UserError(_flag_named(str(exc))) from None
    print("built " + "\n".join(robot_summary(robot, path)))
    print(
        "\n".join([*mass_lines(robot, path), *servo_check_lines(robot), default_gait_line(robot)])
    )
    print(f"plan for it with: trotter plan --robot {folder.name}")
    return 0


# --- list and show -----------------------------------------------------------------------------


def add_list_arguments(parser: argparse.ArgumentParser) -> None:
    del parser  # no options


def run_list(args: argparse.Namespace) -> int:
    del args
    for entry in list_robots():
        print(f"{entry.name}\t{'built-in' if entry.builtin else 'yours'}\t{entry.path}")
    return 0


def add_show_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("robot", metavar="NAME|PATH", help="a robot of the library, or a folder")
    parser.add_argument("--format", choices=("text", "json"), default="text")


def run_show(args: argparse.Namespace) -> int:
    try:
        folder = resolve_robot(args.robot)
        robot = load_robot(folder)
    except errors.UserError as exc:  # the library's: a bad name or robot folder
        raise UserError(str(exc)) from None
    if args.format == "json":
        from app.model.robot_library import robot_model_dict
        from app.servo.strength import check_servo

        data = robot_model_dict(robot, folder)
        try:
            data["servo_check"] = check_servo(robot).to_dict()
        except ValueError as exc:
            data["servo_check"] = {"error": str(exc)}
        try:
            data["default_gait"] = robot_default_gait(robot).model_dump(mode="json")
        except DefaultGaitError as exc:
            data["default_gait"] = {"error": str(exc)}
        print(json.dumps(data, indent=1))
        return 0
    print("\n".join(robot_summary(robot, folder)))
    print(
        "\n".join([*mass_lines(robot, folder), *servo_check_lines(robot), default_gait_line(robot)])
    )
    return 0


# --- the group ---------------------------------------------------------------------------------

ACTIONS = (
    ("import", "import a quadruped URDF or xacro into your robot library", add_import_arguments,
     run_import),
    ("new", "build a paper-layout robot from its dimensions", add_new_arguments, run_new),
    ("list", "list the robots: built-in and yours", add_list_arguments, run_list),
    ("show", "show a robot's model: dimensions, legs, joint map, limits, servo, default gait",
     add_show_arguments, run_show),
)  # fmt: skip


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", parser_class=Parser)
    sub.required = True
    for name, help_text, add, run_action in ACTIONS:
        action = sub.add_parser(name, help=help_text, description=help_text)
        add(action)
        action.set_defaults(run_action=run_action)


def run(args: argparse.Namespace) -> int:
    return args.run_action(args)


COMMANDS = (Command("robot", "the robot library: import, new, list, show", add_arguments, run),)
