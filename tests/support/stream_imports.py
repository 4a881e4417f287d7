"""A guard for the rule "once a stream's first frame is out, nothing in the process imports".

An import holds the GIL for its whole length (tqdm and numpy.ma took 0.2 s), so the stream
thread cannot send. ``StreamImports`` wraps the backends' ``write`` and the stream thread's
run: after the first frame of each stream it notes ``sys.modules``, and at every later frame
and at the end of the stream it notes any module that has appeared since.

In the test's own process: ``with StreamImports() as guard: ...`` then ``guard.check()``.
In a child (a ``trotter`` command): ``python -c "from tests.support.stream_imports import main;
main()" ARGS...`` runs ``trotter ARGS`` with the guard and writes its record as JSON to the file the
``TROTTER_STREAM_IMPORTS`` variable names, at exit; ``read_report`` reads it back.
"""

from __future__ import annotations

import atexit
import json
import os
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.servo import backends, streamer

REPORT_ENV = "TROTTER_STREAM_IMPORTS"
STREAM_THREAD = "trotter-servo-stream"  # app.servo.streamer names its thread so
# The child's own command line: `python -c CODE ARGS...`.
CHILD = [sys.executable, "-c", "from tests.support.stream_imports import main; main()"]


@dataclass
class Stream:
    frames: int = 0
    modules_at_first_frame: frozenset[str] = frozenset()
    imported: set[str] = field(default_factory=set)

    def note(self) -> None:
        if len(sys.modules) != len(self.modules_at_first_frame):
            self.imported |= set(sys.modules) - self.modules_at_first_frame


class StreamImports:
    """See the module docstring."""

    def __init__(self) -> None:
        self.streams: dict[threading.Thread, Stream] = {}
        self._undo: list[tuple[type, str, Any]] = []

    def __enter__(self) -> StreamImports:
        for cls in (backends.SerialBackend, backends.SimBackend):
            self._wrap_write(cls)
        original_run = streamer.Streamer._run

        def run(streamer_self: streamer.Streamer, *args: Any) -> None:
            try:
                original_run(streamer_self, *args)
            finally:
                stream = self.streams.get(threading.current_thread())
                if stream is not None:
                    stream.note()

        self._undo.append((streamer.Streamer, "_run", original_run))
        streamer.Streamer._run = run  # type: ignore[method-assign]
        return self

    def _wrap_write(self, cls: type) -> None:
        original = cls.write

        def write(backend: object, data: bytes) -> None:
            original(backend, data)
            thread = threading.current_thread()
            if thread.name != STREAM_THREAD:
                return
            stream = self.streams.get(thread)
            if stream is None:
                self.streams[thread] = Stream(1, frozenset(sys.modules))
                return
            stream.frames += 1
            stream.note()

        self._undo.append((cls, "write", original))
        cls.write = write  # type: ignore[attr-defined]

    def __exit__(self, *exc: object) -> None:
        for cls, name, original in reversed(self._undo):
            setattr(cls, name, original)
        self._undo.clear()

    def report(self) -> list[dict]:
        return [
            {"frames": stream.frames, "imported": sorted(stream.imported)}
            for stream in self.streams.values()
        ]

    def check(self, streams: int = 1) -> None:
        check_report(self.report(), streams)


def check_report(report: list[dict], streams: int = 1) -> None:
    """At least ``streams`` streams sent frames, and none imported a module after its first."""
    assert len(report) >= streams, report
    assert all(stream["frames"] > 1 for stream in report), report
    imported = [stream["imported"] for stream in report if stream["imported"]]
    assert not imported, f"imported while streaming, after the first frame: {imported}"


def read_report(path: Path) -> list[dict]:
    return json.loads(path.read_text())


def main() -> None:
    """``trotter`` with the guard (the child's entry point; see the module docstring)."""
    guard = StreamImports().__enter__()
    target = Path(os.environ[REPORT_ENV])
    atexit.register(lambda: target.write_text(json.dumps(guard.report())))
    from app.__main__ import main as trotter

    sys.argv = ["trotter", *sys.argv[1:]]
    raise SystemExit(trotter())
