"""The Servo link panel in real headless Chromium: a refusal stays on screen until the user acts
(the status below it is rewritten ten times a second), "Relax servos on stop" relaxes the
servos, and an unplugged device is reported and can be reconnected.

Devices are pseudo-terminals with an emulator at the far end that decodes the protocol.
"""

from __future__ import annotations

import time

import pytest

from app.runtime.session import Session
from app.servo.streamer import StreamState
from app.ui.designer import CHART_EVERY_TICKS
from tests.support.browser_helpers import (
    STATE_TIMEOUT_S,
    open_designer,
    open_tab,
    running_designer,
    wait_until,
)
from tests.support.servo_emulator import PtyEmulator

pytestmark = pytest.mark.browser

STAYS_REFRESHES = 15  # the status is refreshed every CHART_EVERY_TICKS playback ticks
CHANNELS = range(12)


def text_input(page, label: str):
    """The text box of a viser text control (its label's ``for`` names no element)."""
    row = page.locator("label", has_text=label).first.locator(
        "xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]"
    )
    return row.locator("input").first


def choose(page, label: str, option: str) -> None:
    page.get_by_label(label).first.click()
    page.get_by_role("option", name=option, exact=True).click()


def connect_in_page(page, designer, backend: str, port: str) -> None:
    choose(page, "Backend", backend)
    box = text_input(page, "Port (device or pyserial URL)")
    box.fill(port)
    box.press("Enter")
    panel = designer.servo_link_panel.robot
    wait_until(lambda: (panel.backend.value, panel.port.value) == (backend, port), what="fields")
    page.get_by_role("button", name="Connect", exact=True).click()


def assert_stays(page, designer, text: str) -> None:
    """``text`` is shown, and still shown after several refresh ticks of the status."""
    notice = page.get_by_text(text)
    notice.first.wait_for()
    ticks = len(designer.tick_times_s)
    wait_until(
        lambda: len(designer.tick_times_s) - ticks > STAYS_REFRESHES * CHART_EVERY_TICKS,
        what=f"{STAYS_REFRESHES} status refreshes",
    )
    assert notice.first.is_visible(), f"{text!r} was cleared by the refresh"


def test_a_refusal_stays_until_the_next_action(chromium):
    session = Session()
    with running_designer(session, playing=False) as designer:
        page = open_designer(chromium, designer)
        open_tab(page, "Robot and servos")
        page.get_by_role("button", name="Disconnect").click()
        wait_until(lambda: not session.servo.connected, what="disconnected")

        page.get_by_role("button", name="Upload & play").click()
        assert_stays(page, designer, "Not started: not connected")
        page.get_by_text("Link: not connected").wait_for()  # the status was refreshed below it
        assert session.servo.status().stream.frames_sent == 0

        # A serial backend without a port: refused before anything is opened, and it stays.
        choose(page, "Backend", "ssc32")
        wait_until(lambda: designer.servo_link_panel.robot.backend.value == "ssc32", what="ssc32")
        page.get_by_role("button", name="Connect", exact=True).click()
        assert_stays(page, designer, "Not connected: choose a serial port or type one")
        assert page.get_by_text("Not started: not connected").count() == 0  # replaced

        # The next action clears it: connecting the sim works and the notice goes.
        choose(page, "Backend", "sim")
        wait_until(lambda: designer.servo_link_panel.robot.backend.value == "sim", what="sim")
        page.get_by_role("button", name="Connect", exact=True).click()
        wait_until(lambda: session.servo.connected, what="the sim connected")
        page.get_by_text("Not connected: choose").wait_for(state="detached")
        assert designer.servo_link_panel.robot.notice.content == ""
        page.close()


def test_stop_with_relax_on_relaxes_every_servo(chromium):
    session = Session()
    with (
        PtyEmulator("ssc32", CHANNELS) as emulator,
        running_designer(session, playing=False) as designer,
    ):
        page = open_designer(chromium, designer)
        open_tab(page, "Robot and servos")
        connect_in_page(page, designer, "ssc32", emulator.path)
        wait_until(lambda: session.servo.connection().port == emulator.path, what="connected")
        page.get_by_text("Relax servos on stop").click()
        wait_until(lambda: designer.servo_link_panel.robot.relax_on_stop.value, what="relax on")
        page.get_by_role("button", name="Upload & play").click()
        assert emulator.wait_frames(3, timeout_s=STATE_TIMEOUT_S)
        assert emulator.relaxes == []
        page.get_by_role("button", name="STOP servos").click()
        assert emulator.wait_for(lambda emu: emu.relaxes, STATE_TIMEOUT_S), "no relax command"
        status = session.servo.status().stream
        assert status.state is StreamState.STOPPED and status.relaxed
        time.sleep(3 * session.plan.keyframe_interval_s)
        frames, relaxes = list(emulator.frames), list(emulator.relaxes)
        assert len(frames) == status.frames_sent  # nothing after the stop
        session.servo.disconnect()
    (relax,) = relaxes  # one SSC-32 line, #<ch>P0 for every channel
    assert set(relax.channels) == set(CHANNELS)
    assert relax.time_s >= frames[-1].time_s


def test_unplug_mid_stream_is_shown_and_reconnect_resumes(chromium, tmp_path):
    link = tmp_path / "ttyTROTTER0"  # a stable name, as udev gives a USB adapter
    session = Session()
    with running_designer(session, playing=False) as designer:
        page = open_designer(chromium, designer)
        open_tab(page, "Robot and servos")
        emulator = PtyEmulator("ssc32", CHANNELS, link=link)
        try:
            connect_in_page(page, designer, "ssc32", str(link))
            wait_until(lambda: session.servo.connection().port == str(link), what="connected")
            page.get_by_role("button", name="Upload & play").click()
            assert emulator.wait_frames(3, timeout_s=STATE_TIMEOUT_S)
            emulator.unplug()
        finally:
            emulator.close()
        wait_until(lambda: session.servo.status().stream.state is StreamState.ERROR, what="error")
        assert not session.servo.connected
        assert_stays(page, designer, "Stream failed: device error")

        with PtyEmulator("ssc32", CHANNELS, link=link) as replugged:
            page.get_by_role("button", name="Connect", exact=True).click()
            wait_until(lambda: session.servo.connected, what="reconnected")
            page.get_by_text("Stream failed").wait_for(state="detached")
            page.get_by_role("button", name="Upload & play").click()
            assert replugged.wait_frames(3, STATE_TIMEOUT_S), "streaming did not resume"
            assert session.servo.status().stream.state is StreamState.STREAMING
            page.get_by_role("button", name="STOP servos").click()
            wait_until(
                lambda: session.servo.status().stream.state is StreamState.STOPPED, what="stopped"
            )
            session.servo.disconnect()
        page.close()
