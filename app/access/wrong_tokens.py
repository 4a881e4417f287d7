"""Wrong tokens counted per client address, so a token cannot be guessed at network speed.

Off loopback (or with ``--token``) every change to the API, the drive websocket and the
designer's websocket needs the server's token. A request that offers a token and gets it wrong
is refused (401) and counted against the address it came from. Once an address has offered
``max_wrong`` wrong tokens within ``window_s``, every token it offers, right or wrong, is
refused (429) until the oldest of those leaves the window: ten guesses a minute, where a
generated token has 192 bits and a given one at least 8 characters. Requests that offer no
token are not counted (a browser opening the lock page), and the emergency stop never asks for
one. The API and the designer of one ``trotter serve`` share one count (``ApiSettings``).
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable

MAX_WRONG = 10
WINDOW_S = 60.0
MAX_ADDRESSES = 10_000  # the oldest are forgotten first


class WrongTokens:
    """The wrong tokens each address offered in the last ``window_s`` (thread-safe)."""

    def __init__(
        self,
        max_wrong: int = MAX_WRONG,
        window_s: float = WINDOW_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.max_wrong = max_wrong
        self.window_s = window_s
        self._clock = clock
        self._wrong: OrderedDict[str, deque[float]] = OrderedDict()
        self._lock = threading.Lock()

    def record(self, address: str) -> None:
        """``address`` offered a wrong token now."""
        now = self._clock()
        with self._lock:
            times = self._recent(address, now)
            times.append(now)
            self._wrong[address] = times
            self._wrong.move_to_end(address)
            while len(self._wrong) > MAX_ADDRESSES:
                self._wrong.popitem(last=False)

    def wait_s(self, address: str) -> float:
        """How long ``address`` must wait before its next token is looked at (0: not at all)."""
        now = self._clock()
        with self._lock:
            times = self._recent(address, now)
            if len(times) < self.max_wrong:
                return 0.0
            return times[-self.max_wrong] + self.window_s - now

    def refusal(self, address: str) -> str | None:
        """The one-line reason to refuse ``address``'s token unseen, or None to look at it."""
        wait = self.wait_s(address)
        if wait <= 0.0:
            return None
        return f"too many wrong tokens from {address}: try again in {math.ceil(wait)} s"

    def _recent(self, address: str, now: float) -> deque[float]:
        times = self._wrong.get(address, deque())
        while times and times[0] <= now - self.window_s:
            times.popleft()
        if not times:
            self._wrong.pop(address, None)
        return times
