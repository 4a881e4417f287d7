"""``trotter serve`` as a user starts it: gait flags beyond the sliders' usual range, the
addresses it prints, and a clean stop on SIGTERM as on Ctrl-C (real subprocesses)."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

from app.cli import main
from app.planning.gait import GaitParams
from app.runtime.session import Session
from app.ui.controls import GAIT_FIELDS
from tests.support.browser_helpers import free_port, open_tab, running_designer
from tests.support.viser_client import environment_maps

REPO = Path(__file__).resolve().parents[2]
STARTUP_TIMEOUT_S = 180


@dataclass
class Served:
    process: subprocess.Popen
    port: int
    api_port: int
    startup: list[str] = field(default_factory=list)  # stdout up to the timing line

    def stop(self, how: int = signal.SIGTERM) -> tuple[int, str, str]:
        """Signal it, wait, and return the exit code, the rest of stdout, and all of stderr."""
        self.process.send_signal(how)
        out, err = self.process.communicate(timeout=60)
        return self.process.returncode, out, err


@contextlib.contextmanager
def serving(*args: str) -> Iterator[Served]:
    """``trotter serve ARGS`` on free ports, once it has printed its timing line."""
    port, api_port = free_port(), free_port()
    ports = ["--port", str(port), "--api-port", str(api_port)]
    process = subprocess.Popen(
        [sys.executable, "-m", "app", "serve", *ports, "--no-realtime", *args],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    served = Served(process, port, api_port)
    timer = threading.Timer(STARTUP_TIMEOUT_S, process.kill)
    timer.start()
    try:
        for line in process.stdout:
            served.startup.append(line)
            if line.lstrip().startswith("timing:"):
                break
        timer.cancel()
        assert served.startup and served.startup[-1].lstrip().startswith("timing:"), (
            served.startup,
            process.stderr.read() if process.poll() is not None else "",
        )
        yield served
    finally:
        timer.cancel()
        if process.poll() is None:
            process.kill()
            process.communicate(timeout=30)


def _gait(api_port: int) -> dict:
    body = httpx.get(f"http://127.0.0.1:{api_port}/api/gait", timeout=10).json()
    return body.get("params", body)  # the parameters, bare or under "params"


# --- gait flags beyond the usual slider range ---------------------------------------------------

BEYOND_THE_SLIDERS = {
    "--stride": ("0.5", "stride_m", 0.5),
    "--period": ("20", "period_s", 20.0),
    "--body-height": ("0.3", "body_height_m", 0.3),
    "--keyframes": ("2000", "keyframes", 2000),
}


@pytest.fixture(scope="module")
def beyond_the_sliders() -> Iterator[Served]:
    """One ``trotter serve`` given every flag of ``BEYOND_THE_SLIDERS`` (a process per flag
    cost a start-up each); at the end it must stop cleanly on SIGTERM."""
    flags = [part for flag, (value, _, _) in BEYOND_THE_SLIDERS.items() for part in (flag, value)]
    with serving(*flags) as served:
        yield served
        code, out, err = served.stop()
    assert code == 0, err
    assert err == ""
    assert out.splitlines()[0] == "stopping"


@pytest.mark.parametrize(("flag", "case"), BEYOND_THE_SLIDERS.items(), ids=BEYOND_THE_SLIDERS)
def test_serve_starts_with_a_valid_value_beyond_the_slider_range(flag, case, beyond_the_sliders):
    _, name, si_value = case
    served = beyond_the_sliders
    assert served.process.poll() is None  # still serving
    assert _gait(served.api_port)[name] == si_value
    startup = "".join(served.startup)
    assert f"open http://127.0.0.1:{served.port} in a browser" in startup
    assert "from other machines" not in startup  # on loopback by default


@pytest.mark.parametrize(("flag", "case"), BEYOND_THE_SLIDERS.items(), ids=BEYOND_THE_SLIDERS)
def test_the_slider_widens_to_show_the_value(flag, case):
    _, name, si_value = case
    spec = next(spec for spec in GAIT_FIELDS if spec.field == name)
    shown = spec.to_display(si_value)
    assert not spec.minimum <= shown <= spec.maximum  # really beyond the usual range
    with running_designer(Session(params=GaitParams(**{name: si_value}))) as designer:
        slider = designer.gait.sliders[name]
        assert slider.value == shown
        assert slider.min <= shown <= slider.max
        assert (slider.min, slider.max) == (spec.minimum, shown)  # widened only as far as needed
        other = next(spec for spec in GAIT_FIELDS if spec.field != name)
        untouched = designer.gait.sliders[other.field]
        assert (untouched.min, untouched.max) == (other.minimum, other.maximum)


OUT_OF_RANGE = {
    "--stride": ("0.6", "--stride: Input should be less than or equal to 0.5"),
    "--period": ("21", "--period: Input should be less than or equal to 20"),
    "--body-height": ("0.6", "--body-height: Input should be less than or equal to 0.5"),
    "--keyframes": ("2001", "--keyframes: Input should be less than or equal to 2000"),
}


@pytest.mark.parametrize(("flag", "case"), OUT_OF_RANGE.items(), ids=OUT_OF_RANGE)
def test_serve_refuses_an_invalid_value_in_one_line(flag, case, capsys):
    value, message = case
    port, api_port = free_port(), free_port()
    code = main(["serve", "--port", str(port), "--api-port", str(api_port), flag, value])
    out, err = capsys.readouterr()
    assert code == 2
    assert err == f"trotter serve: error: {message}\n"
    assert out == ""


@pytest.mark.parametrize("token", ["", "short", "has a space in it"])
def test_serve_refuses_an_empty_short_or_spaced_token_in_one_line(token, capsys):
    port, api_port = free_port(), free_port()
    args = ["serve", "--host", "0.0.0.0", "--port", str(port), "--api-port", str(api_port)]
    code = main([*args, "--token", token])
    out, err = capsys.readouterr()
    assert code == 2
    assert err.startswith("trotter serve: error: --token must be at least 8 characters")
    assert err.count("\n") == 1 and out == ""


def test_serve_refuses_an_invalid_value_in_one_line_from_the_shell():
    done = subprocess.run(
        [sys.executable, "-m", "app", "serve", "--stride", "0.6", "--port", str(free_port())],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert done.stderr == f"trotter serve: error: {OUT_OF_RANGE['--stride'][1]}\n"
    assert done.stdout == ""


# --- the addresses it prints --------------------------------------------------------------------


def test_bound_to_every_address_it_prints_addresses_a_browser_can_open():
    with serving("--host", "0.0.0.0", "--token", "a-test-token") as served:
        startup = "".join(served.startup)
        assert "0.0.0.0" not in startup, startup
        designer_line = next(line for line in served.startup if "Trotter designer" in line)
        assert f"open http://127.0.0.1:{served.port} in a browser" in designer_line
        assert f"http://127.0.0.1:{served.api_port}/docs" in startup
        elsewhere = next(line for line in served.startup if "from other machines:" in line)
        hostname = os.uname().nodename
        assert f"http://{hostname}:{served.port}" in elsewhere
        page = httpx.get(f"http://127.0.0.1:{served.port}/", timeout=10)
        assert page.status_code == 200
        code, _, err = served.stop()
    assert code == 0, err


# --- SIGTERM is a clean stop --------------------------------------------------------------------


@pytest.mark.browser
def test_sigterm_after_a_physics_check_exits_cleanly(chromium):
    """The physics check leaves a fork server and semaphores behind; SIGTERM used to kill the
    process at once, and multiprocessing's tracker warned about 5 leaked semaphores. Served as
    on a machine without a GPU (``--paused --no-environment-light``), which the page, drawn in
    software here, also needs less time for."""
    with serving("--paused", "--no-environment-light") as served:  # a page ready sooner
        (unlit,) = environment_maps(f"ws://127.0.0.1:{served.port}")
        assert unlit["hdri_data"] is None  # the flag reached the scene
        page = chromium.new_page()
        try:
            page.set_default_timeout(120_000)
            page.goto(f"http://127.0.0.1:{served.port}")
            page.get_by_role("button", name="Play", exact=True).wait_for()  # opened paused
            open_tab(page, "Physics and tuning")
            page.get_by_role("button", name="Run physics check").click()
            page.get_by_text("Done:").first.wait_for()
        finally:
            page.close()
        code, out, err = served.stop(signal.SIGTERM)
    assert code == 0
    assert err == ""  # no "leaked semaphore objects", no traceback
    assert out.splitlines()[0] == "stopping"
