"""The designer's "Tune" panel: the physics tuner (``app.tuning``) on the session's gait.

It sets the targets (speed, yaw rate and lateral speed; the yaw rate and lateral speed follow
the gait's own command until edited), which parameters are free and within what bounds (in the
units of the gait sliders; for the knees, which choices to try), the budget (trials and
minutes) and the workers, then starts the session's one tuning (``Session.tuning``, the same
``TuningManager`` the API's ``/api/tune`` routes use, so a tuning started there shows here
too). Start and Stop, a progress bar with the best score so far, the best gait's figures beside
the current gait's, a uPlot chart of every trial's score and the best so far, and the speed
against roll trade-off of the finished trials (the tuner optimises one scalar score: see
``app.ui.panels.tune_view``). "Apply" moves the sliders to the best gait and runs it in the physics
check panel with the simulated robot shown; "Save as preset" keeps it with its figures.

A thread reads the tuning's status twice a second (the study's trials only when one more has
finished); the evaluations themselves run in worker processes, never in the designer. Like
every control of the designer it is behind the designer's token gate off loopback.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import viser
import viser.uplot as uplot

from app.core.errors import UserError
from app.runtime.session import Session, SessionChange
from app.tuning.space import TuningError
from app.ui.handles import set_value
from app.ui.panels.tune_setup import (
    DEFAULT_CYCLES,
    DEFAULT_TRIALS,
    DEFAULT_WORLDS,
    LATERAL_SPEED_LIMIT_CM_S,
    MAX_TARGET_SPEED_CM_S,
    YAW_RATE_LIMIT_DEG_S,
    TuneParam,
    TuneSetup,
    apply_best,
    available_cores,
    command_display,
    save_best_preset,
    setup_from_display,
    speed_display,
    start_tuning,
    tune_params,
)
from app.ui.panels.tune_view import (
    best_figures,
    current_figures,
    figures_markdown,
    history_chart_data,
    progress_percent,
    progress_text,
    tradeoff_chart_data,
    values_markdown,
    worlds_text,
)

if TYPE_CHECKING:  # viser does not re-export the type its add_progress_bar returns
    from viser._gui_handles import GuiProgressBarHandle

    from app.model.geometry import Robot
    from app.physics.result import PhysicsResult
    from app.planning.gait import GaitParams
    from app.tuning.study import TrialRecord
    from app.tuning.tuner import TuningRun, TuningStatus
    from app.ui.panels.physics import PhysicsPanel

POLL_S = 0.5
IDLE_TEXT = "No tuning yet: choose the target, the free parameters and a budget, then Start."
MAX_WORKERS = 64


@dataclass(frozen=True)
class TuneControls:
    """The panel's GUI handles."""

    target_speed: viser.GuiNumberHandle
    target_yaw_rate: viser.GuiNumberHandle  # °/s
    target_lateral_speed: viser.GuiNumberHandle  # cm/s
    free: dict[str, viser.GuiCheckboxHandle]  # by GaitParams field
    choices: dict[str, dict[str, viser.GuiCheckboxHandle]]  # by field, then choice
    bounds: dict[str, viser.GuiMultiSliderHandle]  # by GaitParams field, display units
    trials: viser.GuiNumberHandle
    minutes: viser.GuiNumberHandle
    workers: viser.GuiNumberHandle
    worlds: viser.GuiNumberHandle
    cycles: viser.GuiNumberHandle
    seed: viser.GuiNumberHandle
    start: viser.GuiButtonHandle
    stop: viser.GuiButtonHandle
    progress: GuiProgressBarHandle
    status: viser.GuiMarkdownHandle
    message: viser.GuiMarkdownHandle  # a refusal or what a click did, until the next click
    figures: viser.GuiMarkdownHandle
    values: viser.GuiMarkdownHandle
    apply: viser.GuiButtonHandle
    preset_name: viser.GuiTextHandle
    save: viser.GuiButtonHandle
    history: viser.GuiUplotHandle
    tradeoff: viser.GuiUplotHandle


def _points(color: str, size: float = 6.0) -> uplot.Series_Points:
    return uplot.Series_Points(show=True, size=size, stroke=color, fill=color)


def _add_target(
    server: viser.ViserServer, label: str, shown: float, low: float, high: float, hint: str
) -> viser.GuiNumberHandle:
    """A target's input, its first value inside its range (viser refuses one outside): a gait
    that walks backward, or sideways faster than the tuner's limit, starts at the nearest."""
    first = min(max(shown, low), high)
    return server.gui.add_number(label, first, min=low, max=high, step=0.1, hint=hint)


