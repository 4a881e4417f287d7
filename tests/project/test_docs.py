"""The documentation stays true: the site builds with ``mkdocs build --strict`` (a broken link
or anchor fails), every ``trotter`` command line the docs and the README show parses with the
real parsers, the runnable examples run (``trotter plan``, ``export`` and ``robot`` in a
temporary folder, the ``curl`` examples through the API), the README's quick start is the two
commands, and its links lead to files that exist."""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from app.cli import build_parser, commands, main

REPO = Path(__file__).resolve().parents[2]
DOCS = REPO / "docs"
README = REPO / "README.md"
PAGES = sorted(DOCS.glob("*.md"))
FENCE = re.compile(r"^( *)```[^\n]*\n(.*?)^\1```", re.MULTILINE | re.DOTALL)
INLINE = re.compile(r"(?<!`)`([^`\n]+)`(?!`)")
# Synopsis notation, not a command line: placeholders and alternatives.
NOT_A_COMMAND = re.compile(r"[\[\]{}|…<>]|\.\.\.|\bCOMMAND\b")


def fenced_lines(text: str) -> list[str]:
    """Every line of every fenced code block, the block's indentation removed."""
    lines = []
    for indent, body in FENCE.findall(text):
        joined = re.sub(r"\\\n\s*", " ", body)  # a shell line continued with a backslash
        lines.extend(line.removeprefix(indent).strip() for line in joined.splitlines())
    return [line for line in lines if line]


def trotter_argv(line: str) -> list[str] | None:
    """The arguments of a ``trotter`` (or ``uv run trotter``) command line, else None."""
    if not line.startswith(("trotter", "uv run trotter")):
        return None  # output shown in a block, not a command line
    if any(word.endswith(":") for word in line.split()[:4]):
        return None  # an error message shown ("trotter robot import: ..."), not a command line
    words = shlex.split(line, comments=True)
    if words[:2] == ["uv", "run"]:
        words = words[2:]
    if not words or words[0] != "trotter":
        return None
    return words[1:]


# A line's comment: the example names things that exist only on the reader's machine.
NOT_RUN = "# example, not run"


def command_path(parser: argparse.ArgumentParser, words: list[str]) -> bool:
    """Whether ``words`` name a command and its subcommands (``robot new``), nothing more."""
    for word in words:
        children = {
            name: child
            for action in parser._actions
            if isinstance(action, argparse._SubParsersAction)
            for name, child in action.choices.items()
        }
        if word not in children:
            return False
        parser = children[word]
    return True


def _documents() -> list[tuple[str, str]]:
    return [(path.name, path.read_text(encoding="utf-8")) for path in [*PAGES, README]]


def shown_command_lines() -> list[tuple[str, str]]:
    """(where, line) for each ``trotter`` command in a code block or inline code span."""
    found = []
    for name, text in _documents():
        for line in fenced_lines(text):
            if trotter_argv(line) is not None:
                found.append((f"{name} (block)", line))
        prose = FENCE.sub("", text)
        for span in INLINE.findall(prose):
            if span.startswith(("trotter ", "uv run trotter")) and not NOT_A_COMMAND.search(span):
                found.append((f"{name} (inline)", span))
    return found


def parse(argv: list[str]) -> object:
    """Parse as ``main`` does (a first word that is no command means ``serve``)."""
    names = {command.name for command in commands()}
    if not argv or (argv[0] not in names and argv[0] not in ("-h", "--help")):
        argv = ["serve", *argv]
    return build_parser().parse_args(argv)


