"""The designer's "Physics check" panel: run the current gait in MuJoCo and show how it walked.

A run goes to a child process (``app.physics.start_simulation``) so the sliders never wait:
its progress fills a bar, a second Run cancels the one still going, and the finished run's
metrics (with the planned values beside them), a fell verdict and a chart of body roll, pitch
and forward speed appear in the panel. A change of the gait marks that result as stale.

"Show the simulated robot" plays the simulated motion as a second, translucent robot beside the
kinematic one, on the designer's playback clock: simulated t = 0 is keyframe 0 at playback
t = 0, and the simulated run loops over its own duration. It lives under ``/world`` so that in
treadmill mode it stays on the moving ground (and falls behind when it walks slower than planned).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import viser
import viser.uplot as uplot
from pydantic import ValidationError

from app.model.geometry import Robot
from app.physics import PhysicsResult, SimulationJob, SimulationSettings, start_simulation
from app.physics.job import warm_up
from app.physics.playback import Interpolation
from app.planning.gait import GaitPlan
from app.runtime.session import Session, SessionChange
from app.ui.fast_urdf import add_robot_urdf, remove_urdf
from app.ui.frame_poses import send_orientations, send_positions
from app.ui.handles import set_value

if TYPE_CHECKING:  # viser does not re-export the type its add_progress_bar returns
    from viser._gui_handles import GuiProgressBarHandle

STALE_TEXT = "stale: the gait changed since this run"
INTERPOLATION_LABELS: dict[Interpolation, str] = {
    "linear": "linear (SSC-32 moves over T/N)",
    "step": "step",
}
GHOST_ROOT = "/world/physics_robot"
GHOST_OFFSET_M = np.array([0.0, -0.25, 0.0])  # beside the kinematic robot, on its right
GHOST_COLOR = (0.15, 0.45, 0.95, 0.45)  # RGBA, translucent blue
CHART_POINTS = 600
PROGRESS_STEP = 0.02  # send the bar on only when it moved this much (share of the run)


@dataclass(frozen=True)
class PhysicsControls:
    """The panel's GUI handles."""

    cycles: viser.GuiSliderHandle
    interpolation: viser.GuiDropdownHandle
    friction: viser.GuiSliderHandle
    run: viser.GuiButtonHandle
    cancel: viser.GuiButtonHandle
    progress: GuiProgressBarHandle
    status: viser.GuiMarkdownHandle  # one line: idle, running, done, cancelled, refused, failed
    verdict: viser.GuiMarkdownHandle  # fell or stayed up, and the stale mark
    metrics: viser.GuiMarkdownHandle
    chart: viser.GuiUplotHandle
    show_robot: viser.GuiCheckboxHandle

    def settings(self) -> SimulationSettings:
        by_label = {label: key for key, label in INTERPOLATION_LABELS.items()}
        return SimulationSettings(
            cycles=int(self.cycles.value),
            interpolation=by_label[self.interpolation.value],
            friction=float(self.friction.value),
        )


def build_physics_controls(server: viser.ViserServer) -> PhysicsControls:
    defaults = SimulationSettings()
    with server.gui.add_folder("Physics check"):
        cycles = server.gui.add_slider(
            "Cycles to run (gait cycles)",
            min=1,
            max=20,
            step=1,
            initial_value=defaults.cycles,
            hint=f"Simulated after {defaults.settle_s:g} s standing in the first keyframe's pose",
        )
        interpolation = server.gui.add_dropdown(
            "Servo interpolation",
            options=list(INTERPOLATION_LABELS.values()),
            initial_value=INTERPOLATION_LABELS[defaults.interpolation],
            hint="How the controller plays the keyframes: moving over T/N, or jumping at each",
        )
        friction = server.gui.add_slider(
            "Foot friction (coefficient μ)",
            min=0.1,
            max=2.0,
            step=0.05,
            initial_value=defaults.friction,
            hint="Foot-ground Coulomb friction",
        )
        run = server.gui.add_button(
            "Run physics check", icon=viser.Icon.PLAYER_PLAY, hint="MuJoCo, in the background"
        )
        cancel = server.gui.add_button("Cancel physics check", icon=viser.Icon.PLAYER_STOP)
        progress = server.gui.add_progress_bar(0.0, animated=False)
        status = server.gui.add_markdown("Not run yet: press Run to simulate the current gait.")
        show_robot = server.gui.add_checkbox(
            "Show the simulated robot",
            False,
            hint="Plays the simulated run as a translucent robot beside the kinematic one",
        )
        verdict = server.gui.add_markdown("")
        metrics = server.gui.add_markdown("")
        chart = server.gui.add_uplot(
            data=_empty_chart_data(),
            series=(
                uplot.Series(label="t (s)"),
                uplot.Series(label="roll (°)", stroke="#d62728", width=1.5, scale="deg"),
                uplot.Series(label="pitch (°)", stroke="#1f77b4", width=1.5, scale="deg"),
                uplot.Series(
                    label="forward speed (cm/s)", stroke="#2ca02c", width=1.5, scale="speed"
                ),
                uplot.Series(
                    label="planned speed (cm/s)",
                    stroke="#2ca02c",
                    dash=(6, 4),
                    width=1,
                    scale="speed",
                ),
            ),
            title="Simulated body roll, pitch (°) and forward speed (cm/s)",
            scales={"x": uplot.Scale(time=False), "deg": uplot.Scale(), "speed": uplot.Scale()},
            axes=(
                uplot.Axis(label="time since the gait started (s)"),
                uplot.Axis(label="roll, pitch (°)", scale="deg"),
                uplot.Axis(label="speed (cm/s)", scale="speed", side=1, grid={"show": False}),
            ),
            aspect=1.6,
            visible=False,
        )
    return PhysicsControls(
        cycles=cycles,
        interpolation=interpolation,
        friction=friction,
        run=run,
        cancel=cancel,
        progress=progress,
        status=status,
        verdict=verdict,
        metrics=metrics,
        chart=chart,
        show_robot=show_robot,
    )


