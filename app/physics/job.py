"""A physics check in the background, in its own process.

``simulate`` is MuJoCo stepping under a Python control loop: it keeps a core busy and holds the
GIL most of the time. Run in a thread of the designer, it would share that GIL with the 60 Hz
playback and the slider callbacks, and a busy machine could deschedule it while it holds the
lock. So ``start_simulation`` runs it in a child process instead, started from a fork server
that has already imported MuJoCo (``spawn`` where there is no fork server), and a small reader
thread in the caller turns the child's messages into the job's progress and result.

Child to parent, over a one-way pipe: ``("progress", fraction)`` and ``("warning", text)`` (what
MuJoCo warned, logged again in the parent) any number of times, then one of
``("result", PhysicsResult)``, ``("cancelled",)`` or ``("error", exception)``. The cancel flag
is a ``multiprocessing.Event`` the run checks between samples.
"""

from __future__ import annotations

import logging
import multiprocessing
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from multiprocessing.synchronize import Event
from typing import TYPE_CHECKING

from app.core.errors import TrotterError
from app.physics.mujoco_log import LOGGER as MUJOCO_LOGGER
from app.physics.result import PhysicsResult
from app.physics.settings import SimulationSettings
from app.planning.gait import GaitPlan

if TYPE_CHECKING:  # ForkServerContext does not exist on Windows
    from multiprocessing.context import ForkServerContext, SpawnContext

    from app.physics.run import ProgressCallback

# MuJoCo (``app.physics.run``) is imported by the fork server and the child, not by the caller.
# So is yourdfpy (it brings trimesh): the model builder reads the URDF with it, and importing it
# in each child cost every physics check and every tuner worker 2.4 s of CPU before it began.

_CONTEXT: ForkServerContext | SpawnContext
if "forkserver" in multiprocessing.get_all_start_methods():
    _START_METHOD = "forkserver"
    _CONTEXT = multiprocessing.get_context("forkserver")
    _CONTEXT.set_forkserver_preload(["app.physics.job", "app.physics.run", "yourdfpy"])
else:
    _START_METHOD = "spawn"
    _CONTEXT = multiprocessing.get_context("spawn")


class PhysicsProcessError(TrotterError, RuntimeError):
    """The physics process ended without a result (killed, or crashed inside MuJoCo)."""


class _SendWarnings(logging.Handler):
    def __init__(self, pipe: Connection) -> None:
        super().__init__(logging.WARNING)
        self.pipe = pipe

    def emit(self, record: logging.LogRecord) -> None:
        self.pipe.send(("warning", record.getMessage()))


def _child(plan: GaitPlan, settings: SimulationSettings, pipe: Connection, cancel: Event) -> None:
    from app.physics.run import SimulationCancelledError, simulate

    # MuJoCo's warnings go to the parent's log, not to this process's stderr.
    MUJOCO_LOGGER.addHandler(_SendWarnings(pipe))
    MUJOCO_LOGGER.propagate = False

    def report(fraction: float) -> None:
        pipe.send(("progress", fraction))

    try:
        result = simulate(plan, settings, progress=report, cancel=cancel)
    except SimulationCancelledError:
        pipe.send(("cancelled",))
    except Exception as exc:  # handed to the parent through job.error
        try:
            pipe.send(("error", exc))
        except Exception:  # an exception that cannot be pickled: send its text
            pipe.send(("error", RuntimeError(f"{type(exc).__name__}: {exc}")))
    else:
        pipe.send(("result", result))
    finally:
        pipe.close()


