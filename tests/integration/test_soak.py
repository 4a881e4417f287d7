"""Soak: 35 s or more of two browsers and an API client sharing one running Trotter.

The designer (viser) and the REST API (uvicorn) run in this process on free loopback ports,
sharing one ``Session``, as ``trotter serve`` runs them. Two headless Chromium pages move
gait sliders now and then (keyboard on a slider thumb: software WebGL on two cores is slow),
while an httpx client changes parameters and connects, uploads to and stops the sim stream.

It passes when:
- the server logged no exception (logging records, thread exceptions, and what viser and
  uvicorn print to stderr), and no API answer was a 5xx;
- the browsers, the designer's controls and ``GET /api/gait`` agree on the final parameters;
- every keyframe the virtual controller decoded lies inside the calibration and is a keyframe
  of a feasible plan the session held (the sim backend records what it decodes, through the
  real SSC-32 encoder and decoder).
"""

from __future__ import annotations

import logging
import random
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import ClassVar

import httpx
import numpy as np
import pytest

import app.servo.controller as controller_module
from app.api import ApiSettings, create_app
from app.api.server import ApiServer
from app.planning.gait import GaitParams, GaitPlan
from app.runtime.session import Session, SessionChange
from app.servo.backends import SimBackend
from app.servo.calibration import ServoMap
from app.servo.protocols import Targets
from app.ui.controls import GAIT_FIELDS
from tests.support.browser_helpers import (
    STATE_TIMEOUT_S,
    free_port,
    open_designer,
    running_designer,
    slider_thumb,
    wait_until,
)

SOAK_S = 35.0  # at least; then on until each party has done its share (a slow machine)
MIN_STREAMS_STARTED, MIN_STREAMS_STOPPED, MIN_API_GAIT_CHANGES = 5, 3, 12
MIN_UI_PRESSES = 2
BROWSER_EVERY_S = 2.0  # pause between slider nudges, alternating between the two pages
PLAYING_S = 14.0  # the robot walks in the pages for this long, then is paused
# Values the API client sets: on the sliders' grids, mostly near the paper's feasible gait.
NEAR_FEASIBLE = {
    "stride_m": (4.0, 14.0),
    "lateral_stride_m": (-3.0, 3.0),
    "yaw_rate_rad_s": (-20.0, 20.0),
    "swing_height_m": (1.0, 4.0),
    "period_s": (0.8, 2.0),
    "duty": (50.0, 75.0),
    "body_height_m": (12.0, 15.0),
    "keyframes": (10, 40),
    "sway": (0.0, 100.0),
    "sway_zmp": (0.0, 100.0),
}
PAPER = GaitParams().model_dump(mode="json")
LABELS = [spec.label for spec in GAIT_FIELDS]
READ_SLIDERS_JS = """(labels) => labels.map((text) => {
  const label = [...document.querySelectorAll("label")].find((l) => l.textContent.trim() === text);
  const root = label && document.getElementById(label.htmlFor);
  const thumb = root && root.querySelector('[role="slider"]');
  return thumb ? parseFloat(thumb.getAttribute("aria-valuenow")) : null;
})"""


class RecordingSimBackend(SimBackend):
    """The real virtual controller, also keeping every move it decodes with the map it used."""

    decoded: ClassVar[list[tuple[ServoMap, dict[int, float]]]] = []

    def _apply(self, command, now: float) -> None:
        super()._apply(command, now)
        if isinstance(command, Targets):
            RecordingSimBackend.decoded.append((self._map, dict(command.pulses_us)))


@dataclass
class ServerLog:
    """Everything the server side reported while the soak ran."""

    records: list[str] = field(default_factory=list)
    thread_errors: list[str] = field(default_factory=list)

    def problems(self, stderr: str) -> list[str]:
        printed = [
            line
            for line in stderr.splitlines()
            if "Traceback" in line or "Exception" in line or "Error" in line
        ]
        return self.records + self.thread_errors + printed


class _Collect(logging.Handler):
    def __init__(self, log: ServerLog) -> None:
        super().__init__(logging.WARNING)
        self.log = log

    def emit(self, record: logging.LogRecord) -> None:
        if record.levelno >= logging.ERROR or record.exc_info:
            self.log.records.append(f"{record.name}: {record.getMessage()}")


