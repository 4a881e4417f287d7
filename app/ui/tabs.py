"""The designer's tabs: its folders grouped in four tabs under the controls that every tab shows.

Above the tab group sit the STOP servos button (with its "Relax servos on stop" box) and the
gait's feasibility status, so a stop and an infeasible gait are in view whichever tab is open.
viser places each control in the container whose ``with`` block is open when it is built, so a
panel's folders are built inside ``with tabs.<tab>:``; what goes above the tabs is built outside
them, at an ``order`` below the tab group's.
"""

from __future__ import annotations

from dataclasses import dataclass

import viser

DESIGN = "Design"
ROBOT_AND_SERVOS = "Robot and servos"
PHYSICS_AND_TUNING = "Physics and tuning"
DRIVE = "Drive"
TAB_LABELS = (DESIGN, ROBOT_AND_SERVOS, PHYSICS_AND_TUNING, DRIVE)  # left to right

STOP_ORDER = -100.0  # the STOP servos button, first of all
RELAX_ORDER = -99.0  # its "Relax servos on stop" box
STATUS_ORDER = -98.0  # the gait's feasibility status
TABS_ORDER = -90.0  # the tab group, below all of them


@dataclass(frozen=True)
class DesignerTabs:
    group: viser.GuiTabGroupHandle
    design: viser.GuiTabHandle  # Gait, Playback, Presets, Charts
    robot: viser.GuiTabHandle  # Servo link, Calibration, Robot model
    physics: viser.GuiTabHandle  # Physics check, Tune
    drive: viser.GuiTabHandle  # Drive


def build_tabs(server: viser.ViserServer) -> DesignerTabs:
    """The tab group, "Design" open first."""
    group = server.gui.add_tab_group(order=TABS_ORDER)
    return DesignerTabs(
        group=group,
        design=group.add_tab(DESIGN, viser.Icon.PENCIL),
        robot=group.add_tab(ROBOT_AND_SERVOS, viser.Icon.ROBOT),
        physics=group.add_tab(PHYSICS_AND_TUNING, viser.Icon.ATOM),
        drive=group.add_tab(DRIVE, viser.Icon.STEERING_WHEEL),
    )
