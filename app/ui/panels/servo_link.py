"""The designer's Servo link and Calibration panels, and the big Stop button.

The Stop button sits above the designer's tabs (``app.ui.tabs``), the panels in the tab given.

Servo link: backend and port (pyserial's port list, or a device path or a pyserial URL that
``app.access.ports`` allows: no network connection beyond loopback unless the server was started
with ``--allow-network-ports``), baud rate, or a PCA9685's I2C bus, address, PWM frequency and
OE GPIO; connect and disconnect, one-click "Upload & play N cycles" with a progress bar, and
Stop. "Export firmware" downloads the Arduino + PCA9685 sketch with the plan baked in (a zip),
behind the same checks as an upload.
Calibration: pick a joint, nudge its neutral pulse and direction while the servo moves live,
send the neutral or stand pose to check, save the map. On a PCA9685 it shows the pulse step (µs)
that every pulse is rounded to. Everything goes through the session's
``ServoController``, which validates every frame before a byte is sent.

The virtual controller's decoded pose is drawn as a translucent robot beside the planned one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import viser

from app.access.ports import serial_port_refusal
from app.access.settings import ApiSettings, remote_hardware_refusal
from app.core.errors import HardwareError, UserError
from app.model.geometry import Robot
from app.runtime.session import Session
from app.servo.arduino_export import SKETCH_NAME, export_sketch
from app.servo.backends import list_ports
from app.servo.calibration import JOINT_NAMES, CalibrationError, PlanRefusedError
from app.servo.controller import (
    BACKEND_KINDS,
    SERIAL_KINDS,
    ControllerStatus,
    LinkChoice,
)
from app.servo.pca9685_backend import Pca9685Settings, address_refusal
from app.servo.pca9685_counts import prescale_for
from app.servo.streamer import StreamError, StreamState
from app.ui.fast_urdf import add_robot_urdf, remove_urdf
from app.ui.frame_poses import send_positions
from app.ui.handles import set_value
from app.ui.tabs import RELAX_ORDER, STOP_ORDER

if TYPE_CHECKING:  # viser does not re-export the type its add_progress_bar returns
    from viser._gui_handles import GuiProgressBarHandle

BAUD_RATES = ("9600", "38400", "57600", "115200", "230400")
NO_PORT = "(type a device or URL below)"
SIM_GHOST_OFFSET_M = np.array([0.0, 0.4, 0.0])
SIM_GHOST_COLOR = (1.0, 0.55, 0.1, 0.45)
MAX_CYCLES = 1000
# A user mistake, a bare ValueError (a settings field), a refusal in the streamer's state or a
# port that fails: each is one line in the panel.
USER_ERRORS = (UserError, ValueError, StreamError, HardwareError)


@dataclass(frozen=True)
class RobotControls:
    stop: viser.GuiButtonHandle
    relax_on_stop: viser.GuiCheckboxHandle
    backend: viser.GuiDropdownHandle
    ports: viser.GuiDropdownHandle
    refresh_ports: viser.GuiButtonHandle
    port: viser.GuiTextHandle
    baud: viser.GuiDropdownHandle
    i2c_bus: viser.GuiNumberHandle
    i2c_address: viser.GuiTextHandle
    pwm_frequency: viser.GuiNumberHandle
    oe_gpio: viser.GuiTextHandle
    connect: viser.GuiButtonHandle
    disconnect: viser.GuiButtonHandle
    cycles: viser.GuiNumberHandle
    upload: viser.GuiButtonHandle
    progress: GuiProgressBarHandle
    notice: viser.GuiMarkdownHandle  # a refusal or an error, kept until the next user action
    status: viser.GuiMarkdownHandle  # the link and the stream, rewritten by every refresh
    show_sim: viser.GuiCheckboxHandle
    export_firmware: viser.GuiButtonHandle


@dataclass(frozen=True)
class CalibrationControls:
    joint: viser.GuiDropdownHandle
    neutral: viser.GuiSliderHandle
    direction: viser.GuiDropdownHandle
    zero_pose: viser.GuiButtonHandle
    stand_pose: viser.GuiButtonHandle
    save: viser.GuiButtonHandle
    message: viser.GuiMarkdownHandle
    step: viser.GuiMarkdownHandle  # the PCA9685's pulse step, when that is the link


def _port_options() -> list[str]:
    return [NO_PORT, *(p.device for p in list_ports())]


def build_stop_button(
    server: viser.ViserServer,
) -> tuple[viser.GuiButtonHandle, viser.GuiCheckboxHandle]:
    stop = server.gui.add_button(
        "STOP servos",
        color="red",
        icon=viser.Icon.HAND_STOP,
        hint="Emergency stop",
        order=STOP_ORDER,
    )
    relax = server.gui.add_checkbox("Relax servos on stop", False, order=RELAX_ORDER)
    return stop, relax


def build_robot_controls(
    server: viser.ViserServer, choice: LinkChoice, tab: viser.GuiTabHandle
) -> RobotControls:
    """The Stop button above the tabs, the Servo link folder in ``tab``."""
    stop, relax = build_stop_button(server)
    with tab, server.gui.add_folder("Servo link"):
        backend = server.gui.add_dropdown(
            "Backend",
            BACKEND_KINDS,
            initial_value=choice.kind,
            hint="sim: the built-in virtual SSC-32; pca9685: a PCA9685 on this machine's I2C",
        )
        ports = server.gui.add_dropdown("Serial port", _port_options())
        refresh = server.gui.add_button("Refresh ports", icon=viser.Icon.REFRESH)
        port = server.gui.add_text("Port (device or pyserial URL)", choice.port or "")
        baud_rates = tuple(dict.fromkeys((*BAUD_RATES, str(choice.baud))))
        baud = server.gui.add_dropdown("Baud (bit/s)", baud_rates, initial_value=str(choice.baud))
        pca = choice.pca9685
        i2c_bus = server.gui.add_number("PCA9685 I2C bus (/dev/i2c-N)", pca.bus, min=0, step=1)
        i2c_address = server.gui.add_text("PCA9685 I2C address (hex)", f"0x{pca.address:02X}")
        pwm_frequency = server.gui.add_number(
            "PCA9685 PWM frequency (Hz)", pca.frequency_hz, min=24.0, max=1526.0, step=1.0
        )
        oe_gpio = server.gui.add_text(
            "PCA9685 OE GPIO (blank: none)", "" if pca.oe_gpio is None else str(pca.oe_gpio)
        )
        connect = server.gui.add_button("Connect", icon=viser.Icon.PLUG_CONNECTED)
        disconnect = server.gui.add_button("Disconnect", icon=viser.Icon.PLUG_CONNECTED_X)
        cycles = server.gui.add_number("Cycles to play", 5, min=1, max=MAX_CYCLES, step=1)
        upload = server.gui.add_button("Upload & play", icon=viser.Icon.PLAYER_PLAY, color="green")
        progress = server.gui.add_progress_bar(0.0)
        notice = server.gui.add_markdown("")
        status = server.gui.add_markdown("")
        show_sim = server.gui.add_checkbox("Show the servo controller's pose", True)
        export_firmware = server.gui.add_button(
            "Export firmware",
            icon=viser.Icon.DOWNLOAD,
            hint="The Arduino + PCA9685 sketch with this plan baked in (a zip; docs/firmware.md)",
        )
    return RobotControls(
        stop, relax, backend, ports, refresh, port, baud, i2c_bus, i2c_address, pwm_frequency,
        oe_gpio, connect, disconnect, cycles, upload, progress, notice, status, show_sim,
        export_firmware=export_firmware,
    )  # fmt: skip


def build_calibration_controls(server: viser.ViserServer, neutral_us: float) -> CalibrationControls:
    with server.gui.add_folder("Calibration", expand_by_default=False):
        joint = server.gui.add_dropdown("Joint", JOINT_NAMES)
        neutral = server.gui.add_slider("Neutral pulse (µs)", 500, 2500, 1, round(neutral_us))
        direction = server.gui.add_dropdown("Direction", ("+1", "-1"))
        zero_pose = server.gui.add_button("Send the neutral pose (all joints 0 rad)")
        stand_pose = server.gui.add_button("Send the stand pose")
        save = server.gui.add_button("Save calibration", icon=viser.Icon.DEVICE_FLOPPY)
        message = server.gui.add_markdown("")
        step = server.gui.add_markdown("")
    return CalibrationControls(
        joint, neutral, direction, zero_pose, stand_pose, save, message, step
    )


def _stream_markdown(status: ControllerStatus) -> str:
    connection, stream = status.connection, status.stream
    link = (
        f"**{connection.description}**" + (f" on `{connection.port}`" if connection.port else "")
        if connection.connected
        else "**not connected**"
    )
    lines = [f"Link: {link}", f"Stream: **{stream.state.value}**"]
    if stream.frames_total:
        lines[-1] += f", {stream.frames_sent} of {stream.frames_total} frames sent"
    elif stream.frames_sent:
        lines[-1] += f", {stream.frames_sent} frames sent"
    if stream.stats is not None:
        lines.append(
            f"Lateness: p50 {stream.stats.lateness_p50_s * 1e3:.2f} ms, "
            f"p99 {stream.stats.lateness_p99_s * 1e3:.2f} ms"
        )
    if stream.stop_latency_s is not None:
        lines.append(f"Stopped {stream.stop_latency_s * 1e3:.1f} ms after Stop")
    if status.error:
        lines.append(f"**Error:** {status.error}")
    return "  \n".join(lines)


class ServoLinkPanel:
    """The Servo link and Calibration panels, in ``tab``, wired to ``session.servo``."""

    def __init__(
        self,
        server: viser.ViserServer,
        session: Session,
        settings: ApiSettings,
        tab: viser.GuiTabHandle,
    ) -> None:
        self.server = server
        self.session = session
        self.settings = settings
        self.robot = build_robot_controls(server, session.servo.link_choice, tab)
        with tab:
            self.calibration = build_calibration_controls(
                server, session.servo.servo_map.joints[JOINT_NAMES[0]].neutral_us
            )
        self.ghost_base = server.scene.add_frame("/sim_robot", show_axes=False)
        self.ghost = add_robot_urdf(
            server, session.robot, "/sim_robot", mesh_color_override=SIM_GHOST_COLOR
        )
        self._cfg_index = self.ghost.cfg_index(list(session.robot.urdf_joint_names))
        self._shown: tuple[np.ndarray, np.ndarray] | None = None
        self._noticed_stream_error: str | None = None
        self._connect_callbacks()
        self.refresh_status()

    def set_robot(self, robot: Robot) -> None:
        """Draw the virtual controller's pose on ``robot`` from now on."""
        remove_urdf(self.ghost)
        self.ghost = add_robot_urdf(
            self.server, robot, "/sim_robot", mesh_color_override=SIM_GHOST_COLOR
        )
        self._cfg_index = self.ghost.cfg_index(list(robot.urdf_joint_names))
        self._show_joint()

    # --- callbacks ---------------------------------------------------------------------------

    def _connect_callbacks(self) -> None:
        r, c = self.robot, self.calibration
        r.stop.on_click(lambda _: self.stop())
        r.ports.on_update(lambda _: self._pick_port())
        r.refresh_ports.on_click(lambda _: setattr(r.ports, "options", _port_options()))

        # viser wants callbacks that return None (or a coroutine): these drop the bool results.
        @r.connect.on_click
        def _on_connect(_: viser.GuiEvent) -> None:
            self.connect()

        @r.disconnect.on_click
        def _on_disconnect(_: viser.GuiEvent) -> None:
            self.disconnect()

        @r.upload.on_click
        def _on_upload(_: viser.GuiEvent) -> None:
            self.upload()

        @r.export_firmware.on_click
        def _on_export_firmware(event: viser.GuiEvent) -> None:
            self.export_firmware(event.client)

        r.show_sim.on_update(lambda _: setattr(self.ghost_base, "visible", r.show_sim.value))
        c.joint.on_update(lambda _: self._show_joint())
        c.neutral.on_update(lambda _: self._nudge(neutral_us=float(c.neutral.value)))
        c.direction.on_update(lambda _: self._nudge(direction=int(c.direction.value)))
        c.zero_pose.on_click(lambda _: self._calibration_call(self.session.servo.neutral))
        c.stand_pose.on_click(
            lambda _: self._calibration_call(
                lambda: self.session.servo.stand(self.session.params.body_height_m)
            )
        )
        c.save.on_click(lambda _: self._save())

    def refuse(self, message: str) -> None:
        """Show a refusal or an error until the user's next action in the Servo link panel (the
        status below it is rewritten ten times a second)."""
        self.robot.notice.content = message

    def clear_notice(self) -> None:
        self.robot.notice.content = ""

    def _guarded(self, action: Callable[[], object], failed: str = "Not done") -> bool:
        """Run a servo action; a user-facing failure becomes one line in the panel's notice."""
        try:
            action()
        except USER_ERRORS as exc:
            self.refuse(f"**{failed}:** {exc}")
            if isinstance(exc, CalibrationError):
                self.calibration.message.content = f"**Servo map refused:** {exc}"
            return False
        self.refresh_status()
        return True

    def _pick_port(self) -> None:
        if self.robot.ports.value != NO_PORT:
            set_value(self.robot.port, self.robot.ports.value)

    def connect(self) -> bool:
        self.clear_notice()
        kind = self.robot.backend.value
        refusal = remote_hardware_refusal(self.settings, kind)
        if refusal:
            self.refuse(f"**Not connected:** {refusal}")
            return False
        if kind not in SERIAL_KINDS and kind != "sim":
            try:
                settings = self._pca9685_settings()
            except ValueError as exc:
                self.refuse(f"**Not connected:** {exc}")
                return False
            return self._guarded(
                lambda: self.session.servo.connect(kind, pca9685=settings), "Not connected"
            )
        port = self.robot.port.value.strip() or None
        if kind != "sim" and port is None:
            self.refuse("**Not connected:** choose a serial port or type one")
            return False
        refusal = serial_port_refusal(port, self.settings.allow_network_ports) if port else None
        if refusal:
            self.refuse(f"**Not connected:** {refusal}")
            return False
        return self._guarded(
            lambda: self.session.servo.connect(kind, port, int(self.robot.baud.value)),
            "Not connected",
        )

    def _pca9685_settings(self) -> Pca9685Settings:
        """The panel's PCA9685 fields, or ValueError with a one-line reason."""
        r = self.robot
        bus = r.i2c_bus.value
        if bus < 0 or bus != int(bus):
            raise ValueError(f"I2C bus {bus} must be a whole number, 0 or more")
        text = r.i2c_address.value.strip()
        try:
            address = int(text, 0) if text.lower().startswith("0x") else int(text, 16)
        except ValueError:
            raise ValueError(f"I2C address {text!r} is not a hex number (e.g. 0x40)") from None
        refusal = address_refusal(address)
        if refusal:
            raise ValueError(refusal)
        frequency_hz = float(r.pwm_frequency.value)
        prescale_for(frequency_hz)
        oe_text = r.oe_gpio.value.strip()
        if oe_text and not oe_text.isdigit():
            raise ValueError(f"OE GPIO {oe_text!r} must be a line number or blank")
        return Pca9685Settings(int(bus), address, frequency_hz, int(oe_text) if oe_text else None)

    def disconnect(self) -> bool:
        self.clear_notice()
        return self._guarded(self.session.servo.disconnect)

    def upload(self) -> bool:
        self.clear_notice()
        cycles = int(self.robot.cycles.value)
        if not 1 <= cycles <= MAX_CYCLES:
            self.refuse(f"**Not started:** cycles must be 1-{MAX_CYCLES}")
            return False
        return self._guarded(lambda: self.session.upload(cycles), "Not started")

    def export_firmware(self, client: viser.ClientHandle | None) -> bytes | None:
        """Send the sketch zip to ``client`` (every client if None) as a download; the zip, or
        None with the refusal shown in the notice."""
        self.clear_notice()
        try:
            sketch = export_sketch(self.session.plan, self.session.servo.servo_map)
        except PlanRefusedError as exc:
            self.refuse(f"**Not exported:** {exc}")
            return None
        data = sketch.zip_bytes()
        target = client if client is not None else self.server
        target.send_file_download(f"{SKETCH_NAME}.zip", data, save_immediately=True)
        self.refuse(
            f"Exported {SKETCH_NAME}.zip: {sketch.counts.shape[0]} keyframes, PCA9685 at "
            f"{sketch.timing.summary()}"
        )
        return data

    def stop(self) -> None:
        self.clear_notice()
        self.session.stop(relax=bool(self.robot.relax_on_stop.value))
        self.refresh_status()

    def _show_joint(self) -> None:
        servo = self.session.servo.servo_map.joints[self.calibration.joint.value]
        set_value(self.calibration.neutral, round(servo.neutral_us))
        set_value(self.calibration.direction, "+1" if servo.direction > 0 else "-1")

    def _nudge(self, *, neutral_us: float | None = None, direction: int | None = None) -> None:
        joint = self.calibration.joint.value
        current = self.session.servo.servo_map.joints[joint]
        change = {"neutral_us": neutral_us, "direction": direction}
        if all(value is None or getattr(current, key) == value for key, value in change.items()):
            return  # the panel is only showing the joint it switched to
        self._calibration_call(
            lambda: self.session.servo.nudge(joint, neutral_us=neutral_us, direction=direction)
        )

    def _calibration_call(self, action: Callable[[], object]) -> None:
        try:
            action()
        except USER_ERRORS as exc:
            self.calibration.message.content = f"**Not done:** {exc}"
            return
        self.calibration.message.content = "Sent. Save when the robot looks right."

    def _save(self) -> None:
        try:
            path = self.session.servo.save_servo_map()
        except (*USER_ERRORS, OSError) as exc:
            self.calibration.message.content = f"**Not saved:** {exc}"
            return
        self.calibration.message.content = f"Saved the calibration to `{path.name}`."

    # --- periodic refresh (called from the designer's playback tick) --------------------------

    def refresh_status(self) -> None:
        status = self.session.servo.status()
        stream = status.stream
        set_value(self.robot.progress, 100.0 * (stream.progress or 0.0))
        self.robot.progress.animated = stream.state == StreamState.STREAMING
        self.robot.status.content = _stream_markdown(status)
        step_us = status.connection.step_us
        self.calibration.step.content = (
            ""
            if step_us is None
            else f"PCA9685 step: **{step_us:.2f} µs**: every pulse is rounded to it, and one "
            "that rounds outside the joint's calibrated range is refused."
        )
        # A stream that failed on its own (an unplugged device) is an error the user did not
        # cause by a click: it goes to the notice as well, once.
        if stream.error != self._noticed_stream_error:
            self._noticed_stream_error = stream.error
            if stream.error:
                self.refuse(f"**Stream failed:** {stream.error}. Reconnect to go on.")

    def draw_ghost(self, planned_base_position: np.ndarray) -> None:
        """Put the virtual controller's pose beside the planned robot."""
        if not self.robot.show_sim.value:
            return
        pose = self.session.servo.sim_pose()
        self.ghost_base.visible = pose is not None
        if pose is None:
            return
        send_positions([self.ghost_base], planned_base_position + SIM_GHOST_OFFSET_M)
        cfg = np.empty(12)
        cfg[self._cfg_index] = np.asarray(pose.angles_rad).reshape(12)
        self.ghost.update_cfg(cfg)