def build_tune_controls(
    server: viser.ViserServer, params: tuple[TuneParam, ...], gait: GaitParams
) -> TuneControls:
    """The panel's controls; the targets start at ``gait``'s speed and command."""
    yaw_deg_s, lateral_cm_s = command_display(gait)
    with server.gui.add_folder("Tune", expand_by_default=False):
        target_speed = _add_target(
            server,
            "Target speed (cm/s)",
            speed_display(gait),
            0.1,
            MAX_TARGET_SPEED_CM_S,
            "The body speed to tune for; the stride is target speed × period",
        )
        target_yaw_rate = _add_target(
            server,
            "Target yaw rate (°/s)",
            yaw_deg_s,
            -YAW_RATE_LIMIT_DEG_S,
            YAW_RATE_LIMIT_DEG_S,
            "The turn rate to tune for, > 0 to the left; default: the gait's own",
        )
        target_lateral_speed = _add_target(
            server,
            "Target lateral speed (cm/s)",
            lateral_cm_s,
            -LATERAL_SPEED_LIMIT_CM_S,
            LATERAL_SPEED_LIMIT_CM_S,
            "The sideways speed to tune for, > 0 to the left; the lateral stride is it × "
            "period; default: the gait's own",
        )
        free: dict[str, viser.GuiCheckboxHandle] = {}
        choices: dict[str, dict[str, viser.GuiCheckboxHandle]] = {}
        bounds: dict[str, viser.GuiMultiSliderHandle] = {}
        with server.gui.add_folder("Free parameters and bounds"):
            for p in params:
                free[p.field] = server.gui.add_checkbox(
                    p.free_label,
                    p.free_by_default,
                    hint="Try the choices ticked below"
                    if p.is_choice
                    else "Tune it within the bounds below",
                )
                if p.is_choice:
                    choices[p.field] = {
                        choice: server.gui.add_checkbox(
                            p.choice_label(choice),
                            True,
                            visible=p.free_by_default,
                            hint="The tuner may try it; the current gait's must be ticked",
                        )
                        for choice in p.choices
                    }
                    continue
                bounds[p.field] = server.gui.add_multi_slider(
                    p.bounds_label,
                    min=p.minimum,
                    max=p.maximum,
                    step=p.step,
                    initial_value=(p.default_low, p.default_high),
                    min_range=p.step,
                    visible=p.free_by_default,
                    hint="The search range; the start gait's value must lie inside it",
                )
        trials = server.gui.add_number(
            "Budget: trials (0: no limit)", DEFAULT_TRIALS, min=0, max=100_000, step=1
        )
        minutes = server.gui.add_number(
            "Budget: minutes (0: no limit)",
            0.0,
            min=0.0,
            max=7 * 24 * 60.0,
            step=0.5,
            hint="No trial starts after this",
        )
        workers = server.gui.add_number(
            "Workers (parallel evaluations)",
            min(available_cores(), MAX_WORKERS),
            min=1,
            max=MAX_WORKERS,
            step=1,
            hint="Processes forked from the physics check's; default: the cores",
        )
        with server.gui.add_folder("Worlds and seed", expand_by_default=False):
            worlds = server.gui.add_number(
                "Perturbed worlds per trial",
                DEFAULT_WORLDS,
                min=1,
                max=64,
                step=1,
                hint="World 0 as modelled; the others: friction, masses, payload, CoM, servo "
                "torque and speed, latency drawn from their ranges",
            )
            cycles = server.gui.add_number(
                "Cycles per world (gait cycles)", DEFAULT_CYCLES, min=1, max=50, step=1
            )
            seed = server.gui.add_number("Seed", 0, min=0, max=2**31 - 1, step=1)
        start = server.gui.add_button(
            "Start tuning",
            icon=viser.Icon.PLAYER_PLAY,
            color="green",
            hint="From the current gait: its values of the fixed parameters, and the first trial",
        )
        stop = server.gui.add_button("Stop tuning", icon=viser.Icon.PLAYER_STOP, disabled=True)
        progress = server.gui.add_progress_bar(0.0, animated=False)
        status = server.gui.add_markdown(IDLE_TEXT)
        message = server.gui.add_markdown("")
        figures = server.gui.add_markdown("")
        values = server.gui.add_markdown("")
        apply = server.gui.add_button(
            "Apply the best gait",
            icon=viser.Icon.CHECK,
            disabled=True,
            hint="The sliders take the tuned values; the physics check runs it",
        )
        preset_name = server.gui.add_text("Tuned preset name", "tuned trot")
        save = server.gui.add_button(
            "Save the best as a preset",
            icon=viser.Icon.DEVICE_FLOPPY,
            disabled=True,
            hint="Kept with its figures; an existing preset is never replaced",
        )
        empty = (np.zeros(0), np.zeros(0), np.zeros(0))
        history = server.gui.add_uplot(
            data=empty,
            series=(
                uplot.Series(label="trial"),
                uplot.Series(label="score", stroke="rgba(0,0,0,0)", points=_points("#1f77b4", 5.0)),
                uplot.Series(label="best so far", stroke="#d62728", width=2),
            ),
            title="Optimisation history: score of each complete trial (lower is better)",
            scales={"x": uplot.Scale(time=False), "y": uplot.Scale()},
            axes=(uplot.Axis(label="trial"), uplot.Axis(label="score")),
            aspect=1.6,
            visible=False,
        )
        tradeoff = server.gui.add_uplot(
            data=empty,
            series=(
                uplot.Series(label="speed (cm/s)"),
                uplot.Series(
                    label="trial roll RMS (°)",
                    stroke="rgba(0,0,0,0)",
                    points=_points("#7f7f7f", 5.0),
                ),
                uplot.Series(
                    label="front: least roll at this speed or faster (°)",
                    stroke="#2ca02c",
                    width=2,
                    points=uplot.Series_Points(show=False),
                ),
            ),
            title="Trade-off of finished trials (worst world): speed (cm/s) against roll RMS (°)",
            scales={"x": uplot.Scale(time=False), "y": uplot.Scale()},
            axes=(uplot.Axis(label="speed (cm/s)"), uplot.Axis(label="roll RMS (°)")),
            aspect=1.6,
            visible=False,
        )
    return TuneControls(
        target_speed=target_speed,
        target_yaw_rate=target_yaw_rate,
        target_lateral_speed=target_lateral_speed,
        free=free,
        choices=choices,
        bounds=bounds,
        trials=trials,
        minutes=minutes,
        workers=workers,
        worlds=worlds,
        cycles=cycles,
        seed=seed,
        start=start,
        stop=stop,
        progress=progress,
        status=status,
        message=message,
        figures=figures,
        values=values,
        apply=apply,
        preset_name=preset_name,
        save=save,
        history=history,
        tradeoff=tradeoff,
    )


