"""Shared fixtures: an isolated data folder, real headless Chromium, and a session with its API
client whose servo maps save into a temporary robot folder."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.support.browser_tracking import (
    ClosingBrowser,
    chromium_processes,
    open_contexts,
    renderers,
)
from tests.support.ci import skip_unless_ci
from tests.support.waiting import wait_until

# As in a terminal: a shell that starts the tests in the background (CI may) leaves Ctrl-C
# ignored, and every `trotter` a test starts would inherit that and ignore the test's Ctrl-C.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

CHROMIUM = Path(os.environ.get("TROTTER_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--bench", action="store_true", help="run the benchmarks in tests/bench (off by default)"
    )


def pytest_configure(config: pytest.Config) -> None:
    """Benchmarks time themselves: with ``--bench`` the run stays in one process (the default
    run's ``-n 2`` would run two at once and capture their printed figures)."""
    if config.getoption("--bench") and getattr(config.option, "numprocesses", None):
        config.option.numprocesses = 0
        config.option.dist = "no"


def pytest_ignore_collect(collection_path: Path, config: pytest.Config) -> bool | None:
    if "bench" in collection_path.parts and not config.getoption("--bench"):
        return True
    return None


@pytest.fixture(autouse=True)
def _isolated_data_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Presets and other per-user files go to a fresh folder in every test."""
    folder = tmp_path / "trotter-data"
    monkeypatch.setenv("TROTTER_DATA_DIR", str(folder))
    return folder


# The Chromium this process launched (one per xdist worker), once a test has asked for it.
_LAUNCHED: list = []


@pytest.fixture(scope="session")
def shared_chromium() -> Iterator[object]:
    """This worker's headless Debian Chromium, driven by Playwright; skips when none is
    installed. At the end of the session no Chromium process of this worker may be left."""
    if not CHROMIUM.exists():
        skip_unless_ci(f"no Chromium at {CHROMIUM} (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS
        )
        _LAUNCHED.append(browser)
        try:
            yield browser
        finally:
            _LAUNCHED.remove(browser)
            left = open_contexts([browser])
            browser.close()
    assert not left, f"browser contexts still open at the end of the session: {left}"
    wait_until(lambda: not chromium_processes(), what="Chromium to exit after the session")


@pytest.fixture
def chromium(shared_chromium, request: pytest.FixtureRequest) -> Iterator[ClosingBrowser]:
    """The shared Chromium for one test: a fresh context per page, all closed when it ends.
    Its pages leave the designer's 3D view undrawn unless the test is marked ``view_3d``
    (tests/support/view_3d.py)."""
    draw = request.node.get_closest_marker("view_3d") is not None
    browser = ClosingBrowser(shared_chromium, draw_3d_view=draw)
    try:
        yield browser
    finally:
        browser.close()


@pytest.fixture(autouse=True)
def _no_browser_left_open(request: pytest.FixtureRequest) -> Iterator[None]:
    """After each test (and its fixtures), nothing it opened in Chromium is still open: no
    context, no page, no renderer process. What is left is closed, and the test fails."""
    yield
    if not _LAUNCHED:
        return
    left = open_contexts(_LAUNCHED)
    for browser in _LAUNCHED:
        for context in browser.contexts:
            context.close()
    try:
        wait_until(lambda: not renderers(), what="the test's Chromium renderers to exit")
    except AssertionError:
        left.append(f"renderer processes {renderers()}")
    if left:
        pytest.fail(f"{request.node.nodeid} left Chromium open: {'; '.join(left)}")


def _run_order(item: pytest.Item) -> int:
    if "integration" in item.path.parts:
        return 0
    return 1 if "browser" in item.keywords else 2


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """A test that drives Chromium is a browser test, marked or not (``-m browser``).

    The long tests run first: the integration tests (the soak, the longest, among them), then
    the browser tests. With ``--dist worksteal`` the first worker's share starts with them and
    the other workers take short tests from the end of its share, so that the run does not end
    with one long test running alone (the soak last cost a run 40 s with the other worker idle)."""
    for item in items:
        if {"chromium", "shared_chromium"} & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.browser)
    items.sort(key=_run_order)


@pytest.fixture
def session(tmp_path: Path):
    """A fresh session, sim connected, whose ``save_servo_map`` writes under ``tmp_path``."""
    from tests.support.api_helpers import session_in

    session = session_in(tmp_path / "robot")
    yield session
    session.servo.disconnect()


@pytest.fixture
def client(session):
    """A FastAPI test client on ``session`` with the default (loopback) settings."""
    from fastapi.testclient import TestClient

    from app.api import ApiSettings, create_app

    return TestClient(create_app(session, ApiSettings()))


@pytest.fixture(scope="session")
def realtime_permitted() -> bool:
    """Whether this machine grants SCHED_FIFO (asked from a throwaway thread)."""
    import threading

    from app.core.realtime import ask_for_realtime

    granted: list[bool] = []
    thread = threading.Thread(target=lambda: granted.append(ask_for_realtime()))
    thread.start()
    thread.join()
    return granted[0]
