"""Cold start (issue 14): what each command path imports, checked in a fresh interpreter, so a
stray top-level import of a heavy library cannot slow a command down unnoticed.

Planning reads the URDF with lxml (``app.model.urdf_tree``), not yourdfpy, which imports
trimesh, scipy and networkx; the designer serves its page before it imports trimesh for the
robot's meshes, and never imports MuJoCo (runs happen in a child process) or FastAPI itself.
How long a start takes is measured in tests/bench/test_bench_startup.py, not here.
"""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from app.model.robot import default_robot
from tests.support.browser_helpers import (
    PAGE_TIMEOUT_MS,
    canvas_is_rendered,
    canvas_screenshot,
    free_port,
    open_tab,
    wait_until,
)
from tests.support.viser_client import SceneWatcher, visual_count

REPO = Path(__file__).resolve().parents[2]
# Each takes a large share of a second or more to import on a small machine.
HEAVY = (
    "trimesh",
    "yourdfpy",
    "scipy",
    "networkx",
    "viser",
    "mujoco",
    "fastapi",
    "uvicorn",
    "optuna",
    "sqlalchemy",
)


def imported_after(code: str) -> set[str]:
    """The HEAVY modules a fresh interpreter has imported after running ``code``."""
    script = (
        f"{code}\nimport json, sys\nprint(json.dumps(sorted(set(sys.modules) & set({HEAVY!r}))))"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    return set(json.loads(done.stdout.splitlines()[-1]))


def test_planning_imports_none_of_the_heavy_libraries():
    code = (
        "from app.planning.gait import GaitParams, plan\n"
        "from app.model.robot import default_robot\n"
        "result = plan(GaitParams(), default_robot())\n"
        "assert result.feasible and result.to_dict()['robot']['l2_m'] > 0"
    )
    assert imported_after(code) == set()


def test_the_session_and_api_settings_import_none_of_the_heavy_libraries():
    code = (
        "from app.api import ApiSettings\n"
        "from app.runtime.session import Session\n"
        "Session(); ApiSettings.for_host('0.0.0.0')"
    )
    assert imported_after(code) == set()


def test_the_designer_module_imports_only_viser_before_its_server_starts():
    assert imported_after("import app.ui.designer") == {"viser"}


def test_a_running_designer_has_not_imported_mujoco_or_fastapi():
    code = (
        "from tests.support.browser_helpers import free_port\n"
        "from app.runtime.session import Session\n"
        "from app.ui.designer import Designer\n"
        "designer = Designer(Session(), port=free_port(), realtime=False)\n"
        "assert designer.scene.urdf is not None\n"
        "designer.stop()"
    )
    imported = imported_after(code)
    assert {"viser", "trimesh", "yourdfpy"} <= imported  # the meshes: drawn, with trimesh
    assert not imported & {"mujoco", "fastapi", "uvicorn"}
    assert not imported & {"optuna", "sqlalchemy"}  # the Tune panel loads them on first use


def test_the_plan_command_imports_none_of_the_heavy_libraries(tmp_path):
    output = tmp_path / "plan.json"
    code = f"from app.cli import main\nassert main(['plan', '--output', {str(output)!r}]) == 0"
    assert imported_after(code) == set()
    assert json.loads(output.read_text())["feasible"]


def test_the_cli_parser_imports_none_of_the_heavy_libraries():
    """Every subcommand's flags are added for any command: none may import what it runs."""
    assert imported_after("from app.cli import build_parser\nbuild_parser()") == set()


@contextmanager
def serving(*args: str) -> Iterator[tuple[subprocess.Popen, int, list[str]]]:
    """``trotter serve ARGS`` on free ports, stopped with Ctrl-C; yields it once it has
    announced the designer, with its port and the lines read so far."""
    port = free_port()
    command = ["-m", "app", "serve", "--port", str(port), "--api-port", str(free_port())]
    process = subprocess.Popen(
        [sys.executable, *command, "--no-realtime", *args],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        lines: list[str] = []
        for line in process.stdout:
            lines.append(line)
            if line.startswith("Trotter designer: open"):
                break
        assert f"http://127.0.0.1:{port}" in lines[-1], lines
        yield process, port, lines
    finally:
        process.send_signal(2)  # SIGINT: serve stops both servers
        try:
            process.wait(20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5)


def read_until(process: subprocess.Popen, lines: list[str], start: str) -> None:
    for line in process.stdout:
        lines.append(line)
        if line.lstrip().startswith(start):
            return
    raise AssertionError(f"serve ended before a line starting {start!r}: {lines}")


def test_a_client_connected_when_the_page_is_announced_gets_the_whole_scene():
    """The designer is announced before the robot's meshes load; a tab connecting then still
    gets every mesh, as viser sends each tab the scene as it is built."""
    robot_meshes = visual_count(default_robot().urdf_path)
    with serving() as (process, port, lines):
        watcher = SceneWatcher(port)
        read_until(process, lines, "timing:")
        joined = "".join(lines)
        assert joined.index("Trotter designer:") < joined.index("Trotter API:")
        wait_until(
            lambda: len(watcher.mesh_names("/sim_robot")) == robot_meshes,
            timeout_s=30,
            what="the simulated robot's meshes",
        )
        watcher.stop()
    assert watcher.error is None
    assert len(watcher.mesh_names("/robot")) == robot_meshes


@pytest.mark.parametrize(("flag", "server"), [("--api-port", "API server"), ("--port", "designer")])
def test_a_busy_port_is_refused_before_the_designer_is_announced(flag, server):
    """Either port: uvicorn would fail later, viser would quietly take the next free port."""
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        taken = busy.getsockname()[1]
        ports = {"--port": str(free_port()), "--api-port": str(free_port()), flag: str(taken)}
        command = ["-m", "app", "serve", *(part for item in ports.items() for part in item)]
        done = subprocess.run(
            [sys.executable, *command, "--no-realtime"],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert done.returncode == 2
    assert "Trotter designer" not in done.stdout
    assert done.stderr == (
        f"trotter serve: error: the {server} could not listen on 127.0.0.1:{taken}: "
        "Address already in use\n"
    )


def test_a_designer_whose_port_is_taken_meanwhile_refuses_to_start():
    """Between the check and viser's bind another program can take the port: the designer
    then stops the server viser moved elsewhere and says so, rather than run on another."""
    from app.runtime.session import Session
    from app.ui.designer import Designer

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(OSError, match=f"port {port} is in use"):
            Designer(Session(), port=port, realtime=False)


@pytest.fixture
def robot_with_an_unreadable_link(tmp_path: Path) -> Path:
    """The built-in robot with one link's mass a word: its joints are fine, its links are not."""
    folder = tmp_path / "robot"
    shutil.copytree(default_robot().urdf_path.parent, folder)
    urdf = folder / default_robot().urdf_path.name
    text = urdf.read_text()
    assert '<mass value="0.64"/>' in text
    urdf.write_text(text.replace('<mass value="0.64"/>', '<mass value="heavy"/>', 1))
    return folder


def test_serve_refuses_a_urdf_whose_links_cannot_be_read_in_one_line(
    robot_with_an_unreadable_link,
):
    """Planning reads only the joints; the designer reads the links for the 3D view, after the
    page is announced, and refuses the URDF there as a one-line error, not a traceback."""
    robot = str(robot_with_an_unreadable_link)
    command = ["-m", "app", "serve", "--robot", robot, "--port", str(free_port())]
    done = subprocess.run(
        [sys.executable, *command, "--api-port", str(free_port()), "--no-realtime"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr == (
        "trotter serve: error: little_quadruped.urdf: cannot read the URDF "
        "(could not convert string to float: 'heavy')\n"
    )
    plan = subprocess.run(
        [sys.executable, "-m", "app", "plan", "--robot", robot],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert plan.returncode == 0 and json.loads(plan.stdout)["feasible"], plan.stderr


@pytest.mark.browser
@pytest.mark.view_3d
def test_a_page_opened_when_announced_shows_the_whole_designer(chromium):
    with serving("--paused", "--no-environment-light") as (process, port, lines):
        page = chromium.new_page(viewport={"width": 900, "height": 640})
        page.set_default_timeout(PAGE_TIMEOUT_MS)
        page.goto(f"http://127.0.0.1:{port}")  # at once, before the meshes have loaded
        read_until(process, lines, "timing:")
        # Controls built before the meshes and after them (robot and physics panels).
        for text in ("Stride (cm)", "Joint angles over one cycle (°)"):
            page.get_by_text(text).first.wait_for()
        open_tab(page, "Robot and servos")
        page.get_by_text("Upload & play").first.wait_for()
        open_tab(page, "Physics and tuning")
        page.get_by_text("Physics check").first.wait_for()
        page.locator("canvas").first.wait_for()
        wait_until(lambda: canvas_is_rendered(canvas_screenshot(page))[0], what="a rendered scene")
        page.close()


@pytest.mark.parametrize("package", ["app.physics", "app.api", "app.robot_import"])
def test_every_name_a_lazy_package_exports_resolves(package):
    module = __import__(package, fromlist=["__all__"])
    for name in module.__all__:
        assert getattr(module, name) is not None, name
    with pytest.raises(AttributeError):
        module.no_such_name  # noqa: B018
