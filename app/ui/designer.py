"""The gait designer: a viser server whose sliders drive the shared ``Session``.

Each ``on_update`` callback only changes the session; the session's listener redraws once,
inside ``server.atomic()``. GUI handles live on the server, so every browser tab shares them:
a tab opened later shows the current values, and a change in one shows in all.

Every request to the designer's port passes ``DesignerAccess`` first (``app.ui.access``): a page
of another site cannot open its websocket, and off loopback a browser gets the controls only
after the token (``app.ui.token_gate``), while its STOP stays open to everyone.

A playback thread moves the robot at ``PLAYBACK_HZ`` on absolute monotonic deadlines, solving
the IK afresh at each instant from the newest feasible plan's parameters; while the robot is
driven live (the Drive panel, the API's /drive page), it draws the drive's newest keyframe
instead, with the commanded and planned body paths.
"""

from __future__ import annotations

import errno
import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np
import viser
from pydantic import ValidationError

from app.access.settings import ApiSettings
from app.core.realtime import HOW_TO_GRANT, REALTIME_PRIORITY, ask_for_realtime
from app.model.geometry import LEGS, Robot
from app.planning.gait import GaitParams, GaitPlan, pose_at
from app.planning.presets import PresetError, list_presets, load_preset, save_preset
from app.runtime.session import Session, SessionChange, start_gait
from app.ui.access import DesignerAccess
from app.ui.code_changes import CodeChanges
from app.ui.controls import (
    GAIT_FIELDS,
    KNEE_CHOICES,
    PAPER,
    RESET_LABEL,
    GaitField,
    build_gait_controls,
    build_playback_controls,
    build_preset_controls,
    gait_fields,
    knee_label,
    reset_hint,
)
from app.ui.handles import set_value
from app.ui.plots import CycleCurves, build_charts, sample_cycle
from app.ui.request_hook import start_guarded_viser
from app.ui.scene import RobotScene, ScenePose, loop_cycles
from app.ui.tabs import build_tabs
from app.ui.value_resend import check_value_resend, resend_value
from app.ui.viser_thread import start_server_and_find_threads

PLAYBACK_HZ = 60.0
CHART_EVERY_TICKS = 6  # the time marker and scrubber move at 10 Hz
MIN_SLEEP_S = 0.0005
MAX_LISTED_PROBLEMS = 6


def _status_markdown(plan: GaitPlan) -> str:
    if plan.feasible:
        return "**Feasible**: this gait can be sent to the servos."
    legs = [leg for leg in LEGS if leg in plan.infeasible_legs]
    if len(legs) == 1:
        red = f"Leg {legs[0]} is drawn in red; the"
    elif legs:
        red = f"Legs {', '.join(legs)} are drawn in red; the"
    else:
        red = "The"
    lines = [
        f"**INFEASIBLE: {len(plan.problems)} problem(s).** {red} last feasible gait keeps playing.",
        "",
    ]
    lines += [f"- {p.message}" for p in plan.problems[:MAX_LISTED_PROBLEMS]]
    if len(plan.problems) > MAX_LISTED_PROBLEMS:
        lines.append(f"- … and {len(plan.problems) - MAX_LISTED_PROBLEMS} more")
    return "\n".join(lines)


def _readouts_markdown(plan: GaitPlan) -> str:
    top = plan.robot.max_joint_speed_rad_s
    peak = plan.peak_joint_speed_rad_s
    return (
        f"Body speed: **{plan.body_speed_mps * 100:.1f} cm/s**  \n"
        f"Keyframe interval: **{plan.keyframe_interval_s * 1e3:.1f} ms**  \n"
        f"Peak joint speed: **{peak:.2f} rad/s** ({np.degrees(peak):.0f} °/s) of the servo's "
        f"{top:.2f} rad/s ({100 * peak / top:.0f} %)"
    )


