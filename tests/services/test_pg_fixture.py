"""The PostgreSQL fixture itself (issue 9, item 12): without PostgreSQL the service tests skip on a
workstation but FAIL on CI, and the server binaries are found where installers put them.

These run pytest on a one-test directory in a child process, with the shared server made
unreachable and no binaries findable, so they need no PostgreSQL themselves."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

from tests.services.conftest import REPO, pg_bindir_candidates

NO_PG_CONFTEST = """
import glob
import tests.services.conftest as base

base._reachable = lambda host, port: False  # no server at 127.0.0.1:5432
glob.glob = lambda *a, **k: []              # no /usr/lib/postgresql/*/bin
from tests.services.conftest import pg_server  # noqa: E402,F401
"""


def _run_without_postgres(tmp_path: Path, **env_extra) -> subprocess.CompletedProcess:
    (tmp_path / "conftest.py").write_text(NO_PG_CONFTEST)
    (tmp_path / "test_needs_pg.py").write_text("def test_needs_pg(pg_server):\n    pass\n")
    env = {k: v for k, v in os.environ.items()
           if k not in ("CI", "FRAGCAT_TEST_OWN_PG", "FRAGCAT_TEST_PG_BINDIR")}
    # PATH without initdb or pg_config
    env |= {"PYTHONPATH": str(REPO), "PATH": str(tmp_path / "empty-bin")} | env_extra
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", "--rootdir",
                           str(tmp_path), "-c", os.devnull, str(tmp_path)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)


def test_missing_postgresql_fails_the_run_on_ci(tmp_path):
    r = _run_without_postgres(tmp_path, CI="true")
    assert r.returncode != 0, f"CI=true with no PostgreSQL must fail, got exit 0:\n{r.stdout}"
    assert "a missing real part fails the run" in r.stdout, r.stdout


def test_missing_postgresql_skips_off_ci(tmp_path):
    r = _run_without_postgres(tmp_path)
    assert r.returncode == 0 and "1 skipped" in r.stdout, r.stdout + r.stderr
    assert "no initdb/pg_ctl" in r.stdout, "the skip reason says what is missing"


def test_forced_own_server_without_binaries_fails(tmp_path):
    r = _run_without_postgres(tmp_path, FRAGCAT_TEST_OWN_PG="1")
    assert r.returncode != 0 and "FRAGCAT_TEST_OWN_PG=1" in r.stdout, r.stdout


def _exe(path: Path, text: str = "#!/bin/sh\nexit 0\n") -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    path.chmod(path.stat().st_mode | stat.S_IXUSR)


def test_binaries_are_found_by_pg_config_and_path(tmp_path, monkeypatch):
    """Not only the Debian layout: pg_config --bindir (e.g. /usr/pgsql-16/bin, Homebrew) and an
    initdb on PATH (e.g. /usr/local/bin) are candidates, in that order."""
    cfg_bin, path_bin = tmp_path / "pgsql-16" / "bin", tmp_path / "local" / "bin"
    _exe(tmp_path / "tools" / "pg_config", f"#!/bin/sh\necho {cfg_bin}\n")
    _exe(path_bin / "initdb")
    _exe(path_bin / "pg_ctl")
    monkeypatch.delenv("FRAGCAT_TEST_PG_BINDIR", raising=False)
    monkeypatch.setenv("PATH", f"{tmp_path / 'tools'}{os.pathsep}{path_bin}")
    found = pg_bindir_candidates()
    assert found[:2] == [cfg_bin, path_bin], found
    monkeypatch.setenv("FRAGCAT_TEST_PG_BINDIR", str(tmp_path / "explicit"))
    assert pg_bindir_candidates()[0] == tmp_path / "explicit"
