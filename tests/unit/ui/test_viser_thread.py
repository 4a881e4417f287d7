"""app.ui.viser_thread: viser's event-loop thread, found as its server starts, and the switch
interval set for it."""

from __future__ import annotations

import asyncio
import re
import sys
import threading
from collections.abc import Iterator

import pytest
import viser

from app.ui import viser_thread
from app.ui.viser_thread import (
    SWITCH_INTERVAL_S,
    ViserThreadNotFoundError,
    start_server_and_find_threads,
    thread_running,
)
from tests.support.browser_helpers import free_port


@pytest.fixture(autouse=True)
def _switch_interval_restored() -> Iterator[None]:
    before = sys.getswitchinterval()
    yield
    sys.setswitchinterval(before)


class _LoopServer:
    """A stand-in for viser's server: an event loop on a thread of its own, and ``stop``."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, name="stand-in", daemon=True)
        self.thread.start()
        self.stopped = False

    def get_event_loop(self) -> asyncio.AbstractEventLoop:
        return self.loop

    def stop(self) -> None:
        self.stopped = True
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(timeout=2.0)


def test_the_one_thread_found_is_the_one_running_viser_s_event_loop():
    server, threads = start_server_and_find_threads(
        lambda: viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    )
    try:
        assert len(threads) == 1
        assert threads[0].is_alive() and threads[0] is not threading.current_thread()
        assert thread_running(server.get_event_loop()) is threads[0]
        assert sys.getswitchinterval() == pytest.approx(SWITCH_INTERVAL_S)
    finally:
        server.stop()


def test_a_server_whose_loop_runs_on_a_thread_started_before_fails_loudly():
    early = _LoopServer()  # its thread exists before the "start"
    with pytest.raises(ViserThreadNotFoundError, match=r"started 0: none.*app/ui/viser_thread"):
        start_server_and_find_threads(lambda: early)
    assert early.stopped


def test_a_server_that_starts_two_threads_fails_loudly():
    extra = threading.Event()

    def start() -> _LoopServer:
        server = _LoopServer()
        threading.Thread(target=extra.wait, name="extra", daemon=True).start()
        return server

    try:
        version = re.escape(viser.__version__)
        with pytest.raises(ViserThreadNotFoundError, match=rf"viser {version} .*started 2"):
            start_server_and_find_threads(start)
    finally:
        extra.set()


def test_a_loop_that_does_not_answer_or_is_closed_is_no_thread(monkeypatch):
    monkeypatch.setattr(viser_thread, "LOOP_ANSWER_TIMEOUT_S", 0.05)
    idle = asyncio.new_event_loop()  # never run
    assert thread_running(idle) is None
    idle.close()
    assert thread_running(idle) is None
