"""The designer's Robot model panel: pick a robot of the library, edit it, save it as a new one.

The selector lists the library (built-in robots and the user's) and switches the session's
robot (``Session.set_robot``), live in every tab. "Edit this robot" rebuilds a paper-layout
robot from its dimensions (cm), joint limits (°), masses (kg, g) and servo with
``app.robot_import.builder.build_robot`` at each change: the folder goes to a scratch folder
(never the library) and becomes the session's robot, so the scene's URDF and meshes, the plan,
feasibility and charts follow. "Save as new robot" writes it into the user's library. A
refusal (a bad value, a taken name, a running stream) is one visible line in the panel.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path, PurePosixPath

import viser
import yourdfpy

from app.model.errors import RobotModelError
from app.model.geometry import JOINTS, Robot
from app.model.robot import load_robot
from app.model.robot_library import RobotLibraryError, list_robots, resolve_robot
from app.model.servo_library import DEFAULT_SERVO, servo_library
from app.robot_import import RobotFolder, RobotFolderError
from app.robot_import.builder import DIMENSION_RANGES_M, LinkMasses, build_robot
from app.robot_import.checked import save_checked
from app.runtime.session import Session
from app.servo.calibration import CalibrationError
from app.servo.streamer import StreamError
from app.ui.code_changes import CodeChanges
from app.ui.handles import set_value

DIMENSION_LABELS = {
    "b_m": "b: hip axes from centre, x (cm)",
    "w_m": "w: hip axes from centre, y (cm)",
    "h_m": "h: hip axes below centre (cm)",
    "l1_m": "L1: hip to shoulder (cm)",
    "l2_m": "L2: thigh (cm)",
    "l3_m": "L3: shank (cm)",
}
MASS_LABELS = {
    "body_kg": ("Body (kg)", 1.0),
    "hip_kg": ("Hip link, each (g)", 1000.0),
    "thigh_kg": ("Thigh, each (g)", 1000.0),
    "shank_kg": ("Shank, each (g)", 1000.0),
    "foot_kg": ("Foot, each (g)", 1000.0),
}
ROBOT_LABEL = "Robot from the library"
KEPT_SCRATCH_FOLDERS = 3  # the shown robot's, the one before (a physics run may read it), spare
SWITCH_ERRORS = (RobotLibraryError, RobotModelError, CalibrationError, StreamError)


@dataclass(frozen=True)
class RobotModelControls:
    robot: viser.GuiDropdownHandle  # the library
    refresh: viser.GuiButtonHandle
    message: viser.GuiMarkdownHandle  # what is shown, or why a switch or an edit was refused
    dimensions: dict[str, viser.GuiNumberHandle]  # by build_robot argument, shown in cm
    limits: dict[str, tuple[viser.GuiNumberHandle, viser.GuiNumberHandle]]  # joint: lower, upper °
    masses: dict[str, viser.GuiNumberHandle]  # by LinkMasses field, in kg or g
    servo: viser.GuiDropdownHandle
    discard: viser.GuiButtonHandle
    save_name: viser.GuiTextHandle
    save: viser.GuiButtonHandle
    save_message: viser.GuiMarkdownHandle


def build_robot_model_controls(server: viser.ViserServer, names: list[str]) -> RobotModelControls:
    with server.gui.add_folder("Robot model"):
        robot = server.gui.add_dropdown(ROBOT_LABEL, names, hint="built-in robots and yours")
        refresh = server.gui.add_button("Refresh the robot list", icon=viser.Icon.REFRESH)
        message = server.gui.add_markdown("")
        with server.gui.add_folder("Edit this robot", expand_by_default=False):
            dimensions = {
                key: server.gui.add_number(
                    label,
                    round(100 * max(low, 0.05), 1),
                    min=round(100 * low, 1),
                    max=round(100 * high, 1),
                    step=0.1,
                    hint=what,
                )
                for key, label in DIMENSION_LABELS.items()
                for low, high, what in (DIMENSION_RANGES_M[key],)
            }
            limits = {
                joint: (
                    server.gui.add_number(f"{joint} lower (°)", -45.0, min=-180, max=180, step=1),
                    server.gui.add_number(f"{joint} upper (°)", 45.0, min=-180, max=180, step=1),
                )
                for joint in JOINTS
            }
            masses = {
                key: server.gui.add_number(label, 0.1, min=0.0, step=0.001 if scale == 1 else 1)
                for key, (label, scale) in MASS_LABELS.items()
            }
            servo = server.gui.add_dropdown("Servo", list(servo_library()))
            discard = server.gui.add_button("Discard the edits", icon=viser.Icon.ARROW_BACK_UP)
            save_name = server.gui.add_text("New robot name", "my_robot")
            save = server.gui.add_button("Save as new robot", icon=viser.Icon.DEVICE_FLOPPY)
            save_message = server.gui.add_markdown("")
    return RobotModelControls(
        robot, refresh, message, dimensions, limits, masses, servo, discard, save_name, save,
        save_message,
    )  # fmt: skip


def _link_masses(robot: Robot) -> LinkMasses | None:
    """The body's and the LF leg's link masses from the robot's URDF, or None if it has none."""
    try:
        urdf = yourdfpy.URDF.load(str(robot.urdf_path), load_meshes=False)
    except Exception:  # the robot loaded, so this is unexpected; fall back to the servo's
        return None
    joint_map = getattr(robot, "joint_map", {name: name for name in robot.joint_names})
    links = [urdf.base_link] + [urdf.joint_map[joint_map[f"LF_{j}"]].child for j in JOINTS]
    foot = next((j.child for j in urdf.joint_map.values() if j.parent == links[-1]), None)
    links.append(foot or links[-1])
    try:
        kg = [float(urdf.link_map[name].inertial.mass) for name in links]
    except (AttributeError, KeyError, TypeError):
        return None
    return LinkMasses(*kg) if all(m > 0 for m in kg) else None