# --- what the panel says (pure functions of a result) ---------------------------------------


def _empty_chart_data() -> tuple[np.ndarray, ...]:
    return tuple(np.zeros(2) for _ in range(5))


def chart_data(result: PhysicsResult, max_points: int = CHART_POINTS) -> tuple[np.ndarray, ...]:
    """uPlot columns: t (s), roll (°), pitch (°), forward and planned speed (cm/s)."""
    series = result.chart_series(max_points)
    return (
        np.asarray(series["t_s"]),
        np.asarray(series["roll_deg"]),
        np.asarray(series["pitch_deg"]),
        100.0 * np.asarray(series["forward_speed_mps"]),
        100.0 * np.asarray(series["planned_speed_mps"]),
    )


def _deg(rad: float) -> str:
    return f"{math.degrees(rad):.1f}"


def metrics_markdown(result: PhysicsResult) -> str:
    """The metrics table: simulated beside planned, the unit in every row's label."""
    m = result.metrics
    share = "" if m.speed_ratio is None else f" ({100 * m.speed_ratio:.0f} % of plan)"
    joint = m.peak_torque_joint.replace("_", " ")
    rows = [
        (
            "Mean forward speed (cm/s)",
            f"{100 * m.mean_forward_speed_mps:.1f}{share}",
            f"{100 * m.planned_speed_mps:.1f}",
        ),
        (
            "Distance walked (cm)",
            f"{100 * m.distance_m:.1f}",
            f"{100 * m.planned_speed_mps * m.duration_s:.1f}",
        ),
        (
            "Lateral speed (cm/s)",
            f"{100 * m.lateral_speed_mps:.1f}",
            f"{100 * m.planned_lateral_speed_mps:.1f}",
        ),
        ("Lateral drift (cm)", f"{100 * m.lateral_drift_m:.1f}", "0.0"),
        ("Yaw rate (°/s)", _deg(m.yaw_rate_rad_s), _deg(m.planned_yaw_rate_rad_s)),
        ("Yaw change (°)", _deg(m.yaw_change_rad), _deg(m.planned_yaw_rate_rad_s * m.duration_s)),
        ("Roll RMS / max (°)", f"{_deg(m.roll_rms_rad)} / {_deg(m.roll_max_rad)}", "0.0 / 0.0"),
        ("Pitch RMS / max (°)", f"{_deg(m.pitch_rms_rad)} / {_deg(m.pitch_max_rad)}", "0.0 / 0.0"),
        (
            "Body height start / min (mm)",
            f"{1e3 * m.start_body_height_m:.0f} / {1e3 * m.min_body_height_m:.0f}",
            f"{1e3 * m.planned_body_height_m:.0f}",
        ),
        (
            "Foot slip per step mean / max (mm)",
            f"{1e3 * m.foot_slip_mean_m:.1f} / {1e3 * m.foot_slip_max_m:.1f}",
            "0.0 / 0.0",
        ),
        ("Swing time with the foot down (%)", f"{100 * m.swing_touch_share:.1f}", "0.0"),
        (
            "Peak joint torque (N·m)",
            f"{m.peak_torque_max_nm:.2f} ({joint})",
            f"stall {m.stall_torque_nm:.2f}",
        ),
        ("Peak joint torque (% of stall)", f"{100 * m.torque_ratio:.0f}", "≤ 100"),
        ("Servo drive saturated (% of samples)", f"{100 * m.saturated_share:.1f}", "0.0"),
    ]
    lines = ["| Metric | Simulated | Planned |", "| --- | --- | --- |"]
    lines += [f"| {label} | {simulated} | {planned} |" for label, simulated, planned in rows]
    return "\n".join(lines)


