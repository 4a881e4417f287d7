"""The Robot model panel in real Chromium: pick robots from the library in the selector (the
session, plan and scene follow), edit a dimension (the URDF is rebuilt and the plan follows),
and save as a new robot (a taken name is a visible refusal; a new one joins the library)."""

from __future__ import annotations

import pytest

from app.core.paths import user_robots_dir
from app.model.robot import DEFAULT_ROBOT_DIR
from app.model.robot_library import list_robots
from app.robot_import import import_urdf
from app.robot_import.builder import build_robot
from app.robot_import.checked import save_checked
from app.runtime.session import Session
from app.ui.panels.robot_model import ROBOT_LABEL
from tests.browser.test_servo_link_notice import choose, text_input
from tests.support.browser_helpers import open_designer, open_tab, running_designer, wait_until

# Robots that reach the designer through the library: an import and two builds.
LIBRARY = {
    "imported": lambda: import_urdf(DEFAULT_ROBOT_DIR / "little_quadruped.urdf", "imported"),
    "long_legs": lambda: build_robot("long_legs", 0.1, 0.08, 0.02, 0.02, 0.09, 0.09),
    "micro": lambda: build_robot("micro", 0.06, 0.05, 0.01, 0.02, 0.06, 0.06, servo="SG90"),
}


def number_input(page, label: str):
    return text_input(page, label)


def shown_thigh_m(designer) -> float:
    """The thigh length of the URDF the scene draws (its LF knee joint's origin)."""
    urdf = designer.scene.urdf._urdf
    return -float(urdf.joint_map["LF_knee"].origin[2, 3])


def test_pick_edit_and_save_robots_in_the_browser(chromium):
    for make in LIBRARY.values():
        made = make()
        save_checked(getattr(made, "folder", made))
    session = Session()
    with running_designer(session, playing=False) as designer:
        page = open_designer(chromium, designer, height=900)
        open_tab(page, "Robot and servos")
        page.get_by_text("Robot model").first.wait_for()
        for name in LIBRARY:
            choose(page, ROBOT_LABEL, name)
            wait_until(lambda name=name: session.robot_dir.name == name, what=f"robot {name}")
            wait_until(lambda: designer.scene.robot is session.robot, what="the scene's robot")
            assert session.plan.robot is session.robot
            assert shown_thigh_m(designer) == pytest.approx(session.robot.l2_m)
            page.get_by_text(f"Robot {name}").first.wait_for()
        # Back to the built-in robot, then edit its thigh.
        choose(page, ROBOT_LABEL, "little_quadruped")
        wait_until(lambda: session.robot_dir == DEFAULT_ROBOT_DIR, what="the built-in robot")
        # The panel has shown it (its fields set: the switch's last step); an edit typed
        # before then was lost once, on a loaded machine.
        page.get_by_text("Robot little_quadruped").first.wait_for()
        page.get_by_text("Edit this robot").first.click()
        box = number_input(page, "L2: thigh (cm)")
        box.fill("9")
        box.press("Enter")
        wait_until(lambda: abs(session.robot.l2_m - 0.09) < 1e-9, what="L2 9 cm")
        wait_until(lambda: designer.scene.robot is session.robot, what="the edited robot drawn")
        assert session.plan.robot is session.robot
        assert shown_thigh_m(designer) == pytest.approx(0.09)
        page.get_by_text("Editing a copy of").first.wait_for()
        # Save as new: a taken name is refused on screen, a new one joins the library.
        name_box = text_input(page, "New robot name")
        name_box.fill("micro")
        name_box.press("Enter")
        page.get_by_role("button", name="Save as new robot").click()
        page.get_by_text("already exists").first.wait_for()
        name_box.fill("thigh9")
        name_box.press("Enter")
        page.get_by_role("button", name="Save as new robot").click()
        page.get_by_text("Saved thigh9").first.wait_for()
        assert "thigh9" in [entry.name for entry in list_robots()]
        assert session.robot_dir == user_robots_dir() / "thigh9" and session.robot.l2_m == 0.09
        page.get_by_label(ROBOT_LABEL).first.click()
        page.get_by_role("option", name="thigh9", exact=True).wait_for()
        page.close()


@pytest.mark.parametrize("name", ["long_legs"])
def test_the_panel_follows_a_switch_from_elsewhere(name):
    made = LIBRARY[name]()
    save_checked(getattr(made, "folder", made))
    session = Session()
    with running_designer(session) as designer:
        from app.model.robot import load_robot

        session.set_robot(load_robot(user_robots_dir() / name), source="api")
        panel = designer.robot_model.controls
        assert panel.robot.value == name
        assert panel.dimensions["l2_m"].value == pytest.approx(9.0)
        assert designer.scene.robot is session.robot
        assert shown_thigh_m(designer) == pytest.approx(0.09)
        # An infeasible gait on the new robot: its own legs are drawn red.
        session.update(stride_m=0.3)
        assert not session.plan.feasible
        scene = designer.scene
        assert scene.red_legs == session.plan.infeasible_legs != frozenset()
        for leg in scene.red_legs:
            assert all(h.visible for h in scene.red_leg_meshes[leg])
            assert not any(h.visible for h in scene.leg_meshes[leg])
        # The red copies hang from the new URDF's link frames.
        shown = {handle.name for handles in scene.leg_meshes.values() for handle in handles}
        red = {handle.name for handles in scene.red_leg_meshes.values() for handle in handles}
        assert red == {f"{name}_infeasible" for name in shown}


def test_the_panel_shows_the_servo_check_warning_of_an_overloaded_robot():
    """A 5 kg robot on SG90s: the panel says what `trotter robot new` says, naming the servo."""
    from app.model.robot import load_robot
    from app.servo.strength import check_servo

    save_checked(build_robot("heavy_micro", 0.1, 0.08, 0.02, 0.02, 0.09, 0.09, "SG90", 5.0))
    session = Session()
    with running_designer(session) as designer:
        panel = designer.robot_model.controls
        assert "Servo check" not in panel.message.content  # the built-in robot holds its stand
        robot = load_robot(user_robots_dir() / "heavy_micro")
        session.set_robot(robot, source="api")
        warning = check_servo(robot).warning()
        assert warning is not None and "past 50 %" in warning
        wait_until(lambda: warning in panel.message.content, what="the servo check warning")
