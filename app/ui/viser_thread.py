"""viser's event-loop thread, found as its server starts, and the GIL switch interval it needs.

Why the switch interval: viser serialises and writes every message on its event loop, in
Python, holding the GIL for long stretches while a scene is sent. CPython hands the GIL to a
waiting thread only every ``sys.getswitchinterval()`` (5 ms by default), so the designer's
60 Hz playback thread would wake up to 5 ms late. ``start_server_and_find_threads`` sets it to
``SWITCH_INTERVAL_S`` (0.5 ms) for the whole process (CPython has no per-thread setting).

Why the thread: the designer asks for real-time scheduling for the thread that puts each pose on
the wire, and viser has no public handle to it. Its ``WebsockServer.start()`` starts one thread
of its own that runs the event loop (``ViserServer.get_event_loop()``): the thread is the one
that appears in ``threading.enumerate()`` while the server starts, confirmed by running a call
on that loop. If a viser upgrade starts no thread, more than one, or runs its loop elsewhere,
the server is stopped and ``ViserThreadNotFoundError`` raised: the designer fails loudly
instead of giving real-time priority to the wrong thread (``tests/unit/ui/test_viser_thread.py``).
"""

from __future__ import annotations

import asyncio
import sys
import threading
from collections.abc import Callable
from typing import Protocol, TypeVar

import viser

from app.core.errors import TrotterError

SWITCH_INTERVAL_S = 0.0005
LOOP_ANSWER_TIMEOUT_S = 5.0


class ViserThreadNotFoundError(TrotterError, RuntimeError):
    """viser did not start exactly one thread of its own running its event loop."""


class _Server(Protocol):
    def get_event_loop(self) -> asyncio.AbstractEventLoop: ...

    def stop(self) -> None: ...


ServerT = TypeVar("ServerT", bound=_Server)


def thread_running(loop: asyncio.AbstractEventLoop) -> threading.Thread | None:
    """The thread that runs ``loop``, asked on the loop itself; None if it does not answer."""
    answered = threading.Event()
    found: list[threading.Thread] = []

    def report() -> None:
        found.append(threading.current_thread())
        answered.set()

    try:
        loop.call_soon_threadsafe(report)
    except RuntimeError:  # the loop is closed
        return None
    answered.wait(LOOP_ANSWER_TIMEOUT_S)
    return found[0] if found else None


def start_server_and_find_threads(
    start: Callable[[], ServerT],
) -> tuple[ServerT, list[threading.Thread]]:
    """``start()`` (which builds a ``viser.ViserServer``) with the switch interval set, and the
    one thread viser started for its event loop, in a list.

    Raises ``ViserThreadNotFoundError`` (after stopping the server) if viser started no thread,
    more than one, or not one that runs its event loop.
    """
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    before = set(threading.enumerate())
    server = start()
    started = [thread for thread in threading.enumerate() if thread not in before]
    loop_thread = thread_running(server.get_event_loop())
    if loop_thread is None or started != [loop_thread]:
        server.stop()
        names = ", ".join(thread.name for thread in started) or "none"
        raise ViserThreadNotFoundError(
            f"viser {viser.__version__} did not start one thread of its own for its event loop "
            f"(it started {len(started)}: {names}; its loop runs on "
            f"{'no thread that answers' if loop_thread is None else loop_thread.name}): this "
            "viser version is not supported (see app/ui/viser_thread.py)"
        )
    return server, started
