"""Physics check panel benchmark: what the simulated robot and a background run cost the
designer's 60 Hz playback, one browser connected.

Run with: uv run pytest tests/bench --bench -s -k physics_panel

Figures, each against the baseline measured in the same run:
- the cost of one ``PhysicsPanel.on_tick`` with the simulated robot shown, next to the
  designer's own redraw of the kinematic robot (``Designer._draw_pose``);
- playback rate and jitter with the simulated robot hidden (baseline), shown, and shown while
  physics checks run back to back in the background (target: p99 jitter < 5 ms, >= 30 Hz);
- slider-to-scene latency while physics checks run, next to none running (target: p95 < 20 ms).

Physics checks run back to back here, a worst case. Each runs in a child process
(``app.physics.job``), so what it takes from the designer is CPU time, not the GIL; on a 2-core
machine that other work also wants, the figures move with the machine's load (the designer
benchmark's do too).
"""

from __future__ import annotations

import threading
import time

import numpy as np

from app.runtime.session import Session
from app.ui.scene import loop_cycles
from tests.bench.designer_probe import interval_stats, slider_latency
from tests.bench.report import percentile_ms, report
from tests.support.browser_helpers import open_designer, running_designer, wait_until

WINDOW_S = 8.0
CALLS = 2000
SLIDER_MOVES = 100
BACKGROUND_CYCLES = 20


def _playback_window(designer, seconds: float) -> tuple[float, float, float]:
    designer.tick_times_s.clear()
    time.sleep(seconds)
    return interval_stats(np.array(designer.tick_times_s))


class _BackToBack:
    """Physics checks of BACKGROUND_CYCLES cycles, one after another, from a helper thread."""

    def __init__(self, panel) -> None:
        self.panel = panel
        self.runs = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self) -> None:
        while not self._stop.is_set():
            self.panel.controls.cycles.value = BACKGROUND_CYCLES
            job = self.panel.run()
            assert job is not None
            job.wait(60)
            self.runs += job.result is not None

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(60)


def test_physics_panel_cost_to_playback(chromium):
    session = Session()
    with running_designer(session) as designer:
        panel = designer.physics
        page = open_designer(chromium, designer)
        page.wait_for_timeout(2000)

        panel.controls.cycles.value = 4
        job = panel.run()
        assert job is not None and job.wait(60) and panel.result is not None
        page.get_by_text("Show the simulated robot").click()
        wait_until(lambda: panel.ghost is not None and panel.ghost.frame.visible, 20, "ghost")
        panel.controls.show_robot.value = False
        panel._on_show_robot()
        page.wait_for_timeout(1000)

        base_rate, base_p50, base_p99 = _playback_window(designer, WINDOW_S)
        base_latency = slider_latency(designer, page, SLIDER_MOVES, timeout_s=30)
        panel.controls.show_robot.value = True
        panel._on_show_robot()
        ghost_rate, ghost_p50, ghost_p99 = _playback_window(designer, WINDOW_S)

        background = _BackToBack(panel)
        background.start()
        busy_rate, busy_p50, busy_p99 = _playback_window(designer, WINDOW_S)

        latency = slider_latency(
            designer, page, SLIDER_MOVES, timeout_s=30
        )  # while the physics checks go on
        background.stop()
        runs = background.runs

        # Per call, the playback thread stopped: the ghost's tick against the designer's redraw.
        designer.set_playing(False)
        designer._stop.set()
        designer._thread.join()
        params = designer._shown_params
        loop_s = loop_cycles(params) * params.period_s
        times = (np.arange(CALLS) * (1.0 / 60.0)) % loop_s
        ghost_cost, draw_cost = [], []
        for t_s in times:
            started = time.perf_counter()
            panel.on_tick(float(t_s), loop_s)
            ghost_cost.append(time.perf_counter() - started)
            started = time.perf_counter()
            designer._draw_pose()
            draw_cost.append(time.perf_counter() - started)
            designer.server.flush()
        page.close()

    report(
        "physics_panel",
        [
            ("on_tick, simulated robot shown, p50", percentile_ms(ghost_cost, 50), "ms", ""),
            ("on_tick, simulated robot shown, p99", percentile_ms(ghost_cost, 99), "ms", ""),
            ("baseline: kinematic robot redraw p50", percentile_ms(draw_cost, 50), "ms", ""),
            ("baseline: kinematic robot redraw p99", percentile_ms(draw_cost, 99), "ms", ""),
            ("playback rate, simulated robot hidden", base_rate, "Hz", "baseline"),
            ("playback jitter p50, simulated robot hidden", base_p50, "ms", "baseline"),
            ("playback jitter p99, simulated robot hidden", base_p99, "ms", "baseline"),
            ("playback rate, simulated robot shown", ghost_rate, "Hz", "target >= 30"),
            ("playback jitter p50, simulated robot shown", ghost_p50, "ms", ""),
            ("playback jitter p99, simulated robot shown", ghost_p99, "ms", "target < 5 ms"),
            ("playback rate, shown + physics running", busy_rate, "Hz", "target >= 30"),
            ("playback jitter p50, shown + physics running", busy_p50, "ms", ""),
            ("playback jitter p99, shown + physics running", busy_p99, "ms", "target < 5 ms"),
            (
                "slider to scene p95, no physics running",
                percentile_ms(base_latency, 95),
                "ms",
                "baseline",
            ),
            ("slider to scene p95, physics running", percentile_ms(latency, 95), "ms", "< 20 ms"),
            ("background physics checks completed", runs, "", f"{BACKGROUND_CYCLES} cycles each"),
        ],
    )
    assert ghost_rate >= 30.0 and busy_rate >= 30.0
    assert ghost_p99 < 5.0
    assert busy_p99 < 5.0
    assert percentile_ms(latency, 95) < 20.0
