"""Shared fixtures: an isolated data folder, real headless Chromium, and a session with its API
client whose servo maps save into a temporary robot folder."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest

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


@pytest.fixture(scope="session")
def chromium() -> Iterator[object]:
    """A headless Debian Chromium driven by Playwright; skips when none is installed."""
    if not CHROMIUM.exists():
        pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium); browser tests skipped")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS
        )
        try:
            yield browser
        finally:
            browser.close()


@pytest.fixture
def session(tmp_path: Path):
    """A fresh session, sim connected, whose ``save_servo_map`` writes under ``tmp_path``."""
    from tests.api_helpers import session_in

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

    from app.realtime import ask_for_realtime

    granted: list[bool] = []
    thread = threading.Thread(target=lambda: granted.append(ask_for_realtime()))
    thread.start()
    thread.join()
    return granted[0]
