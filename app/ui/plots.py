"""uPlot charts of the gait: the 12 joint angles over one cycle and the footfall diagram.

Both mark the current playback time with a vertical line: the x data gets three extra samples at
that time, and a "now" series on its own fixed 0-1 scale rises and falls there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import viser
import viser.uplot as uplot

from app.model.geometry import JOINTS, LEGS, Robot
from app.planning.gait import GaitParams, pose_at

CHART_SAMPLES = 120
_LEG_HEX = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd")
_JOINT_DASH: dict[str, tuple[float, ...]] = {"hip": (2, 3), "shoulder": (), "knee": (8, 3)}
_NOW_SERIES = uplot.Series(
    label="now", stroke="#e6194b", width=2, scale="now", points={"show": False}
)


@dataclass
class CycleCurves:
    """One cycle of the gait sampled for the charts."""

    times_s: np.ndarray  # (samples,)
    joint_deg: np.ndarray  # (samples, 12)
    contact: np.ndarray  # (samples, 4)


def sample_cycle(params: GaitParams, robot: Robot) -> CycleCurves:
    times = np.linspace(0.0, params.period_s, CHART_SAMPLES)
    pose = pose_at(params, robot, times)
    return CycleCurves(
        times_s=times,
        joint_deg=np.degrees(pose.joint_angles_rad.reshape(-1, 12)),
        contact=pose.contact,
    )


def _with_now(x: np.ndarray, ys: np.ndarray, t_s: float) -> tuple[np.ndarray, ...]:
    """Insert t three times into x (interpolating the ys there) plus the 'now' marker series."""
    where = int(np.searchsorted(x, t_s))
    at_t = np.array([np.interp(t_s, x, y) for y in ys.T])
    x_out = np.insert(x, where, [t_s, t_s, t_s])
    ys_out = np.insert(ys, where, np.tile(at_t, (3, 1)), axis=0)
    marker = np.zeros(x_out.size)
    marker[where + 1] = 1.0
    return (x_out, *ys_out.T, marker)


@dataclass(frozen=True)
class GaitCharts:
    joints: viser.GuiUplotHandle
    footfall: viser.GuiUplotHandle

    def update(self, curves: CycleCurves, t_s: float) -> None:
        self.joints.data = _with_now(curves.times_s, curves.joint_deg, t_s)
        self.footfall.data = _with_now(curves.times_s, _footfall_levels(curves.contact), t_s)


def _footfall_levels(contact: np.ndarray) -> np.ndarray:
    """Leg i sits on level i (LF on top); it steps up by 0.6 while its foot is on the ground."""
    return (len(LEGS) - 1 - np.arange(len(LEGS))) + 0.6 * contact.astype(float)


def build_charts(server: viser.ViserServer, curves: CycleCurves) -> GaitCharts:
    joint_series = [uplot.Series(label="t (s)")]
    for i, leg in enumerate(LEGS):
        for joint in JOINTS:
            joint_series.append(
                uplot.Series(
                    label=f"{leg} {joint} (°)",
                    stroke=_LEG_HEX[i],
                    dash=_JOINT_DASH[joint],
                    width=1.5,
                    scale="deg",
                    points={"show": False},
                )
            )
    joint_series.append(_NOW_SERIES)
    footfall_series = [uplot.Series(label="t (s)")] + [
        uplot.Series(label=f"{leg} on ground", stroke=_LEG_HEX[i], width=3, points={"show": False})
        for i, leg in enumerate(LEGS)
    ]
    footfall_series.append(_NOW_SERIES)
    now_scale = uplot.Scale(range=(0.0, 1.0))
    with server.gui.add_folder("Charts"):
        joints = server.gui.add_uplot(
            data=_with_now(curves.times_s, curves.joint_deg, 0.0),
            series=tuple(joint_series),
            title="Joint angles over one cycle (°)",
            scales={"x": uplot.Scale(time=False), "deg": uplot.Scale(), "now": now_scale},
            axes=(
                uplot.Axis(label="time in cycle (s)"),
                uplot.Axis(label="angle (°)", scale="deg"),
            ),
            legend=uplot.Legend(show=False),
            aspect=1.4,
        )
        footfall = server.gui.add_uplot(
            data=_with_now(curves.times_s, _footfall_levels(curves.contact), 0.0),
            series=tuple(footfall_series),
            title="Footfall: high = on the ground (LF, RF, RH, LH from top)",
            scales={
                "x": uplot.Scale(time=False),
                "y": uplot.Scale(range=(-0.2, 4.0)),
                "now": now_scale,
            },
            axes=(uplot.Axis(label="time in cycle (s)"), uplot.Axis(show=False)),
            legend=uplot.Legend(show=False),
            aspect=2.2,
        )
    return GaitCharts(joints=joints, footfall=footfall)