def verdict_markdown(result: PhysicsResult, stale: bool) -> str:
    m = result.metrics
    if m.fell:
        text = f"**Verdict: FELL** at {m.fell_at_s:.2f} s ({m.fall_reason})."
    else:
        text = (
            f"**Verdict: stayed up** for {result.settings.cycles} cycles ({m.duration_s:.1f} s, "
            f"{result.settings.interpolation} interpolation)."
        )
    return text + (f"  \n**{STALE_TEXT}**" if stale else "")


def refusal_text(plan: GaitPlan) -> str:
    """The one line a Run on an infeasible gait gets."""
    return f"**Not run:** the current gait is infeasible ({plan.problems[0].message})."


# --- the simulated robot ----------------------------------------------------------------------


class GhostRobot:
    """A translucent URDF robot whose body frame is the simulated body pose."""

    def __init__(self, server: viser.ViserServer, robot: Robot) -> None:
        self.frame = server.scene.add_frame(GHOST_ROOT, show_axes=False, visible=False)
        self.urdf = add_robot_urdf(server, robot, GHOST_ROOT, mesh_color_override=GHOST_COLOR)
        self._cfg_index = self.urdf.cfg_index(list(robot.urdf_joint_names))
        self._cfg = np.empty(len(self._cfg_index))

    def set_pose(self, body_m: np.ndarray, quat_wxyz: np.ndarray, angles_rad: np.ndarray) -> None:
        send_positions([self.frame], body_m + GHOST_OFFSET_M)
        send_orientations([self.frame], quat_wxyz)
        self._cfg[self._cfg_index] = angles_rad.reshape(-1)
        self.urdf.update_cfg(self._cfg)


# --- the panel --------------------------------------------------------------------------------