class Designer:
    """The running designer: server, controls, scene, charts and the playback clock."""

    def __init__(
        self,
        session: Session,
        host: str = "127.0.0.1",
        port: int = 8080,
        settings: ApiSettings | None = None,
        realtime: bool = True,
        on_listening: Callable[[int], None] | None = None,
        checkpoint: Callable[[], None] = lambda: None,
        playing: bool = True,
        environment_map: bool = True,
    ) -> None:
        """``on_listening(port)`` is called once the page is served on ``port``, before the
        robot's meshes load (trimesh, the slow part of a start): a browser that opens it then
        gets the controls at once and the scene as it is built, as viser sends every tab each
        change. ``checkpoint()`` is called between the parts built after it: an exception it
        raises (a SIGTERM, ``app.cli.common.raise_if_interrupted``) stops the server and is
        raised on. ``playing=False`` opens with the preview paused (a scrub, or Play, moves
        it): without a GPU each drawn frame of the moving robot costs the browser a core.
        ``environment_map=False`` leaves out viser's HDRI environment light, which software
        WebGL takes seconds to prefilter on every page load (the browser tests that do not
        look at the picture); metal parts then look black."""
        self.session = session
        # Off loopback a token is always made, so the designer is never an open door.
        self.settings = settings or ApiSettings.for_host(host, designer_port=port)
        self.access = DesignerAccess(
            host, self.settings.token, self._emergency_stop, self.settings.wrong_tokens
        )
        # viser's event loop thread, which serialises and writes every message.
        self.server, self.websocket_threads = start_server_and_find_threads(
            lambda: start_guarded_viser(
                self.access,
                lambda: viser.ViserServer(host=host, port=port, label="Trotter", verbose=False),
            )
        )
        if port and self.server.get_port() != port:  # viser moved on from a busy port
            taken = self.server.get_port()
            self.server.stop()
            raise OSError(errno.EADDRINUSE, f"port {port} is in use (viser offered {taken})")
        self.server.gui.configure_theme(control_width="large", dark_mode=False)
        self.server.initial_camera.position = (0.3, -0.85, 0.45)
        self.server.initial_camera.look_at = (0.3, 0.0, 0.05)
        if not environment_map:
            self.server.scene.configure_environment_map(None)
        if on_listening is not None:
            try:
                on_listening(self.server.get_port())
            except BaseException:
                self.server.stop()
                raise
        self._lock = threading.RLock()
        self._applying = CodeChanges()
        self._stop = threading.Event()
        self.playing = playing
        self.speed = 1.0
        self._t_s = 0.0  # playback time within the preview loop
        self.slider_latency_s: deque[float] = deque(maxlen=100_000)
        self._pose_sent_at = 0.0
        self.tick_times_s: deque[float] = deque(maxlen=100_000)

        plan = session.plan
        active = session.active_plan
        self.tabs = build_tabs(self.server)  # STOP and the gait's status stay in the control panel
        self.gait = build_gait_controls(
            self.server,
            plan.params,
            gait_fields(session.robot),
            start_gait(session.robot),
            self.tabs.design,
        )
        with self.tabs.design:
            self.playback = build_playback_controls(self.server, active.params.period_s)
            self.set_playing(playing)
            self.presets = build_preset_controls(self.server, list_presets(self._robot_key()))
            self.charts = build_charts(self.server, sample_cycle(active.params, session.robot))
        # The page is served from here on; what draws or builds a robot imports trimesh and
        # yourdfpy (seconds on a small machine), so it is imported now, not with this module.
        try:
            checkpoint()
            from app.ui.panels.drive import DrivePanel
            from app.ui.panels.servo_link import ServoLinkPanel

            checkpoint()
            from app.ui.panels.physics import PhysicsPanel  # trimesh, the longest import

            checkpoint()
            from app.ui.panels.robot_model import RobotModelPanel
            from app.ui.panels.tune import TunePanel
        except BaseException:
            self.server.stop()
            raise
        try:  # these read the URDF's links and meshes: a RobotModelError if they are unreadable
            checkpoint()
            self.scene = RobotScene(self.server, session.robot)
            checkpoint()
            self.servo_link_panel = ServoLinkPanel(
                self.server, session, self.settings, self.tabs.robot
            )
            with self.tabs.drive:
                self.drive = DrivePanel(
                    self.server, session, self.settings, on_view_change=self._on_drive_view_change
                )
            checkpoint()
            with self.tabs.physics:
                self.physics = PhysicsPanel(self.server, session)
                self.tune = TunePanel(
                    self.server, session, self.physics, self._robot_key, self._on_tuned_preset
                )
            with self.tabs.robot:
                self.robot_model = RobotModelPanel(self.server, session)
            checkpoint()
        except BaseException:
            self.server.stop()
            raise
        self._curves: CycleCurves = sample_cycle(active.params, session.robot)
        self._shown_params: GaitParams = active.params
        self._connect_callbacks()
        self._apply(SessionChange(plan.params, plan, active, "start"))
        self._unsubscribe = session.subscribe(self._on_session_change)
        self._thread = threading.Thread(target=self._playback_loop, name="playback", daemon=True)
        self._thread.start()
        # Which timing threads run under SCHED_FIFO: the playback clock, and viser's event loop
        # that puts each pose on the wire. The callback threads viser starts from its event
        # loop, which run every slider update (re-plan, IK, the new pose), inherit it.
        self.realtime_threads: dict[str, bool] = {}
        if realtime:
            self.realtime_threads["playback"] = ask_for_realtime(self._thread.native_id)
            threads = self.websocket_threads
            granted = [ask_for_realtime(thread.native_id, inherited=True) for thread in threads]
            self.realtime_threads["websocket"] = bool(granted) and all(granted)

    @property
    def realtime(self) -> bool:
        """True when every timing thread got real-time scheduling."""
        return bool(self.realtime_threads) and all(self.realtime_threads.values())

    def realtime_summary(self) -> str:
        if self.realtime:
            return f"playback and websocket threads run real-time (SCHED_FIFO {REALTIME_PRIORITY})"
        if not self.realtime_threads:
            return "normal priority (--no-realtime)"
        return f"normal priority: {HOW_TO_GRANT}"

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    # --- callbacks: each only changes the model -----------------------------------------

    def _connect_callbacks(self) -> None:
        for spec in GAIT_FIELDS:
            handle = self.gait.sliders[spec.field]
            check_value_resend(handle)

            def on_slider(
                event: viser.GuiEvent,
                spec: GaitField = spec,
                handle: viser.GuiSliderHandle = handle,
            ) -> None:
                if not self._applying.from_user():
                    return
                arrived = handle.update_timestamp
                value = spec.to_si(handle.value)
                if spec.field == "keyframes":
                    value = round(value)
                version = self.session.version
                try:
                    self.session.update(source="ui", **{spec.field: value})
                except ValidationError as exc:
                    self.gait.status.content = f"**Not applied:** {exc.errors()[0]['msg']}"
                    return
                if self.session.version != version:  # re-planned: the new pose went out at
                    self.slider_latency_s.append(self._pose_sent_at - arrived)
                # A change set from another thread while viser took this move may have been
                # overwritten on the other pages by this page's value: send the held one again.
                resend_value(handle)

            handle.on_update(on_slider)

        @self.gait.gait.on_update
        def _on_gait(_: viser.GuiEvent) -> None:
            if not self._applying.from_user() or self.gait.gait.value == self.session.params.gait:
                return
            try:  # the gait brings its own offsets and default duty (GaitParams.updated)
                self.session.update(source="ui", gait=self.gait.gait.value)
            except ValidationError as exc:
                self.gait.status.content = f"**Not applied:** {exc.errors()[0]['msg']}"

        @self.gait.knees.on_update
        def _on_knees(_: viser.GuiEvent) -> None:
            signs = KNEE_CHOICES.get(self.gait.knees.value)
            if self._applying.from_user() and signs is not None:
                self.session.update(source="ui", knee_sign=signs)

        @self.gait.reset.on_click
        def _on_reset(_: viser.GuiEvent) -> None:  # viser wants None back, not the plan
            self.session.reset()

        self.playback.play.on_click(lambda _: self.set_playing(not self.playing))
        self.playback.speed.on_update(lambda _: setattr(self, "speed", self.playback.speed.value))
        self.playback.time.on_update(self._on_scrub)
        self.playback.treadmill.on_update(lambda _: self._draw_pose())
        self.presets.save.on_click(self._on_save_preset)
        self.presets.load.on_click(self._on_load_preset)

    def _emergency_stop(self) -> None:
        """The STOP of a browser without the token (the lock page's button)."""
        panel = getattr(self, "servo_link_panel", None)  # None while the designer is being built
        if panel is None:
            self.session.stop()
        else:
            panel.stop()

    def set_playing(self, playing: bool) -> None:
        self.playing = playing
        self.playback.play.label = "Pause" if playing else "Play"
        self.playback.play.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY

    def _on_scrub(self, _event: viser.GuiEvent) -> None:
        if not self._applying.from_user():
            return
        with self._lock:
            period = self._shown_params.period_s
            cycle = np.floor(self._t_s / period)
            self._t_s = cycle * period + float(self.playback.time.value)
        self._draw_pose()

    def _robot_key(self) -> str:
        """The current robot's library name: presets are kept per robot."""
        return self.session.robot_dir.name

    def _on_save_preset(self, _event: viser.GuiEvent) -> None:
        name = self.presets.name.value
        try:
            path = save_preset(name, self.session.params, self._robot_key())
        except (PresetError, OSError) as exc:
            self.presets.message.content = f"**Not saved:** {exc}"
            return
        names = list_presets(self._robot_key())
        self.presets.saved.options = names
        set_value(self.presets.saved, path.stem)
        self.presets.message.content = f"Saved preset **{path.stem}**."

    def _on_tuned_preset(self, name: str) -> None:
        """The Tune panel saved a preset: list it, chosen, in the Presets folder."""
        self.presets.saved.options = list_presets(self._robot_key())
        set_value(self.presets.saved, name)

    def _on_load_preset(self, _event: viser.GuiEvent) -> None:
        name = self.presets.saved.value
        try:
            params = load_preset(name, self._robot_key())
        except PresetError as exc:
            self.presets.message.content = f"**Not loaded:** {exc}"
            return
        self.session.set_params(params, source="preset")
        self.presets.message.content = f"Loaded preset **{name}**."

    # --- redraw ---------------------------------------------------------------------------

    def _on_session_change(self, change: SessionChange) -> None:
        self._apply(change)

    def _apply(self, change: SessionChange) -> None:
        """Bring every control, readout, chart and the scene to the session's new state.

        The robot's new pose goes out first, in its own message batch; the foot paths, charts
        and readouts follow in a second one.
        """
        active = change.active_plan.params
        robot = change.active_plan.robot
        with self._lock, self._applying.setting():
            with self.server.atomic():
                new_robot = robot is not self.scene.robot
                if new_robot:
                    self._show_robot(robot)
                if active != self._shown_params or change.source == "start" or new_robot:
                    # Keep the phase of the gait when the period or walk length changes.
                    old = self._shown_params
                    old_loop = loop_cycles(old) * old.period_s
                    phase = (self._t_s % old_loop) / old_loop
                    self._t_s = phase * loop_cycles(active) * active.period_s
                    self._shown_params = active
                    self._curves = sample_cycle(active, robot)
                    self.playback.time.max = active.period_s
                self._draw_pose_locked()
            self.server.flush()
            self._pose_sent_at = time.time()
            with self.server.atomic():
                for spec in GAIT_FIELDS:
                    slider = self.gait.sliders[spec.field]
                    shown = spec.to_display(getattr(change.params, spec.field))
                    # A value set through the API may lie beyond a slider's range: widen the
                    # range so the slider shows the real value instead of a clamped one.
                    if shown > slider.max:
                        slider.max = shown
                    if shown < slider.min:
                        slider.min = shown
                    set_value(slider, shown)
                set_value(self.gait.gait, change.params.gait)
                knees = knee_label(change.params.knee_sign)
                if knees not in self.gait.knees.options:
                    self.gait.knees.options = [*KNEE_CHOICES, knees]
                set_value(self.gait.knees, knees)
                self.gait.status.content = _status_markdown(change.plan)
                self.gait.readouts.content = _readouts_markdown(change.active_plan)
                self.scene.show_plan(active, change.plan.infeasible_legs)
                if self.drive.showing_drive:  # the drive's paths, not the plan's, are drawn
                    self.scene.show_foot_paths(False)
                    self.scene.show_body_paths(*self.drive.body_paths())
                self.charts.update(self._curves, self._t_s % active.period_s)
        self.server.flush()

    def _show_robot(self, robot: Robot) -> None:
        """Another robot: every drawing of it, its presets and the Robot model panel follow."""
        self.scene.set_robot(robot)
        self.servo_link_panel.set_robot(robot)
        self.physics.set_robot(robot)
        self.tune.set_robot(robot)
        self.robot_model.show_robot(robot)
        self.presets.saved.options = list_presets(self._robot_key()) or ["(none)"]
        self._scale_gait_controls(robot)

    def _scale_gait_controls(self, robot: Robot) -> None:
        """The sliders' ranges and the Reset button follow the robot (viser cannot move a
        slider's marks once it is built: they stay at the first robot's default)."""
        default = start_gait(robot)
        paper = default == PAPER
        for spec in gait_fields(robot):
            slider = self.gait.sliders[spec.field]
            slider.min, slider.max = spec.minimum, spec.maximum
        self.gait.reset.label = RESET_LABEL[paper]
        self.gait.reset.hint = reset_hint(default)

    def _draw_pose(self) -> None:
        with self._lock, self.server.atomic():
            self._draw_pose_locked()

    def _on_drive_view_change(self) -> None:
        """The scene switches between the drive and the gait preview (the Drive panel)."""
        drive = getattr(self, "drive", None)
        if drive is None:  # a frame while the designer is being built: drawn from the next tick
            return
        with self._lock, self.server.atomic():
            if drive.showing_drive:
                self.scene.show_foot_paths(False)
                self.scene.show_body_paths(*drive.body_paths())
            else:
                self.scene.show_plan(self._shown_params, self.session.plan.infeasible_legs)
                self.scene.follow_with_grid(np.zeros(3))
            self._draw_pose_locked()
        self.server.flush()

    def _draw_pose_locked(self) -> None:
        drive = getattr(self, "drive", None)
        driven = None if drive is None else drive.scene_pose()
        if driven is not None:
            self.scene.set_pose(driven, treadmill=self.playback.treadmill.value)
            self.scene.follow_with_grid(driven.body_world_m)
            return
        params = self._shown_params
        pose = pose_at(params, self.scene.robot, self._t_s)
        self.scene.set_pose(
            ScenePose(
                body_world_m=pose.body_world_m[0],
                joint_angles_rad=pose.joint_angles_rad[0],
                feet_world_m=pose.feet_world_m[0],
                contact=pose.contact[0],
                body_yaw_rad=float(pose.body_yaw_rad[0]),
            ),
            treadmill=self.playback.treadmill.value,
        )

    # --- playback -------------------------------------------------------------------------

    def _playback_loop(self) -> None:
        interval = 1.0 / PLAYBACK_HZ
        deadline = time.monotonic()
        last = deadline
        ticks = 0
        while not self._stop.is_set():
            deadline += interval
            now = time.monotonic()
            if deadline - now < -interval:  # fell behind by more than a frame: drop it
                deadline = now + interval
            # Always some sleep: a real-time thread that overran must still yield its core.
            if self._stop.wait(max(MIN_SLEEP_S, deadline - now)):
                break
            now = time.monotonic()
            ticks += 1
            with self._lock:
                if self.playing:
                    params = self._shown_params
                    self._t_s = (self._t_s + (now - last) * self.speed) % (
                        loop_cycles(params) * params.period_s
                    )
                last = now
                with self.server.atomic():
                    self._draw_pose_locked()
            self.tick_times_s.append(time.monotonic())  # the pose is viser's to send from here
            self.server.flush()
            # The rest of the tick can wait a millisecond: the robot's pose went out first.
            with self._lock, self.server.atomic():
                self.servo_link_panel.draw_ghost(np.asarray(self.scene.base.position))
                params = self._shown_params
                self.physics.on_tick(self._t_s, loop_cycles(params) * params.period_s)
                if ticks % CHART_EVERY_TICKS == 0:
                    self.servo_link_panel.refresh_status()
                    self.drive.refresh()
                    if self.drive.showing_drive:
                        self.scene.show_body_paths(*self.drive.body_paths())
                    if self.playing:
                        t_cycle = self._t_s % params.period_s
                        with self._applying.setting():
                            set_value(self.playback.time, round(t_cycle, 3))
                        self.charts.update(self._curves, t_cycle)
            self.server.flush()

    def stop(self) -> None:
        self.session.stop()
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._unsubscribe()
        self.drive.stop_listening()
        self.tune.stop()
        self.physics.stop()
        self.robot_model.stop()
        self.server.stop()
