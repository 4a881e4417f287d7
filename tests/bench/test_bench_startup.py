"""Cold-start benchmark (issue 14): ``trotter plan`` and ``trotter serve`` from process start.

Run with: uv run pytest tests/bench --bench -s -k startup

Each figure is the median of RUNS fresh processes, the commands taking turns round by round so
that a busy neighbour slows them alike:

- baseline: ``python -c "import viser"``, start to exit; the floor of any designer start.
- plan: ``python -m app plan`` (what the ``trotter`` script runs), start to exit, its stdout
  the plan's JSON (parsed and checked). Target < 1 s.
- page: ``python -m app serve`` on free ports, start until the designer's port answers
  ``GET /`` with viser's page (HTTP 200, the HTML checked). Target < 2 s.
- api: ``python -m app serve``, start until the API answers ``GET /api/health`` (HTTP 200).
  Target: under twice the page's time (issue 18: it came 8 s after the designer, once every
  panel was built).
- scene: start until a websocket client that connected as soon as it could (as a tab opened
  at the page would) has received every mesh of the robot (one per URDF ``<visual>``).
- ready: start until serve has printed its last start-up line (``timing:``): the scene, the
  panels and the API are built, and the API then answers ``GET /api/plan`` (checked).
Scene and ready have no target; they are shown so that a fast page cannot hide a slow rest.

Next to each wall time, the CPU time the process used to get there (user + system, from
``getrusage`` or /proc): on a machine shared with other work it moves much less than the wall time.
Python compiles every module it imports from source when no bytecode was written for it (as
under PYTHONDONTWRITEBYTECODE=1, or on a first run): the table says which was the case for the
installed packages, since that changes every figure, the baseline's too.
The figures are printed and written to tests/bench/results/startup.json.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import platform
import queue
import resource
import socket
import statistics
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from app.model.robot import DEFAULT_ROBOT_DIR
from tests.bench.report import RESULTS_DIR
from tests.support.viser_client import SceneWatcher, visual_count

RUNS = 7
TARGET_PLAN_S = 1.0
TARGET_PAGE_S = 2.0
TARGET_API_OVER_PAGE = 2.0
TIMEOUT_S = 120.0
REPO = Path(__file__).resolve().parents[2]
RESULTS = RESULTS_DIR / "startup.json"


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


Timing = tuple[float, float]  # (wall s, CPU s) from the process's start


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(args: list[str]) -> tuple[Timing, str]:
    """Wall and CPU time of one fresh process from start to exit, and its stdout."""
    cpu_before = _children_cpu_s()
    started = time.perf_counter()
    done = subprocess.run(
        [sys.executable, *args], cwd=REPO, capture_output=True, text=True, timeout=TIMEOUT_S
    )
    elapsed = time.perf_counter() - started
    assert done.returncode == 0, done.stderr
    return (elapsed, _children_cpu_s() - cpu_before), done.stdout


def _import_viser() -> Timing:
    return _run(["-c", "import viser"])[0]


def _plan() -> Timing:
    timing, stdout = _run(["-m", "app", "plan"])
    plan = json.loads(stdout)
    assert plan["feasible"] and len(plan["frames"]) == plan["params"]["keyframes"]
    return timing


def _cpu_s(pid: int) -> float:
    """CPU seconds a running process has used so far (Linux /proc; NaN elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return math.nan
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _get(url: str, timeout_s: float = 2.0) -> bytes | None:
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as reply:
            return reply.read() if reply.status == 200 else None
    except (urllib.error.URLError, ConnectionError, TimeoutError):
        return None


def _serve(robot_meshes: int) -> tuple[Timing, Timing, Timing, Timing]:
    """(page, api, scene, ready) after the start of one ``serve`` process."""
    port, api_port = _free_port(), _free_port()
    started = time.perf_counter()
    # --no-realtime: the figures do not depend on it, and it spares the neighbours.
    command = ["-m", "app", "serve", "--port", str(port), "--api-port", str(api_port)]
    process = subprocess.Popen(
        [sys.executable, *command, "--no-realtime"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: queue.Queue[tuple[float, float, str]] = queue.Queue()

    def read_lines() -> None:
        for line in process.stdout:
            lines.put((time.perf_counter(), _cpu_s(process.pid), line))

    reader = threading.Thread(target=read_lines, daemon=True)
    reader.start()
    watcher = SceneWatcher(port)
    try:
        page_s = None
        while page_s is None:
            assert process.poll() is None, f"serve exited: {list(lines.queue)}"
            assert time.perf_counter() - started < TIMEOUT_S, "no page"
            body = _get(f"http://127.0.0.1:{port}/")
            if body is not None:
                page_s = time.perf_counter() - started
                page_cpu_s = _cpu_s(process.pid)
                assert b"<html" in body[:200].lower() and b"<title>" in body, body[:200]
            else:
                time.sleep(0.005)
        while _get(f"http://127.0.0.1:{api_port}/api/health") is None:
            assert process.poll() is None, f"serve exited: {list(lines.queue)}"
            assert time.perf_counter() - started < TIMEOUT_S, "no API"
            time.sleep(0.005)
        api = (time.perf_counter() - started, _cpu_s(process.pid))
        while True:
            at, ready_cpu_s, line = lines.get(timeout=TIMEOUT_S)
            if line.lstrip().startswith("timing:"):
                ready_s = at - started
                break
        while (answer := _get(f"http://127.0.0.1:{api_port}/api/plan", timeout_s=10)) is None:
            assert time.perf_counter() - started < TIMEOUT_S, "the API does not answer"
        assert "feasible" in json.loads(answer), answer[:200]
        while (scene_at := watcher.time_of_mesh("/robot", robot_meshes)) is None:
            assert watcher.error is None and time.perf_counter() - started < TIMEOUT_S, "no scene"
            time.sleep(0.005)
        # The scene's CPU figure is not sampled at the moment; NaN rather than a guess.
        scene = (scene_at - started, math.nan)
        return (page_s, page_cpu_s), api, scene, (ready_s, ready_cpu_s)
    finally:
        watcher.stop()
        process.terminate()
        process.wait(timeout=TIMEOUT_S)


def _bytecode() -> str:
    """Whether the installed packages' modules load from bytecode or are compiled each run."""
    spec = importlib.util.find_spec("trimesh")
    cached = spec is not None and spec.cached is not None and Path(spec.cached).exists()
    flag = os.environ.get("PYTHONDONTWRITEBYTECODE")
    return (
        f"{'bytecode' if cached else 'source (compiled on import)'}, PYTHONDONTWRITEBYTECODE={flag}"
    )


@pytest.fixture(scope="module")
def figures() -> dict:
    robot_meshes = visual_count(DEFAULT_ROBOT_DIR / "little_quadruped.urdf")
    _plan()  # a first run to warm the disk cache, not counted
    served = ("page", "api", "scene", "ready")
    names = ("import_viser", "plan", *served)
    runs: dict[str, list[Timing]] = {name: [] for name in names}
    for _ in range(RUNS):
        runs["import_viser"].append(_import_viser())
        runs["plan"].append(_plan())
        for name, timing in zip(served, _serve(robot_meshes), strict=True):
            runs[name].append(timing)
    figures = {
        "machine": {
            "cores": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0],
            "python": platform.python_version(),
            "modules": _bytecode(),
        },
        "runs_s": {name: [wall for wall, _ in values] for name, values in runs.items()},
        "runs_cpu_s": {name: [cpu for _, cpu in values] for name, values in runs.items()},
        "median_s": {name: statistics.median(w for w, _ in v) for name, v in runs.items()},
        "median_cpu_s": {name: statistics.median(c for _, c in v) for name, v in runs.items()},
        "targets_s": {"plan": TARGET_PLAN_S, "page": TARGET_PAGE_S},
        "target_api_over_page": TARGET_API_OVER_PAGE,
    }
    _print_table(figures)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(figures, indent=1) + "\n")
    return figures


def _print_table(f: dict) -> None:
    m, med, cpu = f["machine"], f["median_s"], f["median_cpu_s"]
    rows = [
        ("import_viser", 'baseline: python -c "import viser"', ""),
        ("plan", "trotter plan: start to JSON and exit", f"< {TARGET_PLAN_S:.0f} s"),
        ("page", "trotter serve: start to the designer's page", f"< {TARGET_PAGE_S:.0f} s"),
        ("api", "trotter serve: start to /api/health", f"< {TARGET_API_OVER_PAGE:.0f} x page"),
        ("scene", "trotter serve: start to the robot's meshes at a client", ""),
        ("ready", "trotter serve: start to scene, panels and API ready", ""),
    ]
    print(f"\n== startup: median of {RUNS} fresh processes ==")
    print(
        f"{m['cores']} CPUs, Python {m['python']}, 1-min load average "
        f"{m['load_average_1min']:.2f}; installed modules: {m['modules']}"
    )
    print(f"  {'from process start':<55} {'wall':>7} {'/ baseline':>10} {'CPU':>7}  target")
    for key, name, target in rows:
        ratio = med[key] / med["import_viser"]
        print(f"  {name:<55} {med[key]:6.2f}s {ratio:9.2f}x {cpu[key]:6.2f}s  {target}")


def test_plan_starts_in_under_a_second(figures):
    assert figures["median_s"]["plan"] < TARGET_PLAN_S


def test_designer_page_is_served_in_under_two_seconds(figures):
    assert figures["median_s"]["page"] < TARGET_PAGE_S


def test_the_api_answers_within_twice_the_designer_page_time(figures):
    """Per run, so that a slow neighbour in one round slows both figures alike."""
    runs = figures["runs_s"]
    ratios = [api / page for api, page in zip(runs["api"], runs["page"], strict=True)]
    print(f"api / page per run: {', '.join(f'{ratio:.2f}' for ratio in ratios)}")
    assert statistics.median(ratios) < TARGET_API_OVER_PAGE