class PhysicsPanel:
    """The physics check: controls, the background job, the last result and the ghost robot."""

    def __init__(self, server: viser.ViserServer, session: Session) -> None:
        self.server = server
        self.session = session
        self.controls = build_physics_controls(server)
        self._lock = threading.Lock()
        self._job: SimulationJob | None = None
        self._result: PhysicsResult | None = None
        self._ghost: GhostRobot | None = None
        self._ghost_lock = threading.Lock()
        self._generation = 0  # which Run the progress bar follows
        self._sent_progress = 0.0
        self._laps = 0  # times the designer's playback loop has wrapped
        self._last_tick_s = 0.0
        self._shown_sample: tuple[int, int] | None = None  # (result id, sample) on the ghost
        self._result_listeners: list[Callable[[PhysicsResult], None]] = []
        # Runs go to a child process; start its fork server now, not on the first Run.
        threading.Thread(target=warm_up, name="physics-warm-up", daemon=True).start()

        @self.controls.run.on_click
        def _on_run(_: viser.GuiEvent) -> None:  # viser wants None back, not the job
            self.run()

        self.controls.cancel.on_click(lambda _: self.cancel())
        self.controls.show_robot.on_update(lambda _: self._on_show_robot())
        self._unsubscribe = session.subscribe(self._on_session_change)

    @property
    def result(self) -> PhysicsResult | None:
        return self._result

    def add_result_listener(self, listener: Callable[[PhysicsResult], None]) -> None:
        """Call ``listener(result)`` (from the run's thread) after each finished run is shown."""
        self._result_listeners.append(listener)

    @property
    def job(self) -> SimulationJob | None:
        return self._job

    @property
    def stale(self) -> bool:
        result = self._result
        return result is not None and not result.is_for(self.session.plan)

    @property
    def ghost(self) -> GhostRobot | None:
        return self._ghost

    # --- running ----------------------------------------------------------------------------

    def run(self) -> SimulationJob | None:
        """Simulate the session's current plan; cancels a run still going. None if refused."""
        plan = self.session.plan
        if not plan.feasible:
            self.controls.status.content = refusal_text(plan)
            return None
        try:
            settings = self.controls.settings()
        except ValidationError as exc:
            error = exc.errors()[0]
            where = ".".join(str(part) for part in error["loc"]) or "settings"
            self.controls.status.content = f"**Not run:** {where}: {error['msg']}"
            return None
        with self._lock:
            if self._job is not None:
                self._job.cancel()  # its on_done sees it is no longer the current job
            self._generation += 1
            generation = self._generation
            self._sent_progress = 0.0
            set_value(self.controls.progress, 0.0)
            self.controls.progress.animated = True
            self.controls.status.content = (
                f"Running {settings.cycles} cycles ({settings.interpolation}) in MuJoCo…"
            )
            self._job = start_simulation(
                plan,
                settings,
                on_progress=lambda fraction: self._on_progress(generation, fraction),
                on_done=self._on_done,
            )
            return self._job

    def cancel(self) -> None:
        with self._lock:
            if self._job is not None:
                self._job.cancel()  # a finished job ignores it

    def _on_progress(self, generation: int, fraction: float) -> None:
        # Worker thread. Only the newest job moves the bar.
        if generation != self._generation:
            return
        if fraction - self._sent_progress >= PROGRESS_STEP or fraction >= 1.0:
            self._sent_progress = fraction
            set_value(self.controls.progress, round(100.0 * fraction, 1))

    def _on_done(self, job: SimulationJob) -> None:
        # Worker thread.
        with self._lock:
            if job is not self._job:
                return  # superseded by a later Run
            self.controls.progress.animated = False
            if job.cancelled:
                self.controls.status.content = "Cancelled."
                return
            if job.error is not None:
                set_value(self.controls.progress, 0.0)
                self.controls.status.content = f"**Physics check failed:** {job.error}"
                return
            result = job.result
            assert result is not None
            self._result = result
            set_value(self.controls.progress, 100.0)
            with self.server.atomic():
                self.controls.status.content = (
                    f"Done: {result.settings.cycles} cycles simulated in "
                    f"{result.wall_time_s:.2f} s ({result.real_time_factor:.0f}× real time)."
                )
                self.controls.verdict.content = verdict_markdown(result, self.stale)
                self.controls.metrics.content = metrics_markdown(result)
                self.controls.chart.data = chart_data(result)
                self.controls.chart.visible = True
        self._show_ghost_if_wanted()
        for listener in list(self._result_listeners):
            listener(result)

    def _on_session_change(self, change: SessionChange) -> None:
        result = self._result
        if result is not None:
            self.controls.verdict.content = verdict_markdown(result, not result.is_for(change.plan))

    # --- the simulated robot ------------------------------------------------------------------

    def _on_show_robot(self) -> None:
        if self.controls.show_robot.value and self._ghost is None:
            with self._ghost_lock:
                if self._ghost is None:
                    self._ghost = GhostRobot(self.server, self.session.robot)
        self._show_ghost_if_wanted()

    def set_robot(self, robot: Robot) -> None:
        """A new robot: the simulated robot is drawn with its URDF (the last result, of the old
        robot, is marked stale by the session change)."""
        with self._ghost_lock:
            ghost, self._ghost = self._ghost, None
            if ghost is not None:
                remove_urdf(ghost.urdf)
                ghost.frame.remove()
            if self.controls.show_robot.value:
                self._ghost = GhostRobot(self.server, robot)
        self._shown_sample = None
        self._show_ghost_if_wanted()

    def _show_ghost_if_wanted(self) -> None:
        ghost = self._ghost
        if ghost is not None:
            ghost.frame.visible = bool(self.controls.show_robot.value and self._result is not None)

    def on_tick(self, t_s: float, loop_s: float) -> None:
        """Move the simulated robot to playback time ``t_s`` (the designer's clock, which wraps
        every ``loop_s``). Cheap: a pose look-up and one scene update, only while it is shown."""
        if t_s < self._last_tick_s - 0.5 * loop_s:
            self._laps += 1  # the designer's preview loop started over
        self._last_tick_s = t_s
        ghost, result = self._ghost, self._result
        if ghost is None or result is None or not self.controls.show_robot.value:
            return
        duration = float(result.times_s[-1])
        t_run = (self._laps * loop_s + t_s) % duration if duration > 0 else 0.0
        shown = (id(result), round(t_run / result.settings.sample_interval_s))
        if shown == self._shown_sample:
            return  # paused, or two ticks inside one sample: nothing moved
        self._shown_sample = shown
        ghost.set_pose(*result.pose_at(t_run))

    def stop(self) -> None:
        self._unsubscribe()
        job = self._job
        if job is not None:
            job.cancel()
            if not job.wait(2.0):
                job.kill()
