"""Which errors are retried, and how (issue 9 item 15, issue 10): exponential backoff with jitter,
a fixed attempt limit, the failed state naming the error; a missing blob file is permanent."""

from __future__ import annotations

import errno
import random

from sqlalchemy.exc import OperationalError

from services.catalog.db import session_scope
from services.catalog.jobs import service as jobs
from services.catalog.jobs.execute import execute_job, is_transient
from services.catalog.jobs.models import Job
from tests.services.test_jobs import _ensemble, iso  # noqa: F401


def test_transient_and_permanent_errors_are_told_apart():
    assert is_transient(OperationalError("SELECT 1", {}, Exception("server closed the connection")))
    assert is_transient(ConnectionResetError()) and is_transient(TimeoutError())
    assert is_transient(OSError(errno.EIO, "I/O error")) and is_transient(OSError(errno.ENOSPC, "full"))
    # a blob file that is not there will not appear by retrying; nor will a permission
    assert not is_transient(FileNotFoundError(errno.ENOENT, "no such blob"))
    assert not is_transient(PermissionError(errno.EACCES, "denied"))
    assert not is_transient(IsADirectoryError(errno.EISDIR, "a directory"))
    assert not is_transient(ValueError("bad stop condition")) and not is_transient(KeyError("x"))


def test_backoff_doubles_is_capped_and_jittered():
    rng = random.Random(1)
    for attempt in range(1, 12):
        nominal = min(60.0, 2.0 * 2 ** (attempt - 1))
        samples = [jobs.backoff_s(attempt, base_s=2.0, cap_s=60.0, rng=rng) for _ in range(200)]
        assert all(0.5 * nominal <= s < 1.5 * nominal for s in samples), (attempt, min(samples), max(samples))
        assert max(samples) - min(samples) > 0.5 * nominal, "jitter spreads workers that failed together"


def test_a_missing_blob_fails_the_job_at_once_naming_it(iso, tmp_path):  # noqa: F811
    """Before: OSError (FileNotFoundError included) was 'transient', so a lost blob was retried
    until the attempt limit. Now the batch whose coefficient table's blob is gone fails on its
    first attempt, naming the blob, and so does its ensemble."""
    from pathlib import Path

    from fragmodel.aero import build_table
    from fragmodel.geometry import Fragment as ScienceFragment
    from fragmodel.geometry.shapes import box
    from services.catalog.aero import service as aero
    from services.catalog.blobs.store import BlobStore, LocalBlobBackend
    from services.catalog.ensembles import creation as ensembles
    from services.catalog.ensembles import handlers
    from services.catalog.ensembles.models import Ensemble
    from services.catalog.fragments import service as fragments

    blobs = BlobStore(LocalBlobBackend(iso.blob_location))
    table = build_table(ScienceFragment.from_mesh(box((0.02, 0.01, 0.01)), 7800.0, name="b"), [3.0], 30.0)
    csv_path = tmp_path / "table.csv"
    table.to_csv(csv_path)
    with session_scope(iso.database_url_value) as s:
        frag, _ = fragments.create_from_mass_properties(
            session=s,
            fragment_in=fragments.MassPropertiesInput(
                name="lost-blob", mass_kg=0.0156, inertia_kg_m2=[[1e-6, 0, 0], [0, 6e-7, 0], [0, 0, 6e-7]],
                center_of_mass_m=[0, 0, 0],
            ),
        )
        db, _ = aero.import_csv(session=s, blobs=blobs, fragment=frag, data=csv_path.read_bytes())
        sha = db.table_sha256
        row, _, ids = ensembles.create_ensemble(
            session=s, blobs=blobs, fragment_id=frag.id, aero_database_id=db.id,
            tree={"n": 4, "seed": 77, "stop": {"horizontal_speed_m_s": 2000.0}, "label": "lost"},
            max_members=10, batch_size=4,
        )
        eid = row.id
    (Path(iso.blob_location) / sha[:2] / sha[2:]).unlink()  # the blob store lost the table
    handlers._SPECS.clear()
    aero._cached_table.cache_clear()
    outcome = execute_job(ids[0], iso)
    assert outcome.status == "failed", outcome
    with session_scope(iso.database_url_value) as s:
        job = s.get(Job, ids[0])
        ens = s.get(Ensemble, eid)
    assert job.status == "failed" and job.attempts == 1, "a missing blob is not retried"
    assert sha in job.error, job.error
    assert ens.status == "failed" and sha in ens.error