class SimulationJob:
    """A physics check running in a child process; see ``start_simulation``."""

    def __init__(
        self,
        plan: GaitPlan,
        settings: SimulationSettings | None,
        on_progress: ProgressCallback | None,
        on_done: Callable[[SimulationJob], None] | None,
    ) -> None:
        self.plan = plan
        self.settings = settings or SimulationSettings()
        self.progress = 0.0
        self.warnings: list[str] = []  # what MuJoCo warned during the run
        self.result: PhysicsResult | None = None
        self.error: BaseException | None = None
        self.cancelled = False
        self._on_progress = on_progress
        self._on_done = on_done
        self._cancel = _CONTEXT.Event()
        self._pipe, child_end = _CONTEXT.Pipe(duplex=False)
        self._process = _CONTEXT.Process(
            target=_child,
            args=(plan, self.settings, child_end, self._cancel),
            name="trotter-physics",
            daemon=True,
        )
        self._child_end = child_end
        self._reader = threading.Thread(target=self._read, name="trotter-physics", daemon=True)

    def start(self) -> SimulationJob:
        try:
            self._process.start()
        except Exception as exc:  # no fork server, or the plan would not pickle
            self.error = PhysicsProcessError(f"could not start the physics process: {exc}")
        self._child_end.close()  # the child holds its own copy: EOF here when it exits
        self._reader.start()  # on_done runs from it in every case
        return self

    def _read(self) -> None:
        failure = None
        try:
            if self.error is None:  # else the process never started
                failure = self._receive()
        finally:
            self._pipe.close()
            if self._process.pid is not None:
                if failure is not None:
                    self._process.kill()  # no use for whatever else it has to say
                self._process.join()
            if failure is not None:
                self.error = PhysicsProcessError(f"{failure} (exit code {self._process.exitcode})")
            if self._on_done is not None:
                self._on_done(self)

    def _receive(self) -> str | None:
        """Follow the child's messages to its last; the reason if it gave none."""
        while True:
            try:
                message = self._pipe.recv()
            except (EOFError, OSError):
                return "the physics process ended without a result"
            except Exception as exc:  # an answer that would not unpickle
                return f"could not read the physics process's answer ({exc})"
            kind = message[0]
            if kind == "progress":
                self.progress = message[1]
                if self._on_progress is not None:
                    self._on_progress(message[1])
            elif kind == "warning":
                self.warnings.append(message[1])
                MUJOCO_LOGGER.warning(message[1])
            elif kind == "result":
                self.result = message[1]
                return None
            elif kind == "cancelled":
                self.cancelled = True
                return None
            else:
                self.error = message[1]
                return None

    def cancel(self) -> None:
        """Ask the run to stop at its next sample; ``on_done`` still runs (cancelled=True)."""
        self._cancel.set()

    @property
    def done(self) -> bool:
        return self._reader.ident is not None and not self._reader.is_alive()

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until the run ends; True if it has."""
        self._reader.join(timeout_s)
        return not self._reader.is_alive()

    @property
    def pid(self) -> int | None:
        """The child process's id (None before ``start``)."""
        return self._process.pid

    def kill(self) -> None:
        """End the process at once (shutdown); ``on_done`` runs with a PhysicsProcessError."""
        if self._process.is_alive():
            self._process.kill()


def start_simulation(
    plan: GaitPlan,
    settings: SimulationSettings | None = None,
    *,
    on_progress: ProgressCallback | None = None,
    on_done: Callable[[SimulationJob], None] | None = None,
) -> SimulationJob:
    """Start ``simulate(plan, settings)`` in a child process and return its job at once.

    ``on_progress(fraction)`` and ``on_done(job)`` are called from the job's reader thread.
    After ``on_done``: ``job.result`` (a ``PhysicsResult``), or ``job.cancelled``, or
    ``job.error`` (e.g. ``InfeasiblePlanError``, or ``PhysicsProcessError`` if the process died).
    """
    return SimulationJob(plan, settings, on_progress, on_done).start()


def process_context() -> ForkServerContext | SpawnContext:
    """The multiprocessing context physics runs use: the MuJoCo-loaded fork server (or spawn).

    Other background work that runs the physics (the tuner's evaluations) starts its child
    processes from it too, so they share the fork server and start just as quickly.
    """
    return _CONTEXT


def warm_up() -> None:
    """Start the fork server (it imports MuJoCo once) so the first check starts quickly."""
    if _START_METHOD == "forkserver":
        from multiprocessing import forkserver

        forkserver.ensure_running()
