"""Evaluations in worker processes, started from the physics check's MuJoCo-loaded fork server.

Each worker thread of a tuning owns one ``WorkerProcess``: a child process
(``app.physics.job.process_context``) that evaluates one trial after another, so no trial's
simulation ever holds the GIL of the process that drives the tuning (the designer, the API
server). A worker that dies (killed, crashed inside MuJoCo), hangs past the trial's time limit
or sends an answer that will not unpickle is killed and replaced by a fresh one for the next
trial: it costs that trial and nothing else. An evaluation that raises costs its trial too,
but the worker lives on.

Parent to child, over a two-way pipe: ``("evaluate", function, candidate)``; child to parent:
``("progress", fraction)`` any number of times, then ``("result", Evaluation)`` or
``("error", text)``. The child ignores Ctrl-C: the terminal sends it to the whole process group,
and it is the parent that decides what stops.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess

import mujoco

from app.core.errors import TrotterError
from app.physics.job import process_context
from app.tuning.evaluate import Candidate, EvaluateFn, Evaluation

_POLL_S = 0.1
_REPORT_INTERVAL_S = 0.1


class WorkerError(TrotterError, RuntimeError):
    """The evaluation gave no result: the process died, timed out, or the evaluation raised."""


class EvaluationCancelledError(TrotterError):
    """The caller cancelled the evaluation (the tuning is stopping); the worker is killed."""


def _serve(pipe: Connection) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # MuJoCo's default handler writes MUJOCO_LOG.TXT in the working folder; instability is
    # reported as the run's error instead.
    mujoco.set_mju_user_warning(lambda message: None)

    last_sent = 0.0

    def report(fraction: float) -> None:
        # A few reports a second are plenty for a progress bar; each one wakes the parent.
        nonlocal last_sent
        now = time.monotonic()
        if now - last_sent >= _REPORT_INTERVAL_S:
            last_sent = now
            pipe.send(("progress", fraction))

    try:
        while True:
            try:
                _kind, evaluate, candidate = pipe.recv()
            except EOFError:  # the parent closed the pipe: done
                return
            try:
                evaluation = evaluate(candidate, report)
            except (BrokenPipeError, ConnectionResetError):
                raise
            except Exception as exc:
                pipe.send(("error", f"{type(exc).__name__}: {exc}"))
            else:
                pipe.send(("result", evaluation))
    except OSError:  # the parent went away (it is stopping, or was killed): nothing to say
        return


class WorkerProcess:
    """One worker process, started on first use and replaced after a failure."""

    def __init__(self) -> None:
        self._process: BaseProcess | None = None
        self._pipe: Connection | None = None

    @property
    def pid(self) -> int | None:
        return None if self._process is None else self._process.pid

    def _ensure(self) -> tuple[BaseProcess, Connection]:
        if self._process is not None and self._pipe is not None and self._process.is_alive():
            return self._process, self._pipe
        self.close()
        context = process_context()
        ours, theirs = context.Pipe(duplex=True)
        process = context.Process(target=_serve, args=(theirs,), name="trotter-tune", daemon=True)
        try:
            process.start()
        except Exception as exc:  # no fork server
            ours.close()
            raise WorkerError(f"could not start an evaluation process: {exc}") from exc
        finally:
            theirs.close()  # the child holds its own end: EOF here when it exits
        self._process, self._pipe = process, ours
        return process, ours

    def close(self, kill: bool = False) -> None:
        """End the process: at once with ``kill`` (it is busy or broken), else when idle."""
        process, pipe = self._process, self._pipe
        self._process = self._pipe = None
        if process is not None and kill and process.is_alive():
            process.kill()
        if pipe is not None:
            pipe.close()
        if process is not None:
            process.join(0.5)  # EOF on its pipe ends an idle one
            if process.is_alive():
                process.kill()
            process.join()

    def evaluate(
        self,
        evaluate: EvaluateFn,
        candidate: Candidate,
        *,
        cancel: threading.Event,
        timeout_s: float | None = None,
        on_start: Callable[[int], None] | None = None,
        on_progress: Callable[[float], None] | None = None,
        on_wait: Callable[[], None] | None = None,
    ) -> Evaluation:
        """Evaluate in the worker and wait for it (blocking, the GIL released while waiting).

        ``on_start(pid)`` once the candidate is sent; ``on_progress(fraction)`` as it reports;
        ``on_wait()`` about every 0.1 s while waiting (heartbeats). Raises ``WorkerError``, or
        ``EvaluationCancelledError`` once ``cancel`` is set.
        """
        process, pipe = self._ensure()
        healthy = False
        try:
            try:
                pipe.send(("evaluate", evaluate, candidate))
            except Exception as exc:  # a candidate that will not pickle, or a dead worker
                raise WorkerError(f"could not send the candidate to its worker ({exc})") from exc
            if on_start is not None and process.pid is not None:
                on_start(process.pid)
            deadline = None if timeout_s is None else time.monotonic() + timeout_s
            while True:
                if cancel.is_set():
                    raise EvaluationCancelledError("stopped")
                if deadline is not None and time.monotonic() > deadline:
                    raise WorkerError(f"the evaluation took longer than {timeout_s:g} s")
                if not pipe.poll(_POLL_S):
                    if on_wait is not None:
                        on_wait()
                    continue
                try:
                    message = pipe.recv()
                except (EOFError, OSError):
                    process.join(1.0)
                    raise WorkerError(
                        "the evaluation process ended without a result "
                        f"(exit code {process.exitcode})"
                    ) from None
                except Exception as exc:  # a result that would not unpickle
                    raise WorkerError(f"could not read the evaluation's result ({exc})") from exc
                if message[0] == "progress":
                    if on_progress is not None:
                        on_progress(float(message[1]))
                    continue
                healthy = True
                if message[0] == "result":
                    return message[1]
                raise WorkerError(str(message[1]))
        finally:
            if not healthy:
                self.close(kill=True)