def _servo_check_note(robot: Robot) -> str:
    """The servo check's warning (``app.servo.strength``) as a paragraph, or nothing."""
    from app.servo.strength import check_servo

    try:
        warning = check_servo(robot).warning()
    except ValueError:
        return ""
    return "" if warning is None else f"\n\n**Servo check:** {warning}."


def _servo_key(robot: Robot) -> str:
    for key, model in servo_library().items():
        if model.name == robot.servo.name:
            return key
    return DEFAULT_SERVO


class RobotModelPanel:
    """The selector and the editor, wired to ``session.set_robot``."""

    def __init__(self, server: viser.ViserServer, session: Session) -> None:
        self.server = server
        self.session = session
        self.controls = build_robot_model_controls(server, self._names())
        self._showing = CodeChanges()
        self._scratch = Path(tempfile.mkdtemp(prefix="trotter-edit-"))
        self._edits = 0
        self._base: Path = session.robot_dir  # the library robot shown or being edited
        self._connect_callbacks()
        self.show_robot(session.robot)

    # --- what is shown ---------------------------------------------------------------------

    @property
    def editing(self) -> bool:
        """True while the session's robot is an unsaved edit."""
        return self._scratch in self.session.robot_dir.parents

    def _names(self, extra: str | None = None) -> list[str]:
        names = [entry.name for entry in list_robots()]
        if extra is not None and extra not in names:
            names.append(extra)  # a robot folder given by path (`--robot PATH`)
        return names

    def _set(self, handle: viser.GuiInputHandle, value: object) -> None:
        with self._quietly():
            set_value(handle, value)

    def _quietly(self) -> contextlib.AbstractContextManager[None]:
        return self._showing.setting()

    def _from_user(self) -> bool:
        return self._showing.from_user()

    def show_robot(self, robot: Robot) -> None:
        """Bring the selector and the fields to the session's robot (any tab, any source)."""
        c = self.controls
        if not self.editing:
            self._base = self.session.robot_dir
        name = self._base.name
        with self._quietly():
            c.robot.options = self._names(name)
            set_value(c.robot, name)
            data = robot.to_dict()
            paper = "b_m" in data
            for key, handle in c.dimensions.items():
                handle.disabled = not paper
                if paper:
                    set_value(handle, round(100 * data[key], 4))
            for j, joint in enumerate(JOINTS):
                lower, upper = c.limits[joint]
                set_value(lower, round(math.degrees(robot.joint_lower_rad[0, j]), 2))
                set_value(upper, round(math.degrees(robot.joint_upper_rad[0, j]), 2))
            masses = _link_masses(robot)
            if masses is not None:
                for key, handle in c.masses.items():
                    set_value(handle, round(getattr(masses, key) * MASS_LABELS[key][1], 4))
            set_value(c.servo, _servo_key(robot))
        if self.editing:
            c.message.content = (
                f"Editing a copy of **{name}**, not saved: *Save as new robot* keeps it."
            )
        elif paper:
            c.message.content = f"Robot **{name}** ({robot.servo.name.split(',')[0]})."
        else:
            c.message.content = (
                f"Robot **{name}**: its legs are not the paper's layout, so its dimensions "
                "come from its URDF and cannot be edited here."
            )
        c.message.content += _servo_check_note(robot)

    # --- callbacks -------------------------------------------------------------------------

    def _connect_callbacks(self) -> None:
        c = self.controls

        def user_only(action: Callable[[], object]) -> Callable[[viser.GuiEvent], None]:
            def callback(_: viser.GuiEvent) -> None:  # viser wants None back
                if self._from_user():
                    action()

            return callback

        c.robot.on_update(user_only(lambda: self.pick(c.robot.value)))
        c.refresh.on_click(user_only(self._refresh))
        for handle in (*c.dimensions.values(), *c.masses.values()):
            handle.on_update(user_only(self.edit))
        for lower, upper in c.limits.values():
            lower.on_update(user_only(self.edit))
            upper.on_update(user_only(self.edit))
        c.servo.on_update(user_only(self._on_servo))
        c.discard.on_click(user_only(lambda: self.pick(self._base.name, force=True)))
        c.save.on_click(user_only(lambda: self.save_as_new(c.save_name.value)))

    def _refresh(self) -> None:
        with self._quietly():
            self.controls.robot.options = self._names(self._base.name)

    def _refuse(self, message: str) -> None:
        self.controls.message.content = message
        self._set(self.controls.robot, self._base.name)

    def pick(self, name: str, force: bool = False) -> bool:
        """Switch to the library robot ``name``; a refusal is shown and changes nothing."""
        try:
            folder = resolve_robot(name) if "/" not in name else None
            if folder is None:
                raise RobotLibraryError(f"unknown robot {name!r}")
            if folder.resolve() == self.session.robot_dir.resolve() and not force:
                return True
            robot = load_robot(folder)
            self._base = folder
            self.session.set_robot(robot, source="ui")
        except SWITCH_ERRORS as exc:
            self._refuse(f"**Not switched:** {exc}")
            return False
        return True

    def _on_servo(self) -> None:
        """A new servo: its masses and the default limits within its travel, then rebuild."""
        key = self.controls.servo.value
        model = servo_library()[key]
        masses = LinkMasses.for_servo(model)
        half_deg = model.travel_deg / 2.0
        defaults = {"hip": 45.0, "shoulder": 90.0, "knee": 135.0}
        with self._quietly():
            for field in fields(masses):
                handle = self.controls.masses[field.name]
                set_value(
                    handle, round(getattr(masses, field.name) * MASS_LABELS[field.name][1], 4)
                )
            for joint, (lower, upper) in self.controls.limits.items():
                set_value(lower, -min(defaults[joint], half_deg))
                set_value(upper, min(defaults[joint], half_deg))
        self.edit()

    def _values(self, name: str) -> dict:
        c = self.controls
        masses = LinkMasses(
            **{key: float(h.value) / MASS_LABELS[key][1] for key, h in c.masses.items()}
        )
        return dict(
            name=name,
            **{key: float(h.value) / 100.0 for key, h in c.dimensions.items()},
            servo=c.servo.value,
            limits_rad={
                joint: (math.radians(float(lo.value)), math.radians(float(hi.value)))
                for joint, (lo, hi) in c.limits.items()
            },
            masses=masses,
        )

    def edit(self) -> bool:
        """Rebuild the robot from the fields and make it the session's (unsaved)."""
        if any(h.disabled for h in self.controls.dimensions.values()):
            self.controls.message.content = "**Not applied:** this robot cannot be edited here."
            return False
        self._edits += 1
        scratch = self._scratch / f"{self._edits:06d}"
        name = f"{self._base.name[:58]}-edit"
        try:
            folder = build_robot(**self._values(name))
            robot = load_robot(_write_scratch(folder, scratch / name))
            self.session.set_robot(robot, source="ui")
        except (RobotFolderError, *SWITCH_ERRORS) as exc:
            shutil.rmtree(scratch, ignore_errors=True)
            self.controls.message.content = f"**Not applied:** {exc}"
            return False
        self._forget_old_edits()
        return True

    def _forget_old_edits(self) -> None:
        folders = sorted(p for p in self._scratch.iterdir() if p.is_dir())
        for old in folders[:-KEPT_SCRATCH_FOLDERS]:
            shutil.rmtree(old, ignore_errors=True)

    def save_as_new(self, name: str) -> bool:
        """Write the robot of the fields into the user's library and switch to it."""
        c = self.controls
        if any(h.disabled for h in c.dimensions.values()):
            c.save_message.content = "**Not saved:** this robot cannot be edited here."
            return False
        try:
            path, robot = save_checked(build_robot(**self._values(name)))
        except RobotFolderError as exc:
            c.save_message.content = f"**Not saved:** {exc}"
            return False
        self._base = path
        try:
            self.session.set_robot(robot, source="ui")
        except SWITCH_ERRORS as exc:
            c.save_message.content = f"Saved **{path.name}**, not switched to it: {exc}"
            self._refresh()
            return True
        c.save_message.content = f"Saved **{path.name}** in your robot library."
        return True

    def stop(self) -> None:
        shutil.rmtree(self._scratch, ignore_errors=True)


def _write_scratch(folder: RobotFolder, target: Path) -> Path:
    """Write the folder's files under ``target`` (a scratch copy: no fsync, no staging)."""
    for relative, value in folder.files.items():
        path = target.joinpath(*PurePosixPath(relative).parts)
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(value, Path):
            shutil.copyfile(value, path)
        else:
            path.write_bytes(value.encode("utf-8") if isinstance(value, str) else value)
    return target
