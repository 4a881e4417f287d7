"""The designer's tabs: its folders grouped in four tabs, apart from the controls that must
always be in view.

The STOP servos button (with its "Relax servos on stop" box) and the gait's feasibility status
sit in viser's control panel, which holds nothing else: it floats at the bottom right of the
3D view, so a stop and an infeasible gait are in view whichever tab is open and however far a tab
is scrolled. The four tabs are a panel of their own (viser's ``add_panel``), docked at the
right edge, which scrolls by itself. On a phone's bottom sheet the control panel comes first
and the tabs' panel is a section under it, opened with a tap.

viser places each control in the container whose ``with`` block is open when it is built, so a
panel's folders are built inside ``with tabs.<tab>:``; STOP and the status are built outside
them, in the control panel, at the orders below.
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
TABS_WIDTH_PX = 400.0  # the docked tabs' panel, about the control panel's "large" width
STOP_GAP_PX = 15.0  # between the control panel and the 3D view's bottom right corner


@dataclass(frozen=True)
class DesignerTabs:
    panel: viser.PanelHandle
    design: viser.GuiTabHandle  # Gait, Playback, Presets, Charts
    robot: viser.GuiTabHandle  # Servo link, Calibration, Robot model
    physics: viser.GuiTabHandle  # Physics check, Tune
    drive: viser.GuiTabHandle  # Drive


def build_tabs(server: viser.ViserServer) -> DesignerTabs:
    """The tabs' panel docked at the right edge, "Design" open first."""
    panel = server.gui.add_panel()
    tabs = DesignerTabs(
        panel=panel,
        design=panel.add_tab(DESIGN, viser.Icon.PENCIL),
        robot=panel.add_tab(ROBOT_AND_SERVOS, viser.Icon.ROBOT),
        physics=panel.add_tab(PHYSICS_AND_TUNING, viser.Icon.ATOM),
        drive=panel.add_tab(DRIVE, viser.Icon.STEERING_WHEEL),
    )
    panel.dock_right()
    panel.set_width(TABS_WIDTH_PX)
    # The bottom right of the 3D view: viser's notices stack at the top left, and on a narrow
    # window one there would cover a STOP at the top.
    server.gui.main_panel.float(x=-STOP_GAP_PX, y=-STOP_GAP_PX)
    return tabs
