"""The Servo link panel's "Export firmware" button in real headless Chromium: the page downloads the
Arduino + PCA9685 sketch as a zip whose gait header is the plan's, through the same export that
``trotter export --format arduino`` writes; an infeasible plan downloads nothing and says why."""

from __future__ import annotations

import io
import zipfile

import pytest

from app.runtime.session import Session
from app.servo.arduino_export import SKETCH_NAME, export_sketch
from tests.support.browser_helpers import open_designer, open_tab, running_designer, wait_until

pytestmark = pytest.mark.browser


def test_export_firmware_downloads_the_sketch_of_the_current_plan(chromium, tmp_path):
    session = Session()
    with running_designer(session, playing=False) as designer:
        page = open_designer(chromium, designer)
        open_tab(page, "Robot and servos")
        button = page.get_by_role("button", name="Export firmware")
        with page.expect_download() as download_info:
            button.click()
        download = download_info.value
        assert download.suggested_filename == f"{SKETCH_NAME}.zip"
        path = tmp_path / download.suggested_filename
        download.save_as(path)

        expected = export_sketch(session.plan, session.servo.servo_map).zip_bytes()
        with zipfile.ZipFile(path) as got, zipfile.ZipFile(io.BytesIO(expected)) as want:
            assert sorted(got.namelist()) == sorted(want.namelist())
            assert any(name.endswith(f"{SKETCH_NAME}.ino") for name in got.namelist())
            for name in want.namelist():
                assert got.read(name) == want.read(name), name
        notice = designer.servo_link_panel.robot.notice
        wait_until(lambda: "Exported" in notice.content, what="the export notice")

        # An infeasible plan: nothing is exported, and the page says why.
        session.update(swing_height_m=0.08)
        assert not session.plan.feasible
        button.click()
        page.get_by_text("Not exported", exact=False).first.wait_for()
        assert "infeasible" in notice.content