@dataclass
class ApiTally:
    codes: Counter = field(default_factory=Counter)
    by_route: Counter = field(default_factory=Counter)
    streams_started: int = 0
    streams_stopped: int = 0
    uploads_refused: int = 0
    gait_changes: int = 0
    server_errors: list[str] = field(default_factory=list)

    @property
    def requests(self) -> int:
        return sum(self.codes.values())


def _grid_value(spec, rng: random.Random, low: float, high: float) -> float:
    """A slider-grid value in [low, high] (display units), as SI."""
    steps = round((high - low) / spec.step)
    shown = low + spec.step * rng.randint(0, steps)
    return round(shown) if spec.field == "keyframes" else spec.to_si(round(shown, 6))


def _random_change(rng: random.Random) -> dict:
    spec = rng.choice(GAIT_FIELDS)
    if rng.random() < 0.15:  # now and then anywhere on the slider: often infeasible
        low, high = spec.minimum, spec.maximum
    else:
        low, high = NEAR_FEASIBLE[spec.field]
    return {spec.field: _grid_value(spec, rng, low, high)}


def _api_did_its_share(tally: ApiTally) -> bool:
    return (
        tally.streams_started >= MIN_STREAMS_STARTED
        and tally.streams_stopped >= MIN_STREAMS_STOPPED
        and tally.gait_changes >= MIN_API_GAIT_CHANGES
    )


def _api_client(url: str, deadline: float, tally: ApiTally, seed: int) -> None:
    """Calls the API until ``deadline`` and until it has done its share (on a slow machine
    later), but never longer than a state wait."""
    rng = random.Random(seed)
    give_up = time.monotonic() + STATE_TIMEOUT_S

    def call(method: str, path: str, **kwargs) -> httpx.Response:
        reply = http.request(method, path, **kwargs)
        tally.codes[reply.status_code] += 1
        tally.by_route[f"{method} {path}"] += 1
        if reply.status_code >= 500:
            tally.server_errors.append(f"{method} {path}: {reply.status_code} {reply.text[:300]}")
        return reply

    with httpx.Client(base_url=url, timeout=10) as http:
        next_gait = next_stream = time.monotonic()
        streaming_until = None
        while time.monotonic() < give_up and (
            time.monotonic() < deadline or not _api_did_its_share(tally)
        ):
            now = time.monotonic()
            if now >= next_gait:
                if call("PATCH", "/api/gait", json=_random_change(rng)).status_code == 200:
                    tally.gait_changes += 1
                next_gait = now + rng.uniform(0.5, 1.2)
            if streaming_until is not None and now >= streaming_until:
                reply = call("POST", "/api/servo-link/stop", json={"relax": rng.random() < 0.3})
                assert reply.json()["streaming"] is False
                tally.streams_stopped += 1
                streaming_until = None
                next_stream = now + rng.uniform(0.5, 2.0)
            elif streaming_until is None and now >= next_stream:
                if rng.random() < 0.3:
                    call("POST", "/api/servo-link/connect", json={"backend": "sim"})
                cycles = rng.choice([None, None, 1, 2, 3])
                reply = call("POST", "/api/servo-link/upload", json={"cycles": cycles})
                if reply.status_code == 200:
                    tally.streams_started += 1
                    streaming_until = now + rng.uniform(2.0, 5.0)
                else:
                    assert reply.status_code == 409, reply.text
                    tally.uploads_refused += 1
                    if rng.random() < 0.6:  # as a user would: back to the paper's gait
                        call("PUT", "/api/gait", json=PAPER)
                        tally.gait_changes += 1
                    next_stream = now + rng.uniform(0.3, 1.0)
            call("GET", "/api/servo-link")
            if rng.random() < 0.1:
                call("GET", rng.choice(["/api/plan", "/api/export/c-header", "/api/calibration"]))
            time.sleep(0.25)
        call("POST", "/api/servo-link/stop", json={})


