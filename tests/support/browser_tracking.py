"""What a test opened in Chromium: the shared browser as one test sees it (everything it
opens is closed at its end), and the contexts and Chromium processes left behind.

No app import here: conftest.py loads this in every test process.
"""

from __future__ import annotations

import os
from pathlib import Path

from tests.support import view_3d
from tests.support.waiting import PAGE_TIMEOUT_MS


class ClosingBrowser:
    """The worker's shared Chromium as one test sees it: each page gets a fresh context, and
    every context the test opened is closed when it ends, passed or failed. Its pages draw no
    3D view unless ``draw_3d_view`` (tests/support/view_3d.py)."""

    def __init__(self, browser, draw_3d_view: bool = False) -> None:
        self.browser = browser
        self.draw_3d_view = draw_3d_view
        self.opened: list = []

    def new_context(self, **options):
        context = self.browser.new_context(**options)
        context.set_default_timeout(PAGE_TIMEOUT_MS)
        if not self.draw_3d_view:
            context.add_init_script(view_3d.INIT_SCRIPT)
        self.opened.append(context)
        return context

    def new_page(self, **options):
        return self.new_context(**options).new_page()

    def close(self) -> None:
        for context in reversed(self.opened):
            context.close()
        self.opened.clear()


def open_contexts(browsers) -> list[str]:
    """What is still open in these Playwright browsers: one line per context, with its pages."""
    return [
        f"a context with {len(context.pages)} page(s): {[page.url for page in context.pages]}"
        for browser in browsers
        for context in browser.contexts
    ]


def chromium_processes(root_pid: int | None = None) -> dict[int, str]:
    """Chromium processes below ``root_pid`` (this process by default), pid → their ``--type``
    (``renderer``, ``gpu-process``, ...; ``browser`` for the main one)."""
    root_pid = os.getpid() if root_pid is None else root_pid
    parent: dict[int, int] = {}
    kind: dict[int, str] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().decode(errors="replace")
        except OSError:  # gone meanwhile
            continue
        pid = int(entry.name)
        parent[pid] = int(stat.rsplit(")", 1)[1].split()[1])
        # Chromium's child processes rewrite their command line into one space-joined string.
        argv = cmdline.rstrip("\0").split("\0")
        argv = argv[0].split(" ") if len(argv) == 1 else argv
        program = os.path.basename(argv[0])
        if program.startswith("chrom"):
            types = [arg.removeprefix("--type=") for arg in argv if arg.startswith("--type=")]
            main = program in ("chromium", "chrome")
            kind[pid] = types[0] if types else "browser" if main else program

    def below_root(pid: int) -> bool:
        seen = set()
        while pid > 1 and pid not in seen:
            seen.add(pid)
            pid = parent.get(pid, 0)
            if pid == root_pid:
                return True
        return False

    return {pid: what for pid, what in kind.items() if below_root(pid)}


def renderers(root_pid: int | None = None) -> list[int]:
    return [pid for pid, what in chromium_processes(root_pid).items() if what == "renderer"]
