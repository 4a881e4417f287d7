"""The roots of Trotter's exceptions: one ``except`` for each kind of failure.

Every exception class in ``app`` derives from ``TrotterError`` and keeps its builtin base
(``ValueError``, ``RuntimeError``), so ``except ValueError`` still catches what it caught:

- ``UserError``: the user's input is wrong or cannot be done as asked: a CLI flag, a URDF, a
  preset, ``robot.json``, a servo map, an API body, a gait the legs cannot walk, a tuning
  that cannot be set up. Its message is one line, written for the user, and reporting it is
  the whole handling (exit code 2, HTTP 4xx, a notice in the designer). Every ``ValueError``
  subclass of ``app`` is a ``UserError``.
- ``HardwareError``: the servo link failed: a port that cannot be opened or used, a chip that
  does not answer. The input may be fine; the device is not (HTTP 502).
- ``TrotterError`` itself, for the rest: a run cancelled, a physics or worker process that
  died, MuJoCo blowing up, the servo streamer refusing in its state, a viser upgrade that
  moved what the designer hooks.

A new exception class derives from ``UserError`` or ``HardwareError`` when it is one of those,
else from ``TrotterError``; tests/project/test_errors.py checks it.
"""

from __future__ import annotations


class TrotterError(Exception):
    """The root of every exception Trotter defines: ``except TrotterError`` catches ours only."""


class UserError(TrotterError):
    """A mistake in the user's input, or a request that cannot be done as asked; one line."""


class HardwareError(TrotterError):
    """The servo link failed (a port that cannot be opened or used); one line."""