def stray_frames(
    decoded: list[tuple[ServoMap, dict[int, float]]], plans: list[GaitPlan], servo_map: ServoMap
) -> list[str]:
    """Why each decoded move is not a keyframe of a feasible plan inside the calibration."""
    rows = np.concatenate(
        [servo_map.angles_to_pulses(plan.joint_angles_rad) for plan in plans if plan.feasible]
    )
    reference = servo_map.model_dump()  # (ServoMap's == raises once both cached their columns)
    problems = []
    for k, (used_map, pulses) in enumerate(decoded):
        if used_map.model_dump() != reference:
            problems.append(f"move {k}: decoded through another servo map")
            continue
        sent = np.array([pulses.get(channel, np.nan) for channel in servo_map.channels])
        outside = ~((sent >= servo_map.min_us - 0.5) & (sent <= servo_map.max_us + 0.5))
        if outside.any():
            problems.append(f"move {k}: pulses outside the calibration: {sent[outside]}")
        elif np.abs(rows - sent).max(axis=1).min() > 0.5:  # SSC-32 carries whole µs
            problems.append(f"move {k}: {sent.round().astype(int)} is in no feasible plan")
    return problems


def _read_pages(pages) -> list[list[float | None]]:
    return [page.evaluate(READ_SLIDERS_JS, LABELS) for page in pages]


@pytest.mark.browser
def test_soak_two_browsers_and_an_api_client(chromium, monkeypatch, capfd):
    monkeypatch.setattr(controller_module, "SimBackend", RecordingSimBackend)
    RecordingSimBackend.decoded = []
    log = ServerLog()
    handler = _Collect(log)
    previous_hook = threading.excepthook
    previous_unraisable = sys.unraisablehook

    def thread_hook(args) -> None:
        log.thread_errors.append(
            f"thread {args.thread.name}: {args.exc_type.__name__}: {args.exc_value}"
        )
        previous_hook(args)

    def unraisable_hook(args) -> None:
        log.thread_errors.append(f"unraisable: {args.exc_type.__name__}: {args.exc_value}")
        previous_unraisable(args)

    session = Session()
    plans: list[GaitPlan] = [session.plan]
    plans_lock = threading.Lock()

    def remember(change: SessionChange) -> None:
        with plans_lock:
            plans.append(change.plan)

    session.subscribe(remember)
    servo_map = session.servo.servo_map
    rng = random.Random(5)
    ui_presses = ui_clicks = 0
    with running_designer(session) as designer:
        api = ApiServer(create_app(session, ApiSettings()), "127.0.0.1", free_port())
        api.start()
        loggers = [logging.getLogger(name) for name in ("", "uvicorn", "uvicorn.error",
                   "uvicorn.access", "websockets", "asyncio", "viser")]  # fmt: skip
        for logger in loggers:
            logger.addHandler(handler)
        threading.excepthook, sys.unraisablehook = thread_hook, unraisable_hook
        pages = []
        try:
            designer.set_playing(False)  # the pages load twice as fast while the robot stands
            pages = [open_designer(chromium, designer) for _ in range(2)]
            tally = ApiTally()
            started = time.monotonic()
            deadline = started + SOAK_S
            client = threading.Thread(
                target=_api_client, args=(api.url, deadline, tally, 11), name="soak-api-client"
            )
            client.start()
            # The first part with the robot walking in both pages (slow: software WebGL), the
            # rest paused, each by a click in a page.
            pages[0].get_by_role("button", name="Play", exact=True).click()
            wait_until(lambda: designer.playing, what="playback to start")
            turn = 0
            give_up = started + STATE_TIMEOUT_S
            while time.monotonic() < give_up and (
                time.monotonic() < deadline - 2.0 or ui_presses < MIN_UI_PRESSES
            ):
                if designer.playing and time.monotonic() > started + PLAYING_S:
                    pages[1].get_by_role("button", name="Pause", exact=True).click()
                    wait_until(lambda: not designer.playing, what="playback to pause")
                    ui_clicks += 2
                page = pages[turn % 2]
                thumb = slider_thumb(page, rng.choice(LABELS))
                thumb.focus()
                for _ in range(rng.randint(1, 2)):
                    thumb.press(rng.choice(["ArrowRight", "ArrowLeft"]))
                    ui_presses += 1
                turn += 1
                time.sleep(max(0.0, min(BROWSER_EVERY_S, deadline - 2.0 - time.monotonic())))
            client.join(STATE_TIMEOUT_S)
            assert not client.is_alive(), "the API client did not finish"
            elapsed = time.monotonic() - started

            # Final state: the browsers, the designer's controls and the API agree.
            api_params = httpx.get(f"{api.url}/api/gait").json()
            expected = [spec.to_display(api_params[spec.field]) for spec in GAIT_FIELDS]
            assert api_params == session.params.model_dump(mode="json")
            controls = [designer.gait.sliders[spec.field].value for spec in GAIT_FIELDS]
            assert controls == pytest.approx(expected, abs=1e-6)
            seen: list[list[float | None]] = []

            def both_pages_agree() -> bool:
                seen[:] = _read_pages(pages)
                return all(
                    None not in shown and shown == pytest.approx(expected, abs=1e-6)
                    for shown in seen
                )

            # The pages catch up at their own pace: with the tests in two processes, Chromium
            # shares the cores with another test's browser.
            try:
                wait_until(both_pages_agree, what="both pages to agree")
            except AssertionError:
                raise AssertionError(
                    f"after {STATE_TIMEOUT_S:.0f} s the pages show {seen}, not "
                    f"{dict(zip(LABELS, expected, strict=True))}"
                ) from None
        finally:
            for page in pages:
                page.close()
            for logger in loggers:
                logger.removeHandler(handler)
            threading.excepthook, sys.unraisablehook = previous_hook, previous_unraisable
            session.servo.disconnect()
            api.stop()

    # Nothing infeasible or outside the calibration reached the (virtual) servos.
    decoded = RecordingSimBackend.decoded
    assert decoded, "no frame was streamed"
    strays = stray_frames(decoded, plans, servo_map)
    assert not strays, f"{len(strays)} bad moves: " + "; ".join(strays[:5])

    stderr = capfd.readouterr().err
    problems = log.problems(stderr)
    assert not problems, "\n".join(problems[:20])
    assert not tally.server_errors, tally.server_errors
    infeasible = sum(not plan.feasible for plan in plans)
    summary = (
        f"soak {elapsed:.1f} s: {tally.requests} API requests {dict(tally.codes)}, "
        f"{tally.gait_changes} API gait changes, {ui_presses} slider key presses and "
        f"{ui_clicks} Play/Pause clicks in 2 pages, "
        f"{tally.streams_started} streams started, {tally.streams_stopped} stopped by the API, "
        f"{tally.uploads_refused} uploads refused (409), {len(decoded)} frames decoded, "
        f"{len(plans)} plans ({infeasible} infeasible), 0 server exceptions"
    )
    with capfd.disabled():
        print(f"\n{summary}")
    assert _api_did_its_share(tally), tally
    assert ui_presses >= MIN_UI_PRESSES


