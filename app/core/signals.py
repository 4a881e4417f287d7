"""SIGTERM as an event that the main thread waits on, never an exception raised into library code.

A handler that raises lands wherever the main thread happens to be, and a library that catches
BaseException there (trimesh's optional imports do) swallows it: ``trotter serve`` then ran on
for good. Here the handler only notes the signal and writes a byte to a pipe; a watcher thread
then sets an event (``wait``) and runs, at once, the actions registered with ``on_sigterm`` (an
upload's emergency stop). The command itself stops at its next checkpoint
(``app.cli.common.raise_if_interrupted``). The handler takes no lock, so a signal landing
anywhere cannot deadlock, and a second SIGTERM (``timeout`` signals the whole group) changes
nothing.

``watch()`` is called first thing by ``python -m app`` and the ``trotter`` script, before the
heavy imports; a SIGTERM while they load (nothing has started yet) ends the process at once,
as the command would have ended (``app.__main__``). Ctrl-C is left as it is.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Callable, Iterator
from types import FrameType

Action = Callable[[], object]


class _Watch:
    def __init__(self) -> None:
        self.signum: int | None = None  # set by the handler: a plain assignment, no lock
        self.event = threading.Event()
        self.actions: list[Action] = []
        self.lock = threading.Lock()  # guards actions; never taken by the handler
        self.read_fd, self.write_fd = os.pipe()
        os.set_blocking(self.write_fd, False)
        self.previous: signal._HANDLER = None
        self.installed = False
        # Run (and expected to end the process) on a SIGTERM before the command has started.
        self.before_start: Action | None = None
        threading.Thread(target=self._watch, name="trotter-sigterm", daemon=True).start()

    def handler(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum
        with contextlib.suppress(OSError):  # a full pipe: the watcher is woken already
            os.write(self.write_fd, b"T")

    def _watch(self) -> None:
        while os.read(self.read_fd, 64):
            if self.signum is None:  # forgotten meanwhile
                continue
            if self.before_start is not None:
                self.before_start()
            self.event.set()
            with self.lock:
                actions = list(self.actions)
            for action in actions:
                with contextlib.suppress(Exception):  # one failing stop must not skip the rest
                    action()


_watch: _Watch | None = None
_setup = threading.Lock()


def _state() -> _Watch:
    global _watch
    with _setup:
        if _watch is None:
            _watch = _Watch()
        return _watch


def watch(before_start: Action | None = None) -> bool:
    """Catch SIGTERM from now on (main thread only); False if not the main thread or already
    watching. Whoever got True calls ``unwatch`` when done.

    ``before_start``: what a SIGTERM does until ``started()`` is called (Python is still
    loading the command, nothing has started that could be stopped): it ends the process."""
    state = _state()
    if before_start is not None:
        state.before_start = before_start
    if state.installed:
        return False
    try:
        state.previous = signal.signal(signal.SIGTERM, state.handler)
    except ValueError:  # not the main thread
        return False
    state.installed = True
    return True


def started() -> None:
    """The command runs: from now on a SIGTERM is its to handle (``before_start`` is dropped)."""
    _state().before_start = None


def unwatch() -> None:
    """Give SIGTERM back its previous handler and forget any received (for a next command run
    in the same process, as tests do)."""
    state = _state()
    if state.installed:
        signal.signal(signal.SIGTERM, state.previous)
        state.installed = False
    state.signum = None
    state.event.clear()


def received() -> int | None:
    """The signal number once SIGTERM has come, else None."""
    return _state().signum


def wait(timeout_s: float | None = None) -> bool:
    """Block until SIGTERM comes (or ``timeout_s`` passes); whether it came. A Ctrl-C still
    interrupts the wait."""
    return _state().event.wait(timeout_s)


@contextlib.contextmanager
def on_sigterm(action: Action) -> Iterator[None]:
    """While inside, a SIGTERM runs ``action`` at once in the watcher thread (and at entry if
    one came already). ``action`` must be safe from any thread: an emergency stop."""
    state = _state()
    with state.lock:
        state.actions.append(action)
    try:
        if state.signum is not None:
            action()
        yield
    finally:
        with state.lock:
            state.actions.remove(action)
