"""Measurements of a running designer shared by the designer and physics-panel benchmarks."""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator

import numpy as np
import websockets.asyncio.server

from app.core.realtime import is_realtime
from app.ui.designer import PLAYBACK_HZ
from tests.bench.report import percentile_ms
from tests.support.browser_helpers import slider_thumb, wait_until


def interval_stats(times_s: np.ndarray) -> tuple[float, float, float]:
    """Rate (Hz) and jitter p50 / p99 (ms) of update times against the playback period."""
    intervals = np.diff(times_s)
    rate = (len(times_s) - 1) / (times_s[-1] - times_s[0])
    jitter = np.abs(intervals - 1.0 / PLAYBACK_HZ)
    return float(rate), percentile_ms(jitter, 50), percentile_ms(jitter, 99)


def slider_latency(designer, page, moves: int, timeout_s: float) -> np.ndarray:
    """Slider to scene (s): each arrow key on the stride slider is one update the server gets."""
    thumb = slider_thumb(page, "Stride (cm)")
    thumb.focus()
    designer.slider_latency_s.clear()
    for k in range(moves):
        thumb.press("ArrowRight" if k % 2 == 0 else "ArrowLeft")
        page.wait_for_timeout(30)
    wait_until(lambda: len(designer.slider_latency_s) >= moves * 0.9, timeout_s, "updates")
    return np.array(designer.slider_latency_s)


@contextlib.contextmanager
def websocket_send_times() -> Iterator[list[float]]:
    """Record ``time.monotonic()`` as each websocket message viser sends has been written.

    Wraps the real ``ServerConnection.send`` (nothing is replaced): the bytes still go to the
    browser, and the list says when.
    """
    times: list[float] = []
    original = websockets.asyncio.server.ServerConnection.send

    async def timed_send(self, message, *args, **kwargs):
        result = await original(self, message, *args, **kwargs)
        times.append(time.monotonic())
        return result

    websockets.asyncio.server.ServerConnection.send = timed_send
    try:
        yield times
    finally:
        websockets.asyncio.server.ServerConnection.send = original


def wire_stats(tick_times_s: np.ndarray, send_times_s: np.ndarray) -> dict[str, float]:
    """For each playback tick, the first websocket write after it carries that tick's pose:
    tick-to-wire latency p50 / p99 and the jitter of those writes (ms)."""
    sends = np.sort(send_times_s)
    index = np.searchsorted(sends, tick_times_s)
    first = sends[index[index < len(sends)]]
    latency = first - tick_times_s[: len(first)]
    _, jitter_p50, jitter_p99 = interval_stats(first)
    return {
        "latency_p50": percentile_ms(latency, 50),
        "latency_p99": percentile_ms(latency, 99),
        "jitter_p50": jitter_p50,
        "jitter_p99": jitter_p99,
    }


def demote_to_normal_priority(designer) -> None:
    """Put the designer's timing threads back under normal scheduling (for a baseline)."""
    for thread in threading.enumerate():
        if is_realtime(thread.native_id):
            os.sched_setscheduler(thread.native_id, os.SCHED_OTHER, os.sched_param(0))
    designer.realtime_threads = {name: False for name in designer.realtime_threads}