def every_parser(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    """``parser`` and every subcommand's parser under it."""
    found = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                found.extend(every_parser(child))
    return found


def test_the_docs_show_commands_to_check():
    shown = shown_command_lines()
    blocks = {line for where, line in shown if "(block)" in where}
    assert len(blocks) >= 20, blocks
    every_command = {argv[0] for line in blocks if (argv := trotter_argv(line))}
    assert {"plan", "serve", "upload", "tune", "drive", "robot", "ports"} <= every_command


@pytest.mark.parametrize(("where", "line"), shown_command_lines())
def test_every_trotter_command_line_shown_parses(where, line, capsys):
    argv = trotter_argv(line)
    assert argv is not None
    if where.endswith("(inline)") and argv and command_path(build_parser(), argv):
        return  # prose naming a command (`trotter robot new`), its arguments given elsewhere
    try:
        parse(argv)
    except SystemExit as exc:
        if exc.code == 0:  # --help
            return
        pytest.fail(f"{where}: {line!r} does not parse: {capsys.readouterr().err.strip()}")
        raise AssertionError from exc


def test_the_readme_quick_start_is_exactly_the_two_commands():
    text = README.read_text(encoding="utf-8")
    section = text.split("\n## Quick start\n", 1)[1].split("\n## ", 1)[0]
    first_block = FENCE.search(section)
    assert first_block is not None
    assert fenced_lines(first_block.group(0)) == ["uv run trotter", "uv run pytest"]


def test_the_readme_stays_short_and_links_into_the_docs():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 220
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    local = [link for link in links if "://" not in link]
    assert sum(link.startswith("docs/") for link in local) >= 10, local
    missing = [link for link in local if not (REPO / link).exists()]
    assert missing == []
    for page in ("getting_started", "designer", "tuning", "driving", "network", "benchmarks"):
        assert f"docs/{page}.md" in local


RUNNABLE = ("plan", "export", "robot")


def runnable_examples() -> list[tuple[str, list[str]]]:
    """(page, its runnable ``trotter`` lines in order) for each page that shows some."""
    found = []
    for name, text in _documents():
        lines = [
            line
            for line in fenced_lines(text)
            if (argv := trotter_argv(line)) and argv[0] in RUNNABLE and NOT_RUN not in line
        ]
        if lines:
            found.append((name, lines))
    return found


def test_the_runnable_examples_include_plans_and_robots():
    lines = [line for _, page_lines in runnable_examples() for line in page_lines]
    shown = {argv[0] for line in lines if (argv := trotter_argv(line))}
    assert shown == set(RUNNABLE)


@pytest.mark.parametrize(("where", "lines"), runnable_examples())
def test_each_pages_runnable_examples_run_in_order(where, lines, tmp_path, monkeypatch, capsys):
    """In a scratch folder (with the repository's assets beside it, as in a clone); the data
    folder is the test's own (conftest), so ``robot new`` writes nothing outside it."""
    (tmp_path / "assets").symlink_to(REPO / "assets")
    monkeypatch.chdir(tmp_path)
    for line in lines:
        argv = trotter_argv(line)
        assert argv is not None
        code = main(argv)
        assert code == 0, f"{where}: {line!r} exited {code}: {capsys.readouterr().err}"
        if "--output" in argv:
            written = tmp_path / argv[argv.index("--output") + 1]
            if written.is_dir():  # export --format arduino writes a sketch folder
                assert any(path.stat().st_size > 0 for path in written.rglob("*.ino")), line
            else:
                assert written.is_file() and written.stat().st_size > 0, line


CURL = re.compile(r"^curl\s")


def curl_examples() -> list[tuple[str, list[str]]]:
    """(page, its curl lines in order) for each page that shows some."""
    found = []
    for name, text in _documents():
        lines = [line for line in fenced_lines(text) if CURL.match(line)]
        if lines:
            found.append((name, lines))
    return found


def curl_request(line: str) -> tuple[str, str, object]:
    """The method, path and JSON body of a documented ``curl`` line."""
    words = shlex.split(line, comments=True)[1:]
    method, body, url = "GET", None, None
    while words:
        word = words.pop(0)
        if word == "-X":
            method = words.pop(0)
        elif word == "-H":
            words.pop(0)
        elif word == "-d":
            body = json.loads(words.pop(0))
        else:
            url = word
    assert url is not None and url.startswith("localhost:8000/"), line
    return method, url.removeprefix("localhost:8000"), body


def test_the_docs_show_api_examples():
    pages = dict(curl_examples())
    assert {"driving.md", "README.md"} <= set(pages), pages


@pytest.mark.parametrize(("where", "lines"), curl_examples())
def test_each_pages_api_examples_run_in_order(where, lines, client, session):
    try:
        for line in lines:
            method, path, body = curl_request(line)
            reply = client.request(method, path, json=body)
            assert reply.status_code < 400, (where, line, reply.status_code, reply.text)
    finally:
        session.drive.stop()
        session.stop()


def test_the_site_builds_strict_with_the_generated_references(tmp_path):
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "DISABLE_MKDOCS_2_WARNING": "true"}
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(site)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "WARNING" not in done.stderr, done.stderr[-3000:]
    cli = (site / "cli" / "index.html").read_text(encoding="utf-8")
    for command in commands():
        assert f"trotter {command.name}" in cli
    for parser in every_parser(build_parser()):
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            for flag in action.option_strings:
                assert f"<code>{flag}" in cli, (parser.prog, flag)
    document = json.loads((site / "openapi.json").read_text(encoding="utf-8"))
    rest = (site / "rest_api" / "index.html").read_text(encoding="utf-8")
    for path in document["paths"]:
        assert f"<code>{path}</code>" in rest, path
    python_api = (site / "python_api" / "index.html").read_text(encoding="utf-8")
    assert "GaitParams" in python_api and "def plan" not in python_api  # docstrings, not source
    assert (site / "assets" / "designer.png").stat().st_size > 10_000
