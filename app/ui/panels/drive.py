"""The designer's Drive panel: steer the robot live through ``session.drive`` and show it
driving across the grid.

Controls: forward, sideways and turn sliders (cm/s, °/s), arrow buttons that nudge them, the
gait, Start and Stop, a link to the API's ``/drive`` page (keyboard, gamepad, phone: viser does
not pass key presses on), the "clipped" notice and the drive's status. Every slider change is a
``DriveCommand`` for ``session.drive.set_command``; the sliders follow the command, whoever set
it (this panel, the ``/drive`` page, the API).

The dead-man: ``session.drive`` stands the robot up when no command arrives for 0.5 s. The
/drive page keeps it alive by sending; this panel keeps its own command alive only while the
browser tab that set it is still connected to the designer, so a closed tab stops the robot as
a closed /drive page does.

Frames come from the drive's stream thread (``session.drive.subscribe``); the panel keeps the
newest one and the body's path so far, and the designer's playback clock draws them: the robot
where the drive has taken it, the commanded path (where the command held from now would take
the body: section 4.2's arc, ``app.planning.body_path``) and the planned path (where the planner has
taken it).
"""

from __future__ import annotations

import math
import socket
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import get_args

import numpy as np
import viser
from pydantic import ValidationError

from app.access.settings import ApiSettings
from app.planning.body_path import body_pose, to_world
from app.planning.drive_planner import DriveCommand, DriveFrame, DriveGait, undrivable_gait
from app.runtime.drive_session import DriveStatus
from app.runtime.session import Session
from app.ui.code_changes import CodeChanges
from app.ui.handles import set_value
from app.ui.scene import ScenePose

# The gaits a robot can be driven with (the pronk has a phase with no foot down).
DRIVE_GAITS: tuple[str, ...] = tuple(g for g in get_args(DriveGait) if undrivable_gait(g) is None)
# How far ahead the commanded path is drawn, and how much of the driven path is kept.
COMMANDED_PATH_S = 3.0
COMMANDED_PATH_SAMPLES = 60
TRAIL_FRAMES = 2000
# The arrow buttons' nudge per click, in the sliders' units.
NUDGE = {"forward": 2.0, "lateral": 2.0, "yaw": 10.0}
ARROWS_WALK = ("▲ forward", "▼ back", "■ zero")
ARROWS_SIDE = ("⟲ turn left", "◀ left", "▶ right", "⟳ turn right")


@dataclass(frozen=True)
class DriveAxis:
    """One drive slider: its ``DriveCommand`` field, label, range and unit conversion."""

    field: str
    label: str
    limit: float  # the slider runs from -limit to +limit, display units
    step: float
    scale: float  # display value = SI value × scale
    hint: str

    def to_display(self, value_si: float) -> float:
        return round(value_si * self.scale, 6)

    def to_si(self, value_display: float) -> float:
        return value_display / self.scale


DRIVE_AXES: dict[str, DriveAxis] = {
    "forward": DriveAxis("forward_mps", "Forward (cm/s)", 30.0, 0.5, 100.0, "< 0: backward"),
    "lateral": DriveAxis(
        "lateral_mps", "Sideways (cm/s)", 15.0, 0.5, 100.0, "Body speed to the left (< 0: right)"
    ),
    "yaw": DriveAxis(
        "yaw_rate_rad_s", "Turn (°/s)", 90.0, 1.0, 180.0 / math.pi, "Turn rate (> 0: left)"
    ),
}


@dataclass(frozen=True)
class DriveControls:
    sliders: dict[str, viser.GuiSliderHandle]  # by DRIVE_AXES key
    walk_arrows: viser.GuiButtonGroupHandle
    side_arrows: viser.GuiButtonGroupHandle
    gait: viser.GuiDropdownHandle
    start: viser.GuiButtonHandle
    stop: viser.GuiButtonHandle
    notice: viser.GuiMarkdownHandle  # the clipped notice, or why a command was refused
    status: viser.GuiMarkdownHandle
    link: viser.GuiMarkdownHandle
    preview: viser.GuiButtonHandle  # back to the gait preview once the drive has stopped


