"""``trotter --help`` and each command's ``--help``: every default shown, no stray markup, and
help that names the flags the command really has."""

from __future__ import annotations

import argparse
import functools
import subprocess
import sys

import pytest

from app.cli import build_parser, commands


@functools.cache
def _help(*args: str) -> str:
    """The real ``--help`` text, from a subprocess, with its line wrapping undone."""
    done = subprocess.run(
        [sys.executable, "-m", "app", *args, "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        env={"COLUMNS": "100", "PATH": ""},
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    return " ".join(done.stdout.split())


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_the_top_level_help_is_plain_text_listing_every_command():
    text = _help()
    assert "``" not in text
    assert text.count("Trotter") >= 1 and "quadruped" in text
    for command in commands():
        assert f"{command.name} {command.help}" in text


@pytest.mark.parametrize(
    ("command", "shown"),
    [
        ("upload", ["gait cycles to play; 0 plays until Ctrl-C (default: 1)", "(default: sim)"]),
        ("upload", ["baud rate (bit/s) (default: 115200)", "(default: 0.5)"]),
        ("simulate", ["gait cycles to run after settling (default: 4)"]),
        ("simulate", ["foot-ground friction coefficient (default: 0.8)", "(default: linear)"]),
        ("plan", ["stride a (m; default: 0.1)", "cycle period T (s; default: 1)"]),
        ("plan", ["keyframes per cycle (>= 2; default: 20)", "(default: json)"]),
        ("serve", ["designer port (default: 8080)", "REST API port (default: 8000)"]),
        ("serve", ["(default: 127.0.0.1)"]),
        ("export", ["(default: trotter_gait)", "(default: ssc32)", "(default: c-header)"]),
    ],
)
def test_help_shows_the_defaults(command, shown):
    text = _help(command)
    for needle in shown:
        assert needle in text, (needle, text)


def test_every_flag_with_a_default_shows_it():
    """In-process, over every command: a flag whose default is a value has it in its help."""
    missing = []
    for name, parser in _subparsers(build_parser()).items():
        formatter = parser._get_formatter()
        for action in parser._actions:
            if not action.option_strings or action.default in (None, argparse.SUPPRESS):
                continue
            if action.default is False:  # a switch: off unless given
                continue
            text = formatter._expand_help(action) if action.help else "(no help)"
            if "default:" not in text:
                missing.append(f"{name} {action.option_strings[-1]}: {text}")
    assert missing == []


def test_each_command_names_only_its_own_flags_in_its_help():
    export = _help("export")
    assert "servo_map_lx16a.json for --protocol lx16a" in export
    assert "--backend" not in export
    upload = _help("upload")
    assert "servo_map_lx16a.json for --backend lx16a" in upload
    assert "--protocol" not in upload


def test_tune_help_lists_the_free_set_the_run_tunes():
    """Without ``--free`` the run tunes ``make_spec``'s default set: the help names all of it."""
    import re

    from app.cli.tune import _free
    from app.model.robot import default_robot
    from app.planning.gait import GaitParams
    from app.tuning.space import short_name
    from app.tuning.spec import make_spec

    args = build_parser().parse_args(["tune"])
    assert _free(args) is None  # no --free: make_spec picks the set
    tuned = [short_name(p.name) for p in make_spec(default_robot(), GaitParams(), free=None).free]
    shown = re.search(r"--free NAMES comma-separated parameters to tune \(default: ([^)]+)\)",
                      _help("tune"))  # fmt: skip
    assert shown is not None
    assert shown.group(1).replace(" ", "").split(",") == tuned
    assert "speed_gain" in tuned


def test_the_entry_point_knows_which_commands_are_not_serve():
    """``app.__main__`` tells them apart before the parser loads (a SIGTERM during start-up)."""
    from app.__main__ import NOT_SERVE
    from app.cli import commands

    assert set(NOT_SERVE) == {command.name for command in commands()} - {"serve"}