def _set(handle: object, attribute: str, value: object) -> None:
    """Assign only a change: viser sends every assignment to every tab."""
    if getattr(handle, attribute) != value:
        setattr(handle, attribute, value)


def _one_line(exc: Exception) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


class TunePanel:
    """The Tune panel: controls, the session's tuning and what it found (module docstring).

    ``robot_key()`` names the robot whose presets a save goes to; ``on_preset_saved(name)`` is
    told after a save (the designer refreshes its preset list).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        session: Session,
        physics: PhysicsPanel,
        robot_key: Callable[[], str],
        on_preset_saved: Callable[[str], None] | None = None,
    ) -> None:
        self.server = server
        self.session = session
        self.physics = physics
        self._robot_key = robot_key
        self._on_preset_saved = on_preset_saved
        self.params = tune_params(session.robot)
        self._by_field = {p.field: p for p in self.params}
        self.controls = build_tune_controls(server, self.params, session.params)
        self._command_shown = command_display(session.params)  # the targets' defaults
        self._lock = threading.RLock()
        self._run: TuningRun | None = None  # the run shown
        self._status: TuningStatus | None = None
        self._records: list[TrialRecord] = []
        self._by_params: dict[GaitParams, TrialRecord] = {}
        self._seen_trials = -1
        self._final_shown = True  # nothing to show yet
        self._stop = threading.Event()
        self._connect_callbacks()
        self._unsubscribe = session.subscribe(self._on_session_change)
        physics.add_result_listener(self._on_physics_result)
        self._thread = threading.Thread(target=self._poll, name="tune-panel", daemon=True)
        self._thread.start()

    # --- callbacks ------------------------------------------------------------------------------

    def _connect_callbacks(self) -> None:
        for name, box in self.controls.free.items():

            def on_free(_: viser.GuiEvent, name: str = name, box: Any = box) -> None:
                if name in self.controls.bounds:
                    self.controls.bounds[name].visible = bool(box.value)
                for choice in self.controls.choices.get(name, {}).values():
                    choice.visible = bool(box.value)

            box.on_update(on_free)

        @self.controls.start.on_click
        def _on_start(_: viser.GuiEvent) -> None:  # viser wants None back, not the run
            self.start()

        @self.controls.apply.on_click
        def _on_apply(_: viser.GuiEvent) -> None:  # nor the trial
            self.apply()

        self.controls.stop.on_click(lambda _: self.stop_tuning())
        self.controls.save.on_click(lambda _: self.save())

    def set_robot(self, robot: Robot) -> None:
        """Another robot: the bounds sliders take its default ranges (body height, swing height
        follow the legs)."""
        self.params = tune_params(robot)
        self._by_field = {p.field: p for p in self.params}
        with self.server.atomic():
            for p in self.params:
                if p.is_choice:
                    continue
                slider = self.controls.bounds[p.field]
                slider.min = min(p.minimum, slider.min)
                slider.max = max(p.maximum, slider.max)
                set_value(slider, (p.default_low, p.default_high))
                slider.min, slider.max = p.minimum, p.maximum

    def setup(self) -> TuneSetup:
        """The setup the controls describe; ``TuningError`` naming a wrong control."""
        c = self.controls
        return setup_from_display(
            self.params,
            start=self.session.params,
            target_speed_cm_s=c.target_speed.value,
            target_yaw_rate_deg_s=c.target_yaw_rate.value,
            target_lateral_speed_cm_s=c.target_lateral_speed.value,
            free={name: bool(box.value) for name, box in c.free.items()},
            choices={
                name: {choice: bool(box.value) for choice, box in boxes.items()}
                for name, boxes in c.choices.items()
            },
            bounds={
                name: (float(slider.value[0]), float(slider.value[-1]))
                for name, slider in c.bounds.items()
            },
            trials=c.trials.value,
            minutes=c.minutes.value,
            workers=c.workers.value,
            worlds=c.worlds.value,
            cycles=c.cycles.value,
            seed=c.seed.value,
        )

    def start(self) -> TuningRun | None:
        """Start a tuning from the controls and the current gait; None if refused (shown)."""
        c = self.controls
        c.message.content = ""
        try:
            setup = self.setup()
        except TuningError as exc:
            c.message.content = f"**Not started:** {_one_line(exc)}"
            return None
        c.start.disabled = True
        c.status.content = "**Setting up** the tuning (the perturbed worlds, the storage)…"
        try:
            run = start_tuning(self.session, setup)
        except TuningError as exc:  # TuningBusyError is one: a tuning runs (say, from the API)
            c.message.content = f"**Not started:** {_one_line(exc)}"
            self.refresh(force=True)
            if self._run is None:
                c.start.disabled = False
                c.status.content = IDLE_TEXT
            return None
        self.refresh(force=True)
        return run

    def stop_tuning(self) -> None:
        manager = self.session.loaded_tuning
        if manager is None or manager.current is None:
            return
        self.controls.message.content = ""
        self.controls.stop.disabled = True
        manager.current.stop()  # returns at once; the poll shows "Stopping" until it ends
        self.refresh(force=True)

    def apply(self) -> TrialRecord | None:
        """The sliders take the best gait; the physics check runs it with the simulated robot."""
        run = self._run
        if run is None:
            return None
        try:
            best = apply_best(self.session, run)
        except TuningError as exc:
            self.controls.message.content = f"**Not applied:** {_one_line(exc)}"
            return None
        set_value(self.physics.controls.show_robot, True)
        job = self.physics.run()
        walking = (
            "the physics check runs it (the translucent blue robot)"
            if job is not None
            else "the physics check refused it (see its panel)"
        )
        self.controls.message.content = (
            f"Applied trial {best.number}: the sliders hold its values, and {walking}."
        )
        return best

    def save(self) -> None:
        run = self._run
        if run is None:
            return
        name = str(self.controls.preset_name.value)
        try:
            path = save_best_preset(self.session, run, name, self._robot_key())
        except (UserError, OSError) as exc:
            self.controls.message.content = f"**Not saved:** {_one_line(exc)}"
            return
        if self._on_preset_saved is not None:
            self._on_preset_saved(path.stem)
        self.controls.message.content = (
            f"Saved the best gait as preset **{path.stem}**, with its figures."
        )

    # --- what the panel shows -------------------------------------------------------------------

    def _current_run(self) -> TuningRun | None:
        manager = self.session.loaded_tuning  # None: no tuning yet, and Optuna is not loaded
        return None if manager is None else manager.current

    def refresh(self, force: bool = False) -> None:
        """Show the session's tuning: status always, the study's trials when one more finished.

        The storage is read and every text built outside the panel's lock and viser's atomic
        block, so neither the sliders nor the playback ever wait on a storage read."""
        run = self._current_run()
        if run is None:
            return
        status = run.status()
        with self._lock:
            new_run = run is not self._run
            if not (force or new_run or status.running or not self._final_shown):
                return
            read_trials = new_run or force or status.study_trials != self._seen_trials
            read_trials = read_trials or not status.running
        records = run.history() if read_trials else None
        charts = (
            None if records is None else (history_chart_data(records), tradeoff_chart_data(records))
        )
        with self._lock:
            if new_run:
                self._run = run
                _set(self.controls.preset_name, "value", _preset_name(run))
            if records is not None:
                self._records = records
                self._by_params = {r.params: r for r in records if r.params is not None}
                self._seen_trials = status.study_trials
            self._status = status
            figures, values = self._figure_texts()
            with self.server.atomic():
                self._show_status(status)
                if charts is not None:
                    self._show_charts(*charts)
                _set(self.controls.figures, "content", figures)
                _set(self.controls.values, "content", values)
            self._final_shown = not status.running
        self.server.flush()

    def _show_status(self, status: TuningStatus) -> None:
        c = self.controls
        _set(c.progress, "value", progress_percent(status))
        _set(c.progress, "animated", status.running)
        _set(c.status, "content", progress_text(status))
        _set(c.start, "disabled", status.running)
        _set(c.stop, "disabled", not status.running or status.stopping)
        has_best = status.best is not None and status.best.params is not None
        _set(c.apply, "disabled", not has_best)
        _set(c.save, "disabled", not has_best)

    def _show_charts(
        self, history: tuple[np.ndarray, ...], tradeoff: tuple[np.ndarray, ...]
    ) -> None:
        c = self.controls
        if history[0].size:
            c.history.data = history
        _set(c.history, "visible", bool(history[0].size))
        if tradeoff[0].size:
            c.tradeoff.data = tradeoff
        _set(c.tradeoff, "visible", bool(tradeoff[0].size))

    def _figure_texts(self) -> tuple[str, str]:
        """The figures table and the values table, from what the panel holds (no storage)."""
        run, status = self._run, self._status
        if run is None or status is None:
            return "", ""
        from app.tuning.score import target_misses

        spec = run.spec
        best = status.best
        physics = self.physics.result
        if physics is not None and not physics.is_for(self.session.plan):
            physics = None
        current = current_figures(
            self.session.params, self._by_params, physics, spec.target_speed_mps
        )
        misses = None if best is None or best.score is None else target_misses(best.figures)
        figures = figures_markdown(
            best_figures(best),
            current,
            spec.target_speed_mps,
            worlds_text(len(spec.worlds), spec.score.quantile),
            misses,
        )
        free = [self._by_field[p.name] for p in spec.free if p.name in self._by_field]
        best_params = None if best is None else best.params
        return figures, values_markdown(
            free, best_params, self.session.params, spec.target_speed_mps
        )

    def _redraw_figures(self) -> None:
        """The current gait or its physics check changed: only the figures and values move."""
        if self._run is None:
            return
        with self._lock:
            figures, values = self._figure_texts()
            with self.server.atomic():
                _set(self.controls.figures, "content", figures)
                _set(self.controls.values, "content", values)

    def _on_session_change(self, _change: SessionChange) -> None:
        self._follow_command()
        self._redraw_figures()

    def _follow_command(self) -> None:
        """The yaw rate and lateral speed targets take the gait's new command, unless edited."""
        c = self.controls
        handles = (c.target_yaw_rate, c.target_lateral_speed)
        limits = (YAW_RATE_LIMIT_DEG_S, LATERAL_SPEED_LIMIT_CM_S)
        with self._lock:
            followed = list(self._command_shown)
            for k, new in enumerate(command_display(self.session.params)):
                handle, old = handles[k], followed[k]
                if new != old and handle.value == old and abs(new) <= limits[k]:
                    set_value(handle, new)
                    followed[k] = new
            self._command_shown = (followed[0], followed[1])

    def _on_physics_result(self, _result: PhysicsResult) -> None:
        self._redraw_figures()

    def _poll(self) -> None:
        while not self._stop.wait(POLL_S):
            try:
                self.refresh()
            except Exception as exc:  # a storage that fails: say so, keep the designer up
                self.controls.status.content = f"**Tuning status unavailable:** {_one_line(exc)}"

    def stop(self) -> None:
        """The designer's shutdown: the panel's thread ends, and so does a running tuning (its
        finished trials are kept)."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._unsubscribe()
        manager = self.session.loaded_tuning
        if manager is not None:
            manager.stop()


def _preset_name(run: TuningRun) -> str:
    from app.tuning.preset import default_preset_name

    return default_preset_name(f"tuned {run.study_name}")
