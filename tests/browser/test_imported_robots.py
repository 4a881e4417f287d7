"""Every synthetic naming style, imported into the library, is shown in the designer: picked in
real Chromium's robot selector, the session plans for it, and the scene draws its own URDF with
its joints under the URDF's own names (tests/unit/ui/test_scene.py checks where it puts the
feet)."""

from __future__ import annotations

from pathlib import Path

from app.robot_import import import_urdf
from app.runtime.session import Session
from app.ui.panels.robot_model import ROBOT_LABEL
from tests.browser.test_servo_link_notice import choose
from tests.support.browser_helpers import open_designer, open_tab, running_designer, wait_until
from tests.unit.robot_import.test_imported_robots import SAMPLES


def test_each_imported_style_is_shown_in_the_designer(chromium, tmp_path: Path) -> None:
    names: list[str] = []
    for index, sample in enumerate(SAMPLES.values()):
        name = f"style{index}_{sample.style}"
        source = tmp_path / "src" / name / f"{name}.urdf"
        source.parent.mkdir(parents=True)
        source.write_text(sample.with_(robot=name).urdf())
        import_urdf(source, name).save()
        names.append(name)
    session = Session()
    with running_designer(session, playing=False) as designer:
        page = open_designer(chromium, designer, height=900)
        open_tab(page, "Robot and servos")
        page.get_by_text("Robot model").first.wait_for()
        page.get_by_role("button", name="Refresh the robot list").first.click()
        for name in names:
            choose(page, ROBOT_LABEL, name)
            wait_until(lambda name=name: session.robot_dir.name == name, what=f"robot {name}")
            wait_until(lambda: designer.scene.robot is session.robot, what="the scene's robot")
            robot = session.robot
            assert session.plan.robot is robot
            urdf = designer.scene.urdf._urdf
            assert set(robot.joint_map.values()) <= set(urdf.joint_map)
            page.get_by_text(f"Robot {name}").first.wait_for()
        page.close()
