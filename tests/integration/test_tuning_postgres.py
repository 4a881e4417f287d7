"""Distributed tuning on a real PostgreSQL server that the test starts and stops itself: two
``trotter tune`` processes join one study by name and both record their trials.

PostgreSQL refuses to run as root, so as root the server runs as the ``postgres`` user (Debian's
package makes it) through ``runuser``. The server binaries are ``$TROTTER_PG_BIN``, else the
newest ``/usr/lib/postgresql/<version>/bin`` (Debian's layout, any release), else what
``pg_config --bindir`` or ``PATH`` names. Without them the test skips, saying why; in CI
(``CI=true``) it fails instead, as it does when there is no ``postgres`` user to run them as.
"""

from __future__ import annotations

import os
import pwd
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from tests.support.browser_helpers import free_port
from tests.support.ci import skip_unless_ci

DEBIAN_PG = Path("/usr/lib/postgresql")
SERVER_BINARIES = ("initdb", "pg_ctl")


def _has_server(folder: Path) -> bool:
    return all((folder / name).is_file() for name in SERVER_BINARIES)


def _version_key(folder: Path) -> tuple[int, ...]:
    """``/usr/lib/postgresql/16/bin`` → (16,); ``9.6`` → (9, 6); other names sort first."""
    parts = folder.parent.name.split(".")
    return tuple(int(part) for part in parts) if all(p.isdigit() for p in parts) else (-1,)


def find_server_binaries(debian_root: Path = DEBIAN_PG) -> Path | None:
    """The folder of PostgreSQL's ``initdb`` and ``pg_ctl``: ``$TROTTER_PG_BIN``, else the
    newest version installed the Debian way, else ``pg_config --bindir``, else ``PATH``."""
    if "TROTTER_PG_BIN" in os.environ:
        return Path(os.environ["TROTTER_PG_BIN"])
    installed = [folder for folder in debian_root.glob("*/bin") if _has_server(folder)]
    if installed:
        return max(installed, key=_version_key)
    if shutil.which("pg_config"):
        done = subprocess.run(["pg_config", "--bindir"], capture_output=True, text=True)
        if done.returncode == 0 and _has_server(Path(done.stdout.strip())):
            return Path(done.stdout.strip())
    on_path = shutil.which(SERVER_BINARIES[0])
    return Path(on_path).resolve().parent if on_path else None


def test_the_newest_debian_postgresql_is_found(tmp_path, monkeypatch):
    monkeypatch.delenv("TROTTER_PG_BIN", raising=False)
    for version in ("9.6", "13", "16", "15", "client-only"):
        folder = tmp_path / version / "bin"
        folder.mkdir(parents=True)
        if version != "client-only":
            for name in SERVER_BINARIES:
                (folder / name).write_text("")
    (tmp_path / "17" / "bin").mkdir(parents=True)  # a client-only newer version: no initdb
    (tmp_path / "17" / "bin" / "psql").write_text("")
    assert find_server_binaries(tmp_path) == tmp_path / "16" / "bin"
    monkeypatch.setenv("TROTTER_PG_BIN", str(tmp_path / "13" / "bin"))
    assert find_server_binaries(tmp_path) == tmp_path / "13" / "bin"


def _as_server_user(command: list[str]) -> list[str]:
    if os.geteuid() != 0:
        return command
    return ["runuser", "-u", "postgres", "--", *command]


@pytest.fixture(scope="module")
def postgres_url() -> Iterator[str]:
    pg_bin = find_server_binaries()
    if pg_bin is None or not _has_server(pg_bin):
        skip_unless_ci(
            f"no PostgreSQL server binaries (initdb, pg_ctl) in {pg_bin or DEBIAN_PG / '*/bin'}"
            " (apt-get install postgresql)"
        )
    assert pg_bin is not None
    if os.geteuid() == 0:
        try:
            server_user = pwd.getpwnam("postgres")
        except KeyError:
            skip_unless_ci("running as root and there is no postgres user to run the server as")
    folder = Path(tempfile.mkdtemp(prefix="trotter-pg-"))
    data = folder / "data"
    data.mkdir()
    if os.geteuid() == 0:
        for path in (folder, data):
            os.chown(path, server_user.pw_uid, server_user.pw_gid)
    port = free_port()
    subprocess.run(
        _as_server_user([str(pg_bin / "initdb"), "-D", str(data), "--auth=trust",
                         "--username=postgres", "--no-sync", "--encoding=UTF8"]),
        check=True, capture_output=True, timeout=120,
    )  # fmt: skip
    options = (
        f"-c listen_addresses=127.0.0.1 -p {port} -c unix_socket_directories={folder} -c fsync=off"
    )
    started = subprocess.run(
        _as_server_user([str(pg_bin / "pg_ctl"), "-D", str(data), "-o", options,
                         "-l", str(folder / "server.log"), "-w", "-t", "120", "start"]),
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    if started.returncode != 0:
        log = (folder / "server.log").read_text() if (folder / "server.log").exists() else ""
        shutil.rmtree(folder, ignore_errors=True)
        pytest.fail(f"PostgreSQL did not start: {started.stderr}{log}")
    try:
        yield f"postgresql://postgres@127.0.0.1:{port}/postgres"
    finally:
        subprocess.run(
            _as_server_user([str(pg_bin / "pg_ctl"), "-D", str(data), "-m", "immediate",
                             "-w", "stop"]),
            capture_output=True, timeout=120,
        )  # fmt: skip
        shutil.rmtree(folder, ignore_errors=True)


def test_two_processes_share_one_study_on_postgresql(postgres_url):
    command = [sys.executable, "-m", "app", "tune", "--storage", postgres_url,
               "--study", "shared", "--trials", "2", "--workers", "1", "--worlds", "1",
               "--cycles", "1", "--quiet"]  # fmt: skip
    workers = [
        subprocess.Popen(
            [*command, "--seed", str(seed)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for seed in (1, 2)
    ]
    results = [w.communicate(timeout=600) for w in workers]
    for worker, (out, err) in zip(workers, results, strict=True):
        assert worker.returncode == 0, out + err
        assert "study 'shared' in postgresql://postgres@127.0.0.1" in out
    every_trial = optuna.load_study(study_name="shared", storage=postgres_url).get_trials()
    # A suggested start that the study's creator queued may be left waiting when the other
    # process asked first: queued, never run, and no trial of the four.
    waiting = [t for t in every_trial if t.state is TrialState.WAITING]
    assert all(t.user_attrs.get("suggested") for t in waiting), waiting
    trials = [t for t in every_trial if t.state is not TrialState.WAITING]
    assert len(trials) == 4
    assert {t.state for t in trials} <= {TrialState.COMPLETE, TrialState.PRUNED}
    by_process = {t.user_attrs["worker"] for t in trials}
    pids = {str(w.pid) for w in workers}
    assert {name.rsplit(":", 1)[1] for name in by_process} == pids
    assert sum(bool(t.user_attrs.get("start")) for t in trials) == 1
