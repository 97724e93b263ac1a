"""The fleet of docs/service.md started from the shell, as separate processes: `fragcat db
upgrade`, `apikey create`, `serve` in Celery mode, one worker per queue and `beat`; a table and an
ensemble through HTTP; `fragcat jobs list`. Also the one-line refusals of a misconfigured fleet."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import urllib.request

import pytest

from tests.services.meshes import box_stl
from tests.worker.conftest import FRAGCAT, REPO, RedisServer, free_port, wait_until
from tests.worker.helpers import INERTIA

pytestmark = pytest.mark.slow


def _run(env, *args, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [FRAGCAT, *args], env=env, cwd=str(REPO), capture_output=True, text=True, timeout=timeout
    )


def _multipart(fields: dict, file_field: str, filename: str, data: bytes) -> tuple[bytes, str]:
    boundary = "fragcatboundary7"
    parts = []
    for k, v in fields.items():
        parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'.encode())
    parts.append(
        f'--{boundary}\r\nContent-Disposition: form-data; name="{file_field}"; filename="{filename}"\r\n'
        "Content-Type: model/stl\r\n\r\n".encode()
        + data
        + b"\r\n"
    )
    parts.append(f"--{boundary}--\r\n".encode())
    return b"".join(parts), f"multipart/form-data; boundary={boundary}"


def test_the_documented_fleet_runs_from_the_shell(pg_server, tmp_path):
    from tests.services.conftest import create_database, drop_database

    host, port = pg_server
    name = create_database(host, port)
    redis = RedisServer()
    procs: list[subprocess.Popen] = []
    env = {k: v for k, v in os.environ.items() if not k.startswith("FRAGCAT_")}
    env.update(
        FRAGCAT_DATABASE_URL=f"postgresql://postgres@{host}:{port}/{name}",  # the form people write
        FRAGCAT_BLOB_DIR=str(tmp_path / "blobs"),
        FRAGCAT_BROKER_URL=redis.url,
        FRAGCAT_JOB_RUNNER="celery",
        FRAGCAT_JOB_LEASE_S="5",
        FRAGCAT_REAPER_INTERVAL_S="1",
        FRAGCAT_AERO_CHUNK_DIRECTIONS="100",
        PYTHONUNBUFFERED="1",
    )
    api_port = free_port()
    try:
        up = _run(env, "db", "upgrade")
        assert up.returncode == 0, up.stderr
        created = _run(env, "apikey", "create", "--name", "shell", "--json")
        assert created.returncode == 0, created.stderr
        key = json.loads(created.stdout)["key"]
        logs = []
        for args in (
            ["serve", "--port", str(api_port), "--log-level", "warning"],
            ["worker", "--queues", "trajectories", "--concurrency", "1"],
            ["worker", "--queues", "aero", "--concurrency", "1"],
            ["beat"],
        ):
            log = tmp_path / f"{args[0]}-{len(logs)}.log"
            logs.append(log)
            procs.append(
                subprocess.Popen(
                    [FRAGCAT, *args],
                    env=env,
                    cwd=str(REPO),
                    stdout=log.open("wb"),
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                )
            )

        def call(method, path, body=None, content_type="application/json"):
            data = body if isinstance(body, bytes) or body is None else json.dumps(body).encode()
            req = urllib.request.Request(
                f"http://127.0.0.1:{api_port}{path}",
                data=data,
                method=method,
                headers={"X-API-Key": key, "Content-Type": content_type},
            )
            with urllib.request.urlopen(req, timeout=10) as r:
                return json.load(r)

        def healthy():
            for p, log in zip(procs, logs, strict=True):
                assert p.poll() is None, f"{log.name} exited: {log.read_text()[-2000:]}"
            try:
                return call("GET", "/health")["status"] == "ok"
            except OSError:
                return False

        wait_until(healthy, 60, "fragcat serve (Celery mode) to be healthy")
        wait_until(lambda: all("ready." in log.read_text() for log in logs[1:3]), 60, "both workers")
        body, ctype = _multipart(
            {"length_unit": "m", "density_kg_m3": "7800", "name": "shell-box"},
            "mesh",
            "box.stl",
            box_stl((0.03, 0.02, 0.01)),
        )
        frag = call("POST", "/fragments", body, ctype)
        table = call("POST", f"/fragments/{frag['id']}/aero-databases", {"mach": [3.0], "step_deg": 15.0})
        point = call(
            "POST",
            "/fragments",
            {"name": "shell-point", "mass_kg": 0.05, "inertia_kg_m2": INERTIA, "center_of_mass_m": [0, 0, 0]},
        )
        ens = call(
            "POST",
            "/ensembles",
            {
                "fragment_id": point["id"],
                "n": 120,
                "seed": 5,
                "stop": {"horizontal_speed_m_s": 1500.0},
                "aero": {"kind": "constant_drag", "cd": 1.0, "reference_area_m2": 3e-4},
            },
        )
        wait_until(lambda: call("GET", table["url"])["status"] == "ready", 120, "the table (aero worker)")
        wait_until(
            lambda: call("GET", ens["url"])["status"] == "done", 120, "the ensemble (trajectories worker)"
        )
        assert call("GET", ens["url"])["n_done"] == 120
        listed = _run(env, "jobs", "list", "--json", "--limit", "500")
        assert listed.returncode == 0, listed.stderr
        rows = json.loads(listed.stdout)
        assert {r["queue"] for r in rows} == {"aero", "trajectories"} and {r["status"] for r in rows} == {
            "done"
        }
        assert "succeeded" in logs[1].read_text() and "succeeded" in logs[2].read_text()
        queues = {q["queue"]: q for q in call("GET", "/jobs/queues")["data"]}
        # 120 members on the default plan (sized from cost): the probe job 0-63 and the one beside
        # it, 64-119; nothing was left to plan
        assert queues["aero"]["done"] >= 2 and queues["trajectories"]["done"] == 2
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
        redis.stop()
        drop_database(host, port, name)


def test_a_misconfigured_fleet_is_refused_in_one_line(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("FRAGCAT_")}
    env.update(
        FRAGCAT_DATA_DIR=str(tmp_path),
        FRAGCAT_JOB_RUNNER="celery",
        FRAGCAT_BROKER_URL="redis://127.0.0.1:1/0",
    )
    for args, needle in (
        (["serve", "--port", str(free_port())], "needs PostgreSQL"),
        (["worker"], "FRAGCAT_DATABASE_URL=postgresql"),
        (["beat"], "PostgreSQL"),
        (["worker", "--queues", "cfd,trajectories"], "unknown queue"),
    ):
        r = _run(env, *args, timeout=60)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert needle in r.stderr and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)
        assert "serving on" not in r.stderr and "Traceback" not in r.stderr
