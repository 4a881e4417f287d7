"""How long tests wait for a state, and the one loop that waits for it.

The limits are for a machine half as fast as a loaded two-core one (Chromium renders WebGL in
software, ``import viser`` takes ~2 s): reaching one means the state never came, not that the
machine was slow. A test waits on the state it needs, never a fixed time.
"""

from __future__ import annotations

import time
from collections.abc import Callable

PAGE_TIMEOUT_MS = 180_000  # every Playwright wait: a page loading, a label appearing
STATE_TIMEOUT_S = 180.0  # every wait_until


def wait_until(
    predicate: Callable[[], bool], timeout_s: float = STATE_TIMEOUT_S, what: str = ""
) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what or predicate}")