def drive_page_urls(settings: ApiSettings) -> list[str]:
    """Where a browser opens the API's /drive page: this machine's address first, then (for a
    wildcard bind) this machine's name, which a phone on the same network can use."""
    host = settings.host
    if host in ("0.0.0.0", "::", ""):
        hosts = ["127.0.0.1", socket.gethostname()]
    else:
        hosts = [f"[{host}]" if ":" in host else host]
    return [f"http://{name}:{settings.port}/drive" for name in dict.fromkeys(hosts)]


def build_drive_controls(server: viser.ViserServer, settings: ApiSettings) -> DriveControls:
    with server.gui.add_folder("Drive", expand_by_default=False):
        start = server.gui.add_button(
            "Start driving", icon=viser.Icon.PLAYER_PLAY, hint="Stand, then walk the command"
        )
        stop = server.gui.add_button(
            "Stop driving", icon=viser.Icon.PLAYER_STOP, color="red", hint="Back to a stand"
        )
        notice = server.gui.add_markdown("")
        sliders = {
            key: server.gui.add_slider(
                axis.label, -axis.limit, axis.limit, axis.step, 0.0, hint=axis.hint
            )
            for key, axis in DRIVE_AXES.items()
        }
        walk_arrows = server.gui.add_button_group("Walk", ARROWS_WALK)
        side_arrows = server.gui.add_button_group("Turn, step", ARROWS_SIDE)
        gait = server.gui.add_dropdown("Drive gait", DRIVE_GAITS, initial_value="trot")
        status = server.gui.add_markdown("")
        urls = drive_page_urls(settings)
        token_note = "" if settings.token is None else " (it asks for the API token)"
        link = server.gui.add_markdown(
            f"Keyboard, gamepad or phone: open [{urls[0]}]({urls[0]}){token_note}"
            + "".join(f", or [{url}]({url}) from another machine" for url in urls[1:])
        )
        preview = server.gui.add_button(
            "Back to the gait preview", icon=viser.Icon.ARROW_BACK, visible=False
        )
    return DriveControls(
        sliders=sliders,
        walk_arrows=walk_arrows,
        side_arrows=side_arrows,
        gait=gait,
        start=start,
        stop=stop,
        notice=notice,
        status=status,
        link=link,
        preview=preview,
    )


def _command_values(command: DriveCommand) -> dict[str, float]:
    return {key: float(getattr(command, axis.field)) for key, axis in DRIVE_AXES.items()}


def _status_markdown(status: DriveStatus) -> str:
    if not status.active:
        state = "**Stopped**"
    elif status.stopping:
        state = "**Stopping**: to a stand"
    else:
        state = "**Driving**, standing" if status.standing else "**Driving**, walking"
    gait = (
        status.gait if status.pending_gait is None else f"{status.gait}, then {status.pending_gait}"
    )
    c = status.commanded
    pose = status.body_pose
    lines = [
        f"{state} ({gait})  \n"
        f"Walking at {c.forward_mps * 100:.1f} cm/s forward, {c.lateral_mps * 100:.1f} cm/s "
        f"left, {math.degrees(c.yaw_rate_rad_s):.0f} °/s  \n"
        f"Body at x {pose.x_m * 100:.1f} cm, y {pose.y_m * 100:.1f} cm, heading "
        f"{math.degrees(pose.yaw_rad):.0f}°"
    ]
    if status.deadman_tripped:
        lines.append("  \nNo command for half a second: standing (the dead-man)")
    if status.error:
        lines.append(f"  \n**The drive ended:** {status.error}")
    return "".join(lines)


def _set_content(markdown: viser.GuiMarkdownHandle, content: str) -> None:
    if markdown.content != content:
        markdown.content = content


