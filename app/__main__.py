"""``python -m app`` and the ``trotter`` script: SIGTERM is watched before anything heavy loads
(``app.core.signals``), then the command line runs."""

import os
import signal
import sys

from app.core import signals

# The commands other than serve, the default (app.cli's parser; tests/unit/cli/test_help.py checks).
NOT_SERVE = ("plan", "simulate", "ports", "upload", "export", "drive", "robot", "tune")


def _stop_before_start() -> None:
    """A SIGTERM while Python still loads the command (a second on a small machine; nothing has
    started): end at once, with the line and the code the command gives on SIGTERM."""
    argv = sys.argv[1:]
    command = argv[0] if argv and argv[0] in NOT_SERVE else "serve"
    if command == "serve":
        os.write(sys.stdout.fileno(), b"stopping\n")
        os._exit(0)
    os.write(sys.stderr.fileno(), f"trotter {command}: stopped by SIGTERM\n".encode())
    os._exit(128 + signal.SIGTERM)


def main() -> int:
    signals.watch(before_start=_stop_before_start)
    from app.cli import main as run_command

    return run_command()


if __name__ == "__main__":
    raise SystemExit(main())