def test_the_stray_frame_check_catches_what_it_must():
    """The soak's frame check flags moves of an infeasible plan or outside the calibration."""
    from app.model.robot import default_robot
    from app.planning.gait import plan

    robot = default_robot()
    feasible = plan(GaitParams(), robot)
    infeasible = plan(GaitParams(swing_height_m=0.08), robot)
    assert feasible.feasible and not infeasible.feasible
    servo_map = Session().servo.servo_map
    channels = servo_map.channels

    def moves(gait: GaitPlan, shift_us: float = 0.0):
        pulses = servo_map.angles_to_pulses(gait.joint_angles_rad).round() + shift_us
        return [(servo_map, dict(zip(channels, row, strict=True))) for row in pulses.tolist()]

    assert stray_frames(moves(feasible), [feasible, infeasible], servo_map) == []
    flagged = stray_frames(moves(infeasible), [feasible, infeasible], servo_map)
    assert len(flagged) > 0 and all("no feasible plan" in f or "outside" in f for f in flagged)
    assert (
        len(stray_frames(moves(feasible, 3.0), [feasible], servo_map)) == feasible.params.keyframes
    )
    wild = [(servo_map, dict.fromkeys(channels, 2600.0))]
    assert "outside the calibration" in stray_frames(wild, [feasible], servo_map)[0]