class DrivePanel:
    """The Drive panel and what the scene draws of the drive."""

    def __init__(
        self,
        server: viser.ViserServer,
        session: Session,
        settings: ApiSettings,
        on_view_change: Callable[[], None] | None = None,
    ) -> None:
        """``on_view_change`` is called (outside any lock) when the scene switches between the
        drive and the gait preview."""
        self.server = server
        self.session = session
        self.controls = build_drive_controls(server, settings)
        self._on_view_change = on_view_change
        self._lock = threading.Lock()
        self._applying = CodeChanges()
        self._frame: DriveFrame | None = None
        self._trail: deque[tuple[float, float]] = deque(maxlen=TRAIL_FRAMES)
        self._frames_seen = 0
        self._showing = False  # the scene shows the drive, not the gait preview
        self._sent: dict[str, float] | None = None  # the command this panel set last
        self._owner_client: int | None = None  # the tab that set it
        self._connect_callbacks()
        self._unsubscribe = session.drive.subscribe(self._on_frame)
        self.refresh()

    # --- callbacks: each only changes the drive ------------------------------------------

    def _connect_callbacks(self) -> None:
        c = self.controls
        for slider in c.sliders.values():
            slider.on_update(self._on_slider)
        c.gait.on_update(self._on_slider)
        c.walk_arrows.on_click(self._on_arrow)
        c.side_arrows.on_click(self._on_arrow)
        c.start.on_click(lambda event: self.start(event.client_id))
        c.stop.on_click(lambda _: self.stop())
        c.preview.on_click(lambda _: self.show_preview())

    def _on_slider(self, event: viser.GuiEvent) -> None:
        if self._applying.from_user():
            self.send(event.client_id)

    def _on_arrow(self, event: viser.GuiEvent) -> None:
        choice = str(event.target.value)
        values = self.slider_values()
        if choice.startswith("■"):
            values = dict.fromkeys(values, 0.0)
        else:
            key, sign = {
                "▲": ("forward", 1),
                "▼": ("forward", -1),
                "◀": ("lateral", 1),
                "▶": ("lateral", -1),
                "⟲": ("yaw", 1),
                "⟳": ("yaw", -1),
            }[choice[0]]
            values[key] += sign * NUDGE[key]
        with self._applying.setting():
            for key, value in values.items():
                slider = self.controls.sliders[key]
                set_value(slider, float(np.clip(value, slider.min, slider.max)))
        self.send(event.client_id)

    def slider_values(self) -> dict[str, float]:
        return {key: float(slider.value) for key, slider in self.controls.sliders.items()}

    def command(self) -> DriveCommand:
        """The sliders' command, in SI units (raises ValidationError beyond its bounds)."""
        values = self.slider_values()
        return DriveCommand(
            **{axis.field: axis.to_si(values[key]) for key, axis in DRIVE_AXES.items()},
            gait=self.controls.gait.value,
        )

    def send(self, client_id: int | None = None) -> None:
        """Hand the sliders' command to the drive; a refusal is shown in the notice."""
        try:
            command = self.command()
            self.session.drive.set_command(command)
        except (ValidationError, ValueError) as exc:
            message = exc.errors()[0]["msg"] if isinstance(exc, ValidationError) else str(exc)
            self.controls.notice.content = f"**Not applied:** {message}"
            return
        self._sent = _command_values(command)
        self._owner_client = client_id
        self.controls.notice.content = ""

    def start(self, client_id: int | None = None) -> None:
        self.send(client_id)
        try:
            self.session.drive.start()
        except Exception as exc:  # a refusal (not connected, a busy stream) is a visible line
            self.controls.notice.content = f"**Not started:** {str(exc).splitlines()[0]}"
            return
        self._show_drive(True)
        self.refresh()

    def stop(self) -> None:
        """Ramp down to a stand and end the drive; the command and the sliders go back to
        zero, so a later Start stands still until it is steered."""
        with self._applying.setting():
            for slider in self.controls.sliders.values():
                set_value(slider, 0.0)
        self.send()
        self.session.drive.stop()
        self._sent = None
        self.refresh()

    def show_preview(self) -> None:
        """Back to the gait preview (the plan playing), once the drive has stopped."""
        self._show_drive(False)

    # --- frames from the stream thread -----------------------------------------------------

    def _on_frame(self, frame: DriveFrame) -> None:
        pose = frame.body_pose
        with self._lock:
            self._frame = frame
            self._trail.append((float(pose.x_m), float(pose.y_m)))
            self._frames_seen += 1
        if not self._showing:
            self._show_drive(True)

    def _show_drive(self, showing: bool) -> None:
        if showing == self._showing:
            return
        if showing:
            with self._lock:
                if self._frame is None:
                    return
        self._showing = showing
        self.controls.preview.visible = False
        if self._on_view_change is not None:
            self._on_view_change()

    @property
    def showing_drive(self) -> bool:
        """Whether the scene shows the drive (else the gait preview)."""
        return self._showing

    @property
    def frames_seen(self) -> int:
        return self._frames_seen

    def latest_frame(self) -> DriveFrame | None:
        with self._lock:
            return self._frame

    def scene_pose(self) -> ScenePose | None:
        """The newest drive frame as a scene pose, or None when the scene shows the preview."""
        frame = self.latest_frame()
        if not self._showing or frame is None:
            return None
        pose = frame.body_pose
        return ScenePose(
            body_world_m=np.array([pose.x_m, pose.y_m, pose.height_m], dtype=float),
            joint_angles_rad=np.asarray(frame.joint_angles_rad, dtype=float),
            feet_world_m=np.asarray(frame.feet_world_m, dtype=float),
            contact=np.asarray(frame.contact, dtype=bool),
            body_yaw_rad=float(pose.yaw_rad),
        )

    def body_paths(self) -> tuple[np.ndarray, np.ndarray]:
        """(commanded, planned) body paths, (n, 2) world ground points each: where the user's
        command held from now takes the body, and where the drive has taken it so far."""
        frame = self.latest_frame()
        with self._lock:
            planned = np.array(self._trail, dtype=float).reshape(-1, 2)
        if frame is None:
            return np.zeros((0, 2)), planned
        command = self.session.drive.status().command
        pose = frame.body_pose
        times = np.linspace(0.0, COMMANDED_PATH_S, COMMANDED_PATH_SAMPLES)
        local, _ = body_pose(
            command.forward_mps, command.lateral_mps, command.yaw_rate_rad_s, times
        )
        here = np.array([pose.x_m, pose.y_m])
        return to_world(here, np.float64(pose.yaw_rad), local), planned

    # --- status ----------------------------------------------------------------------------

    def refresh(self) -> None:
        """Status, notice and sliders from the drive (10 Hz from the playback clock); keeps
        this panel's own command alive while the tab that set it is connected."""
        status = self.session.drive.status()
        c = self.controls
        with self._applying.setting():
            for key, value in _command_values(status.command).items():
                shown = DRIVE_AXES[key].to_display(value)
                slider = c.sliders[key]
                if slider.value != shown:
                    set_value(slider, float(np.clip(shown, slider.min, slider.max)))
            if c.gait.value != status.command.gait:
                set_value(c.gait, status.command.gait)
        # Sent only when changed: this runs ten times a second in every designer.
        _set_content(c.status, _status_markdown(status))
        if status.clipped:
            _set_content(c.notice, f"**Clipped:** {status.clipped}")
        elif c.notice.content.startswith("**Clipped"):
            c.notice.content = ""
        preview = self._showing and not status.active
        if c.preview.visible != preview:
            c.preview.visible = preview
        if (
            status.active
            and self._sent is not None
            and _command_values(status.command) == self._sent
            and any(self._sent.values())
            and self._owner_connected()
        ):
            self.session.drive.touch()

    def _owner_connected(self) -> bool:
        clients = self.server.get_clients()
        if self._owner_client is None:  # set from code: alive while any tab is open
            return bool(clients)
        return self._owner_client in clients

    def stop_listening(self) -> None:
        self._unsubscribe()
