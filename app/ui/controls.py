"""The designer's GUI controls: builder functions returning small dataclasses of typed handles.

Sliders show friendly units (cm, s, %, keyframes) with the unit in every label; ``GAIT_FIELDS``
maps each one to its SI ``GaitParams`` field.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass, replace

import viser

from app.model.geometry import LEGS, Robot
from app.planning.default_gait import MARGIN, DefaultGaitError, body_height_at, robot_default_gait
from app.planning.gait import GaitParams
from app.planning.gait_library import GAIT_NAMES
from app.ui.tabs import STATUS_ORDER

PAPER = GaitParams()


@dataclass(frozen=True)
class GaitField:
    """One gait slider: its SI field, label, range in display units, and the conversion."""

    field: str
    label: str
    minimum: float
    maximum: float
    step: float
    scale: float  # display value = SI value × scale
    hint: str

    def to_display(self, value_si: float) -> float:
        shown = value_si * self.scale
        return round(shown) if self.step == 1 and self.scale == 1 else round(shown, 6)

    def to_si(self, value_display: float) -> float:
        return value_display / self.scale


GAIT_FIELDS: tuple[GaitField, ...] = (
    GaitField(
        "stride_m", "Stride (cm)", -30.0, 30.0, 0.5, 100.0, "Foot travel per step, a (< 0: back)"
    ),
    GaitField(
        "lateral_stride_m",
        "Lateral stride (cm)",
        -15.0,
        15.0,
        0.5,
        100.0,
        "Sideways body travel per cycle (> 0: left)",
    ),
    GaitField(
        "yaw_rate_rad_s",
        "Yaw rate (°/s)",
        -90.0,
        90.0,
        1.0,
        180.0 / math.pi,
        "Turn rate of the body (> 0: left)",
    ),
    GaitField(
        "swing_height_m", "Swing height (cm)", 0.0, 8.0, 0.1, 100.0, "Peak foot lift in swing"
    ),
    GaitField("period_s", "Period (s)", 0.2, 4.0, 0.05, 1.0, "Gait cycle time T"),
    GaitField("duty", "Duty (% support)", 20.0, 95.0, 1.0, 100.0, "Support share β of T"),
    GaitField(
        "body_height_m", "Body height (cm)", 6.0, 18.0, 0.1, 100.0, "Body centre above ground"
    ),
    GaitField("keyframes", "Keyframes per cycle", 2, 100, 1, 1, "Frames sent per cycle, T/N apart"),
    GaitField(
        "sway",
        "Sway (%)",
        0.0,
        100.0,
        1.0,
        100.0,
        "Share of the body offset that keeps the balance point on the support diagonal; "
        "0 is the paper's constant-velocity body",
    ),
    GaitField(
        "sway_zmp",
        "Sway: ZMP share (%)",
        0.0,
        100.0,
        5.0,
        100.0,
        "0 keeps the centre of mass on the diagonal, 100 the zero-moment point (swings less)",
    ),
)


def _up(value: float, step: float) -> float:
    return round(math.ceil(value / step - 1e-9) * step, 6)


def _down(value: float, step: float) -> float:
    return round(math.floor(value / step + 1e-9) * step, 6)


def gait_fields(robot: Robot) -> tuple[GaitField, ...]:
    """``GAIT_FIELDS`` with ranges scaled to ``robot``: unchanged for a robot whose default
    gait is the paper's experiment (or that has none); for any other the stride runs to the
    longest feasible one (its default's over ``MARGIN``; beyond it every stride is
    infeasible), the swing height to three times its default's, the body height over the
    leg's reach and the period to twice its default's."""
    try:
        start = robot_default_gait(robot)
    except DefaultGaitError:
        return GAIT_FIELDS
    if start == PAPER:
        return GAIT_FIELDS
    stride_cm = _up(max(100 * start.stride_m / MARGIN, 1.0), 0.5)
    ranges = {
        "stride_m": (-stride_cm, stride_cm),
        "lateral_stride_m": (-_up(stride_cm / 2.0, 0.5), _up(stride_cm / 2.0, 0.5)),
        "swing_height_m": (0.0, _up(max(3.0 * 100 * start.swing_height_m, 1.0), 0.1)),
        "body_height_m": (
            _down(100 * max(body_height_at(robot, 0.3), 0.001), 0.1),
            _up(100 * body_height_at(robot, 1.0), 0.1),
        ),
        "period_s": (0.2, _up(max(4.0, 2.0 * start.period_s), 0.05)),
    }
    return tuple(
        replace(spec, minimum=ranges[spec.field][0], maximum=ranges[spec.field][1])
        if spec.field in ranges
        else spec
        for spec in GAIT_FIELDS
    )


# Knee branch choices (``GaitParams.knee_sign``, LF, RF, RH, LH; +1 is the robot's own branch,
# the paper's knee pointing back, and -1 flips it): the dropdown's labels.
KNEE_CHOICES: dict[str, tuple[int, int, int, int]] = {
    "As built (paper: back)": (1, 1, 1, 1),
    "All flipped (paper: forward)": (-1, -1, -1, -1),
    "Hind flipped": (1, 1, -1, -1),
    "Front flipped": (-1, -1, 1, 1),
}


def knee_label(knee_sign: tuple[int, ...]) -> str:
    """The dropdown label of a knee branch; a per-leg mix without one is spelled out."""
    for label, signs in KNEE_CHOICES.items():
        if tuple(knee_sign) == signs:
            return label
    flipped = [leg for leg, sign in zip(LEGS, knee_sign, strict=True) if sign < 0]
    return "Flipped: " + " ".join(flipped)


DEFAULT_MARK = {True: "paper", False: "default"}
RESET_LABEL = {True: "Reset to the paper's experiment", False: "Reset to the robot's default"}


def reset_hint(default: GaitParams) -> str:
    return f"a={100 * default.stride_m:g} cm, T={default.period_s:g} s"


@dataclass(frozen=True)
class GaitControls:
    sliders: dict[str, viser.GuiSliderHandle]  # by GaitParams field
    gait: viser.GuiDropdownHandle  # the gait library entry (GaitParams.gait)
    knees: viser.GuiDropdownHandle  # KNEE_CHOICES label of GaitParams.knee_sign
    reset: viser.GuiButtonHandle
    status: viser.GuiMarkdownHandle
    readouts: viser.GuiMarkdownHandle


@dataclass(frozen=True)
class PlaybackControls:
    play: viser.GuiButtonHandle
    speed: viser.GuiSliderHandle
    time: viser.GuiSliderHandle
    treadmill: viser.GuiCheckboxHandle


@dataclass(frozen=True)
class PresetControls:
    name: viser.GuiTextHandle
    save: viser.GuiButtonHandle
    saved: viser.GuiDropdownHandle
    load: viser.GuiButtonHandle
    message: viser.GuiMarkdownHandle


def build_gait_controls(
    server: viser.ViserServer,
    params: GaitParams,
    fields: tuple[GaitField, ...] = GAIT_FIELDS,
    default: GaitParams = PAPER,
    tab: viser.GuiTabHandle | None = None,
) -> GaitControls:
    """The Gait folder and its readouts in ``tab``, its feasibility status above the tabs;
    ``fields`` are the sliders' ranges (``gait_fields``), ``default`` the robot's default
    gait, marked on the stride, period and duty sliders."""
    paper = default == PAPER
    status = server.gui.add_markdown("", order=STATUS_ORDER)
    with tab or nullcontext(), server.gui.add_folder("Gait"):
        gait = server.gui.add_dropdown(
            "Gait (phase pattern)",
            options=GAIT_NAMES,
            initial_value=params.gait,
            hint="trot: the paper's; walk: a crawl on three feet (duty ≥ 75 %); custom: offsets "
            "set through the API",
        )
        sliders = {}
        for spec in fields:
            integer = spec.field == "keyframes"
            cast: Callable[[float], float] = int if integer else float
            shown = cast(spec.to_display(getattr(params, spec.field)))
            # A valid value beyond the usual range (``trotter serve --stride 0.5``) widens it,
            # as a value set through the API does.
            sliders[spec.field] = server.gui.add_slider(
                spec.label,
                min=min(cast(spec.minimum), shown),
                max=max(cast(spec.maximum), shown),
                step=cast(spec.step),
                initial_value=shown,
                hint=spec.hint,
                marks=((cast(spec.to_display(getattr(default, spec.field))), DEFAULT_MARK[paper]),)
                if spec.field in ("stride_m", "period_s", "duty")
                else None,
            )
        current = knee_label(params.knee_sign)
        knees = server.gui.add_dropdown(
            "Knees",
            options=list(dict.fromkeys([*KNEE_CHOICES, current])),
            initial_value=current,
            hint="Which way each knee bends: as the robot is built (the paper's: back) or flipped",
        )
        reset = server.gui.add_button(
            RESET_LABEL[paper], icon=viser.Icon.REFRESH, hint=reset_hint(default)
        )
    with tab or nullcontext():
        readouts = server.gui.add_markdown("")
    return GaitControls(
        sliders=sliders, gait=gait, knees=knees, reset=reset, status=status, readouts=readouts
    )


def build_playback_controls(server: viser.ViserServer, period_s: float) -> PlaybackControls:
    with server.gui.add_folder("Playback"):
        play = server.gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
        speed = server.gui.add_slider("Playback speed (×)", 0.1, 2.0, 0.05, 1.0)
        time = server.gui.add_slider("Time in cycle (s)", 0.0, period_s, 0.001, 0.0)
        treadmill = server.gui.add_checkbox(
            "Treadmill (keep the body centred)", False, hint="Move the ground instead of the robot"
        )
    return PlaybackControls(play=play, speed=speed, time=time, treadmill=treadmill)


def build_preset_controls(server: viser.ViserServer, names: list[str]) -> PresetControls:
    with server.gui.add_folder("Presets", expand_by_default=False):
        name = server.gui.add_text("Preset name", "my trot")
        save = server.gui.add_button("Save preset", icon=viser.Icon.DEVICE_FLOPPY)
        saved = server.gui.add_dropdown("Saved presets", options=names or ["(none)"])
        load = server.gui.add_button("Load preset", icon=viser.Icon.FOLDER_OPEN)
        message = server.gui.add_markdown("")
    return PresetControls(name=name, save=save, saved=saved, load=load, message=message)
