"""Helpers to drive the viser designer page in Playwright, and to start a designer."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from app.runtime.session import Session
from app.ui.designer import Designer
from tests.support import view_3d
from tests.support.waiting import PAGE_TIMEOUT_MS
from tests.support.waiting import (
    STATE_TIMEOUT_S as STATE_TIMEOUT_S,  # tests import the waits from here
)
from tests.support.waiting import wait_until as wait_until


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextmanager
def running_designer(
    session: Session | None = None,
    environment_map: bool = False,
    host: str = "127.0.0.1",
    port: int | None = None,
    **options,
) -> Iterator[Designer]:
    """A designer on ``host`` (loopback) and ``port`` (a free one), stopped at the end.
    Headless Chromium draws the 3D view in software, so:

    - the scene has no HDRI environment light unless a test that looks at the picture asks
      for it (``environment_map=True``): prefiltering it keeps a new page busy for about 5 s;
    - a test that needs no moving robot passes ``playing=False``: a playing preview (a new
      frame every tick) holds the page to about 4 frames a second, and every wait for the
      page (Playwright's, for a stable element) then takes seconds instead of milliseconds.
    """
    designer = Designer(
        session or Session(),
        host=host,
        port=free_port() if port is None else port,
        environment_map=environment_map,
        **options,
    )
    try:
        yield designer
    finally:
        designer.stop()


def open_page(browser, designer: Designer, width: int = 900, height: int = 640):
    """The designer's page in a new ``width`` × ``height`` window, as soon as it has loaded."""
    page = browser.new_page(viewport={"width": width, "height": height})
    page.set_default_timeout(PAGE_TIMEOUT_MS)
    page.goto(designer.url)
    return page


def open_designer(browser, designer: Designer, width: int = 900, height: int = 640):
    """The designer's page once its Design tab's controls are shown (and, where the test does
    not look at it, its 3D view moved out of view: tests/support/view_3d.py)."""
    page = open_page(browser, designer, width, height)
    page.get_by_text("Stride (cm)", exact=True).wait_for()
    if view_3d.moves_away(page):
        view_3d.assert_out_of_view(page)
    return page


# Each tab of the designer (app.ui.tabs) and the folders built in it, top to bottom.
TAB_FOLDERS = {
    "Design": ("Gait", "Playback", "Presets", "Charts"),
    "Robot and servos": ("Servo link", "Calibration", "Robot model"),
    "Physics and tuning": ("Physics check", "Tune"),
    "Drive": ("Drive",),
}


def folder_title(page, title: str):
    """A folder's title, not the tab label of the same text (the Drive tab's Drive folder)."""
    return page.locator(
        f'xpath=//*[normalize-space(text())="{title}"][not(ancestor-or-self::*[@role="tab"])]'
    )


def open_tab(page, label: str) -> None:
    """Open the designer's tab ``label``: only the open tab's controls are on the page. Waits
    until the tab is the selected one and its first folder is shown."""
    page.get_by_role("tab", name=label, exact=True).click()
    page.locator(f'[role="tab"][title="{label}"][aria-selected="true"]').wait_for()
    folder_title(page, TAB_FOLDERS[label][0]).wait_for()


def slider_root(page, label: str):
    """The Mantine slider that a viser label names (``<label for=id>`` → ``#id``)."""
    target = page.locator("label", has_text=label).first.get_attribute("for")
    return page.locator(f'[id="{target}"]')


def slider_thumb(page, label: str):
    return slider_root(page, label).locator('[role="slider"]')


def slider_value(page, label: str) -> float:
    return float(slider_thumb(page, label).get_attribute("aria-valuenow"))


def canvas_screenshot(page) -> bytes:
    """The 3D view's pixels as a PNG, to tell whether it is drawn at all: the page's
    screenshot cut to the canvas, 0.1 s against ~1.7 s for ``canvas.screenshot()`` in software
    WebGL."""
    return page.screenshot(clip=page.locator("canvas").first.bounding_box())


def canvas_is_rendered(png_bytes: bytes) -> tuple[bool, str]:
    """A rendered 3D view has many colours and real contrast; a blank one has neither."""
    import io

    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(png_bytes)).convert("RGB")).astype(float)
    colours = len(np.unique(image.reshape(-1, 3).astype(np.uint8), axis=0))
    spread = float(image.std())
    return colours > 200 and spread > 8.0, f"{colours} colours, std {spread:.1f}"
