"""Designer benchmark: slider-to-scene latency and playback rate/jitter, one browser connected.

Run with: uv run pytest tests/bench --bench -s -k designer_latency

Playback jitter is measured twice per tick: when the tick hands the robot's new pose to viser
(the figure the target is judged on) and when viser's websocket write carrying it completes.
Baselines in the same run: the same designer with its timing threads at normal priority, and
the same redraw paced by a plain ``sleep`` after each frame.
"""

from __future__ import annotations

import time

import numpy as np

from app.runtime.session import Session
from app.ui.designer import PLAYBACK_HZ
from tests.bench.designer_probe import (
    demote_to_normal_priority,
    interval_stats,
    slider_latency,
    websocket_send_times,
    wire_stats,
)
from tests.bench.report import percentile_ms, report
from tests.support.browser_helpers import open_designer, running_designer

SLIDER_MOVES = 200
PLAYBACK_SECONDS = 10.0


def _playback_window(designer, sends: list[float]) -> tuple[tuple[float, float, float], dict]:
    designer.tick_times_s.clear()
    sends.clear()
    time.sleep(PLAYBACK_SECONDS)
    ticks = np.array(designer.tick_times_s)
    return interval_stats(ticks), wire_stats(ticks, np.array(sends))


def test_designer_latency_and_playback(chromium):
    session = Session()
    with websocket_send_times() as sends, running_designer(session) as designer:
        granted = designer.realtime
        page = open_designer(chromium, designer)
        page.wait_for_timeout(2000)

        # Slider to scene: each arrow key is one slider update the server receives.
        latency = slider_latency(designer, page, SLIDER_MOVES, timeout_s=20)

        # Playback rate and jitter while the browser watches, as shipped.
        (rate, jitter_p50, jitter_p99), wire = _playback_window(designer, sends)

        # Baseline 1: the same designer with its timing threads at normal priority.
        demote_to_normal_priority(designer)
        (normal_rate, _, normal_p99), normal_wire = _playback_window(designer, sends)

        # Baseline 2: the same redraw paced by a plain sleep after each frame.
        designer.set_playing(False)
        designer._stop.set()
        designer._thread.join()
        naive = []
        end = time.monotonic() + PLAYBACK_SECONDS / 2
        while time.monotonic() < end:
            designer._draw_pose()
            designer.server.flush()
            naive.append(time.monotonic())
            time.sleep(1.0 / PLAYBACK_HZ)
        naive_rate, _, naive_p99 = interval_stats(np.array(naive))
        page.close()

    priority = "real-time" if granted else "real-time REFUSED, normal"
    report(
        "designer",
        [
            ("slider to scene p50", percentile_ms(latency, 50), "ms", ""),
            ("slider to scene p95", percentile_ms(latency, 95), "ms", "target < 20 ms"),
            ("slider updates measured", len(latency), "", ""),
            (f"playback rate ({priority})", rate, "Hz", "target >= 30 (aim 60)"),
            ("playback jitter p50", jitter_p50, "ms", ""),
            ("playback jitter p99", jitter_p99, "ms", "target < 5 ms"),
            ("pose on the wire: latency p50", wire["latency_p50"], "ms", "tick to write done"),
            ("pose on the wire: latency p99", wire["latency_p99"], "ms", ""),
            ("pose on the wire: jitter p99", wire["jitter_p99"], "ms", ""),
            ("baseline normal priority: rate", normal_rate, "Hz", "same designer"),
            ("baseline normal priority: jitter p99", normal_p99, "ms", ""),
            ("baseline normal priority: wire jitter p99", normal_wire["jitter_p99"], "ms", ""),
            ("baseline sleep-paced rate", naive_rate, "Hz", "same redraw, sleep(1/60)"),
            ("baseline sleep-paced jitter p99", naive_p99, "ms", ""),
        ],
    )
    assert percentile_ms(latency, 95) < 20.0
    assert rate >= 30.0
    assert jitter_p99 < 5.0
