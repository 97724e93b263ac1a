"""The embedded default a newcomer runs: `fragcat serve` with no configuration (SQLite, local
blobs, a local process pool), end to end through real HTTP; plus the CLI's error handling."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import httpx
import pytest

from tests.services.conftest import serve_fragcat, wait_until

FRAGCAT = [sys.executable, "-m", "services.api.cli"]
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _env(tmp_path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FRAGCAT_")}
    env["PYTHONPATH"] = REPO
    return env


def _run(args, tmp_path, **kw):
    return subprocess.run(
        FRAGCAT + args, cwd=tmp_path, env=_env(tmp_path), capture_output=True, text=True, timeout=120, **kw
    )


def test_cli_errors_are_one_line_exit_2(tmp_path):
    r = _run(["apikey", "create", "--name", "x"], tmp_path)
    assert r.returncode == 2 and "fragcat db upgrade" in r.stderr and "Traceback" not in r.stderr
    env = _env(tmp_path) | {"FRAGCAT_PRODUCTION": "true"}
    r = subprocess.run(FRAGCAT + ["db", "upgrade"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert (
        r.returncode == 2
        and "production mode refuses" in r.stderr
        and len(r.stderr.strip().splitlines()) == 1
    )
    env = _env(tmp_path) | {
        "FRAGCAT_DATABASE_URL": "postgresql+psycopg://postgres@127.0.0.1:1/none",
        "FRAGCAT_BLOB_DIR": str(tmp_path / "blobs"),  # a non-SQLite catalogue needs an absolute one
    }
    r = subprocess.run(FRAGCAT + ["db", "upgrade"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert r.returncode == 2 and "database unavailable" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_embedded_serve_end_to_end(tmp_path):
    assert _run(["db", "upgrade"], tmp_path).returncode == 0
    created = _run(["apikey", "create", "--name", "newcomer"], tmp_path)
    assert created.returncode == 0, created.stderr
    key = created.stdout.strip()
    assert key.startswith("fc_") and "shown only this once" in created.stderr
    env = _env(tmp_path) | {"FRAGCAT_JOB_WORKERS": "1"}
    with serve_fragcat(tmp_path, env, ["--log-level", "warning"]) as srv:
        base = srv.base
        health = httpx.get(base + "/health").json()
        assert health["status"] == "ok" and health["job_runner"]["executor"] == "process", health
        assert httpx.get(base + "/version").json()["database_dialect"] == "sqlite"
        h = {"X-API-Key": key}
        frag = httpx.post(
            base + "/fragments",
            headers=h,
            json={
                "name": "embedded",
                "mass_kg": 0.045,
                "inertia_kg_m2": [[4e-6, 0, 0], [0, 3e-6, 0], [0, 0, 2e-6]],
            },
        )
        assert frag.status_code == 201, frag.text
        ens = httpx.post(
            base + "/ensembles",
            headers=h,
            json={
                "fragment_id": frag.json()["id"],
                "aero": {"kind": "constant_drag", "cd": 1.0, "reference_area_m2": 3e-4},
                "n": 5,
                "stop": {"horizontal_speed_m_s": 1500.0},
            },
        )
        assert ens.status_code == 202, ens.text
        url = base + ens.json()["url"]
        body = wait_until(
            lambda: (b := httpx.get(url).json())["status"] in ("done", "failed") and b,
            120.0,
            "the embedded ensemble did not finish",
            interval_s=0.3,
            details=srv.output,
        )
        assert body["status"] == "done" and body["n_done"] == 5, body
        assert (tmp_path / "var" / "fragcat" / "catalog.sqlite3").exists()
    assert "Traceback" not in srv.output(), srv.output()[-3000:]


def _children(pid: int) -> set[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return {int(x) for x in out.split()}


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has exited
    except FileNotFoundError:
        return False


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_stopped_server_leaves_no_pool_processes(tmp_path, sig):
    """SIGTERM (uvicorn re-raises it after shutdown, so no atexit runs) or SIGKILL of `fragcat
    serve`: its pool processes exit too. They used to stay behind, idle, ~150 MB each."""
    assert _run(["db", "upgrade"], tmp_path).returncode == 0
    key = _run(["apikey", "create", "--name", "k"], tmp_path).stdout.strip()
    env = _env(tmp_path) | {"FRAGCAT_JOB_WORKERS": "2", "FRAGCAT_ENSEMBLE_BATCH_SIZE": "1"}
    with serve_fragcat(tmp_path, env, ["--log-level", "warning"]) as srv:
        base, server = srv.base, srv.proc
        h = {"X-API-Key": key}
        frag = httpx.post(
            base + "/fragments",
            headers=h,
            json={"name": "p", "mass_kg": 0.045, "inertia_kg_m2": [[4e-6, 0, 0], [0, 3e-6, 0], [0, 0, 2e-6]]},
        ).json()
        r = httpx.post(
            base + "/ensembles",
            headers=h,
            json={
                "fragment_id": frag["id"],
                "aero": {"kind": "constant_drag", "cd": 1.0, "reference_area_m2": 3e-4},
                "n": 200,
                "stop": {"horizontal_speed_m_s": 100.0},
            },
        )
        assert r.status_code == 202, r.text
        workers = wait_until(  # two pool processes + the resource tracker
            lambda: c if len(c := _children(server.pid)) >= 3 else None,
            60.0,
            "the server never started its two pool processes",
            interval_s=0.2,
        )
        server.send_signal(sig)
        server.wait(timeout=30)
        wait_until(
            lambda: not {p for p in workers if _alive(p)},
            15.0,
            f"pool processes outlived the server ({sig!r})",
            interval_s=0.2,
            details=lambda: f"alive: {sorted(p for p in workers if _alive(p))}",
        )


def test_serve_helper_retries_a_taken_port_and_names_an_early_exit(tmp_path, monkeypatch):
    """The helper the server tests use: a port taken between choosing and binding it (the free-port
    race) means a second try on another port, not a failed or hung test; a server that exits
    before answering fails at once with its own output, not after a silent wait."""
    import socket

    import tests.services.conftest as helpers

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        ports = iter([taken.getsockname()[1]])
        real = helpers.free_port
        monkeypatch.setattr(helpers, "free_port", lambda: next(ports, None) or real())
        with serve_fragcat(tmp_path, _env(tmp_path), ["--log-level", "warning"]) as srv:
            assert srv.base != f"http://127.0.0.1:{taken.getsockname()[1]}"
            assert httpx.get(srv.base + "/health").status_code == 200
    bad = _env(tmp_path) | {"FRAGCAT_JOB_EXECUTOR": "fork-bomb"}
    with pytest.raises(AssertionError, match="exited with 2 before answering") as err:
        with serve_fragcat(tmp_path, bad, ready_timeout_s=60):
            pass
    assert "FRAGCAT_JOB_EXECUTOR" in str(err.value), "the server's own message is in the failure"
