# ruff: noqa: E402, E501, E731  - an operator script: it imports the client it has just generated
"""Run: .venv/bin/python bench/operator_run.py

Operator run: fragcat serve (Celery) + 2 workers + beat from the shell, a generated client
submits 4 ensembles (>1,000 jobs on the default cost plan with a short job target), one worker
kill -9'd mid-campaign and started again; exactly-once checked in the database."""

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

sys.path.insert(0, "/work/main")
from tests.client.test_generated_client import GENERATOR_CONFIG
from tests.services.conftest import create_database
from tests.worker.conftest import FRAGCAT, REPO, RedisServer, free_port, wait_until

tmp = Path(tempfile.mkdtemp(prefix="op-"))
name = create_database("127.0.0.1", 5432)
redis = RedisServer()
env = {k: v for k, v in os.environ.items() if not k.startswith("FRAGCAT_")}
env.update(
    FRAGCAT_DATABASE_URL=f"postgresql://postgres@127.0.0.1:5432/{name}",
    FRAGCAT_BLOB_DIR=str(tmp / "blobs"),
    FRAGCAT_BROKER_URL=redis.url,
    FRAGCAT_JOB_RUNNER="celery",
    FRAGCAT_ENSEMBLE_JOB_TARGET_S="0.05",
    FRAGCAT_MAX_ENSEMBLE_MEMBERS="100000",
    PYTHONUNBUFFERED="1",
)
run = lambda *a: subprocess.run([FRAGCAT, *a], env=env, cwd=REPO, capture_output=True, text=True)
assert run("db", "upgrade").returncode == 0
key = json.loads(run("apikey", "create", "--name", "op", "--json").stdout)["key"]
port = free_port()
procs = {}


def start(tag, *args):
    procs[tag] = subprocess.Popen(
        [FRAGCAT, *args],
        env=env,
        cwd=REPO,
        stdout=(tmp / f"{tag}.log").open("ab"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


start("serve", "serve", "--port", str(port), "--log-level", "warning")
start("w1", "worker", "--queues", "trajectories,aero", "--concurrency", "1")
start("w2", "worker", "--queues", "trajectories,aero", "--concurrency", "1")
start("beat", "beat")
base = f"http://127.0.0.1:{port}"


def health():
    try:
        return json.load(urllib.request.urlopen(base + "/health", timeout=3))["status"] == "ok"
    except OSError:
        return False


wait_until(health, 60, "serve")
(tmp / "openapi.json").write_text(urllib.request.urlopen(base + "/openapi.json").read().decode())
(tmp / "config.yaml").write_text(GENERATOR_CONFIG)
gen = subprocess.run(
    [
        str(REPO / ".venv/bin/openapi-python-client"),
        "generate",
        "--path",
        str(tmp / "openapi.json"),
        "--output-path",
        str(tmp / "gen"),
        "--meta",
        "setup",
        "--config",
        str(tmp / "config.yaml"),
    ],
    capture_output=True,
    text=True,
)
assert gen.returncode == 0, gen.stdout + gen.stderr
sys.path.insert(0, str(tmp / "gen"))
from fragment_trajectory_catalogue_client import AuthenticatedClient
from fragment_trajectory_catalogue_client.api.aero_databases import create_aero_database, get_aero_database
from fragment_trajectory_catalogue_client.api.ensembles import create_ensemble, get_ensemble
from fragment_trajectory_catalogue_client.api.fragments import upload_fragment
from fragment_trajectory_catalogue_client.models import (
    AeroDatabaseCreate,
    EnsembleCreate,
    UploadFragmentBody,
    UploadFragmentBodyLengthUnit,
)
from fragment_trajectory_catalogue_client.types import File

from fragmodel.geometry import example_fragment_path

c = AuthenticatedClient(base_url=base, token=key, prefix="", auth_header_name="X-API-Key", timeout=60)
frag = upload_fragment.sync(  # the stock generated client, unpatched (issue 25, item 6)
    client=c,
    body=UploadFragmentBody(
        mesh=File(payload=open(example_fragment_path(), "rb"), file_name="example.stl"),
        length_unit=UploadFragmentBodyLengthUnit.MM,
        density_kg_m3=7800.0,
        name="op",
    ),
)
table = create_aero_database.sync(
    frag.id, client=c, body=AeroDatabaseCreate.from_dict({"mach": [3.0, 6.0], "step_deg": 10.0})
)
wait_until(lambda: get_aero_database.sync(frag.id, table.id, client=c).status == "ready", 300, "table")
t0 = time.monotonic()
ens = [
    create_ensemble.sync(
        client=c,
        body=EnsembleCreate.from_dict(
            {
                "fragment_id": frag.id,
                "aero_database_id": table.id,
                "n": 20000,
                "seed": 40 + k,
                "stop": {"horizontal_speed_m_s": 1000.0},
                "integrator": {"method": "rk4", "dt_s": 1e-5},
            }
        ),
    )
    for k in range(4)
]
print("submitted", [e.id for e in ens], flush=True)
wait_until(lambda: sum(get_ensemble.sync(e.id, client=c).n_done for e in ens) > 30000, 600, "a third done")
os.killpg(procs["w1"].pid, signal.SIGKILL)
procs["w1"].wait()
print(
    f"t={time.monotonic() - t0:.0f} s: kill -9 of worker 1 at",
    sum(get_ensemble.sync(e.id, client=c).n_done for e in ens),
    "members",
    flush=True,
)
time.sleep(3)
start("w1b", "worker", "--queues", "trajectories,aero", "--concurrency", "1")
wait_until(
    lambda: all(get_ensemble.sync(e.id, client=c).status in ("done", "failed") for e in ens),
    1200,
    "done",
    interval_s=1,
)
print(
    f"t={time.monotonic() - t0:.0f} s: statuses",
    [get_ensemble.sync(e.id, client=c).status for e in ens],
    flush=True,
)
import psycopg

with psycopg.connect(host="127.0.0.1", port=5432, user="postgres", dbname=name) as conn:
    rows = conn.execute(
        "SELECT ensemble_id, count(*), count(DISTINCT member_index), min(member_index), max(member_index) FROM trajectory_members GROUP BY ensemble_id ORDER BY 1"
    ).fetchall()
    jobs = conn.execute(
        "SELECT status, count(*), max(attempts) FROM jobs WHERE kind='ensemble_batch' GROUP BY status"
    ).fetchall()
    retried = conn.execute(
        "SELECT count(*) FROM jobs WHERE kind='ensemble_batch' AND attempts > 1"
    ).fetchone()[0]
    audit = conn.execute(
        "SELECT key_name, method, status_code, count(*) FROM audit_log GROUP BY 1, 2, 3 ORDER BY 1, 2, 3"
    ).fetchall()
    owners = conn.execute("SELECT DISTINCT owner_key FROM ensembles").fetchall()
print("members per ensemble (id, rows, distinct, min, max):", rows)
print("batch jobs (status, count, max attempts):", jobs, "; re-run after the kill:", retried)
print("audit log (key, method, status, count):", audit, "; ensembles' owners:", owners)
for p in procs.values():
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGTERM)
redis.stop()
