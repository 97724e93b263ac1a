"""The small merges of issue 11 keep the behaviour of the copies they replace.

- ``services.api.common.queued``: the "commit, submit after commit, 202 + Location" tail of the
  routes that queue jobs (aero databases, ensembles, extend);
- ``services.catalog.db.committing``: the commit/rollback/close block of ``db.session_scope`` and
  of the API's per-request session ``deps.get_session``;
- ``services.catalog.db.insert_or_skip``: the PostgreSQL/SQLite ``ON CONFLICT DO NOTHING`` insert
  (jobs, blobs, trajectory members);
- ``fragments.service._insert`` on ``db.add_unless_hashed``: a concurrent identical submission
  gets the first row, its tags once, and the caller's transaction stays usable.
"""

from __future__ import annotations

import pytest
from fastapi import BackgroundTasks, Response
from sqlalchemy import func, select

# ------------------------------------------------------------------------------ fakes


class _Session:
    def __init__(self, log: list, fail_commit: bool = False):
        self.log, self.fail_commit = log, fail_commit

    def commit(self):
        self.log.append("commit")
        if self.fail_commit:
            raise RuntimeError("commit failed")

    def rollback(self):
        self.log.append("rollback")

    def close(self):
        self.log.append("close")


class _Runner:
    def __init__(self, log: list):
        self.log = log

    def submit(self, ids):
        self.log.append(("submit", ids))


class _Public:
    def __init__(self, row, log):
        log.append("public")
        self.url = f"/things/{row}"


# ------------------------------------------------------------------------------ queued


@pytest.mark.parametrize("created", [True, False])
def test_queued_commits_before_it_builds_the_answer_and_submits_after_the_response(created):
    from services.api.common import queued

    log: list = []
    background, response = BackgroundTasks(), Response()
    out = queued(
        lambda row: _Public(row, log),
        7,
        response,
        session=_Session(log),
        background=background,
        runner=_Runner(log),
        job_ids=(3, 4),
        created=created,
    )
    assert log == ["commit", "public"], "commit first, nothing submitted before the response"
    assert response.status_code == (202 if created else 200)
    assert response.headers["Location"] == out.url == "/things/7"
    assert len(background.tasks) == 1, "one publish for the whole batch"
    task = background.tasks[0]
    task.func(*task.args, **task.kwargs)
    assert log[-1] == ("submit", [3, 4]), "the ids as a list"


def test_queued_without_jobs_schedules_nothing_and_a_failed_commit_answers_nothing():
    from services.api.common import queued

    log: list = []
    background, response = BackgroundTasks(), Response()
    queued(
        lambda row: _Public(row, log),
        1,
        response,
        session=_Session(log),
        background=background,
        runner=_Runner(log),
        job_ids=[],
    )
    assert background.tasks == [] and response.status_code == 202
    log.clear()
    background = BackgroundTasks()
    with pytest.raises(RuntimeError, match="commit failed"):
        queued(
            lambda row: _Public(row, log),
            1,
            Response(),
            session=_Session(log, fail_commit=True),
            background=background,
            runner=_Runner(log),
            job_ids=[1],
        )
    assert log == ["commit"] and background.tasks == [], "no job handed out for a lost commit"


def test_the_queueing_routes_answer_202_with_location_and_200_on_a_repeat(client):
    """The three routes that use the tail, over HTTP: an analytic-aero ensemble (no table to
    wait for), its repeat, and an extension."""
    r = client.post(
        "/fragments",
        json={
            "name": "merge-tail",
            "mass_kg": 0.045,
            "inertia_kg_m2": [[2e-6, 0, 0], [0, 3e-6, 0], [0, 0, 4e-6]],
            "center_of_mass_m": [0, 0, 0],
            "characteristic_length_m": 0.04,
        },
    )
    assert r.status_code in (200, 201), r.text
    fid = r.json()["id"]
    body = {
        "fragment_id": fid,
        "n": 2,
        "seed": 11,
        "stop": {"distance_m": 5.0},
        "aero": {"kind": "constant_drag", "cd": 1.0, "reference_area_m2": 1e-3},
    }
    first = client.post("/ensembles", json=body)
    assert first.status_code == 202, first.text
    assert first.headers["Location"] == first.json()["url"]
    again = client.post("/ensembles", json=body)
    assert again.status_code == 200, again.text
    assert again.headers["Location"] == first.headers["Location"]
    ext = client.post(f"{first.json()['url']}/extend", json={"additional": 1})
    assert ext.status_code == 202, ext.text
    assert ext.headers["Location"] == first.json()["url"] and ext.json()["n_requested"] == 3


# ------------------------------------------------------------------------------ committing


def test_committing_commits_on_success_and_rolls_back_on_any_error():
    from services.catalog.db import committing

    log: list = []
    with committing(_Session(log)) as s:
        assert isinstance(s, _Session)
    assert log == ["commit", "close"]
    for exc in (ValueError("bad"), KeyboardInterrupt()):
        log.clear()
        with pytest.raises(type(exc)), committing(_Session(log)):
            raise exc
        assert log == ["rollback", "close"], type(exc)
    log.clear()
    with pytest.raises(RuntimeError), committing(_Session(log, fail_commit=True)):
        pass
    assert log == ["commit", "rollback", "close"], "a failed commit is rolled back too"


def test_the_request_session_is_the_same_block():
    """``deps.get_session`` (a FastAPI yield dependency): commit when the route returns, rollback
    when the route raises (FastAPI throws the error into the generator)."""
    from types import SimpleNamespace

    from services.api.deps import get_session

    log: list = []
    request = SimpleNamespace(app=SimpleNamespace(state=SimpleNamespace(sessions=lambda: _Session(log))))
    gen = get_session(request)
    next(gen)
    with pytest.raises(StopIteration):
        next(gen)
    assert log == ["commit", "close"]
    log.clear()
    gen = get_session(request)
    next(gen)
    with pytest.raises(LookupError):
        gen.throw(LookupError("route failed"))
    assert log == ["rollback", "close"]


# ------------------------------------------------------------------------------ insert_or_skip


def test_insert_or_skip_compiles_on_conflict_do_nothing_for_both_dialects():
    from sqlalchemy.dialects import postgresql, sqlite

    from services.catalog.blobs.models import Blob
    from services.catalog.db import insert_or_skip

    class _Bind:
        def __init__(self, name):
            self.dialect = SimpleDialect(name)

    class SimpleDialect:
        def __init__(self, name):
            self.name = name

    class _S:
        def __init__(self, name):
            self._bind = _Bind(name)

        def get_bind(self):
            return self._bind

    for name, dialect in (("postgresql", postgresql.dialect()), ("sqlite", sqlite.dialect())):
        stmt = insert_or_skip(_S(name), Blob, index_elements=["sha256"]).values(
            sha256="a" * 64, size_bytes=1, media_type="x"
        )
        sql = str(stmt.compile(dialect=dialect))
        assert "ON CONFLICT (sha256) DO NOTHING" in sql, (name, sql)


def test_insert_or_skip_skips_conflicting_rows_on_postgresql(database_url):
    """Jobs by input hash and blobs by sha256: a second insert of the same key is skipped and
    returns no row; the first row is unchanged."""
    from services.catalog.blobs.models import Blob
    from services.catalog.db import insert_or_skip, session_scope
    from services.catalog.jobs import service as jobs

    sha = "f0" * 32
    with session_scope(database_url) as s:
        for size in (1, 2):
            s.execute(
                insert_or_skip(s, Blob, index_elements=["sha256"]).values(
                    sha256=sha, size_bytes=size, media_type="application/octet-stream"
                )
            )
        assert s.scalar(select(func.count()).select_from(Blob).where(Blob.sha256 == sha)) == 1
        assert s.scalar(select(Blob.size_bytes).where(Blob.sha256 == sha)) == 1, "the first row stays"
        digest = "e1" * 32
        a = jobs.enqueue(session=s, kind="aero_assemble", input_hash=digest, payload={"x": 1})
        b = jobs.enqueue(session=s, kind="aero_assemble", input_hash=digest, payload={"x": 2})
        assert a[1] is True and b == (a[0], False), (a, b)
        s.rollback()


# ------------------------------------------------------------------------------ fragments._insert


def test_a_racing_identical_fragment_gets_the_first_row_and_its_tags_once(database_url, monkeypatch):
    """The pre-check misses the row (as when two identical submissions race): the insert itself
    finds the first row by the unique hash, the transaction stays usable, the tags exist once."""
    from services.catalog.db import session_scope
    from services.catalog.fragments import service as fragments
    from services.catalog.fragments.models import FragmentTag

    fin = fragments.MassPropertiesInput(
        name="racing",
        mass_kg=0.0123,
        inertia_kg_m2=[[2e-6, 0, 0], [0, 2.5e-6, 0], [0, 0, 3e-6]],
        center_of_mass_m=[0, 0, 0],
        characteristic_length_m=0.02,
        tags=("race", "merge", "race"),
    )
    with session_scope(database_url) as s:
        first, created = fragments.create_from_mass_properties(session=s, fragment_in=fin)
        assert created and sorted(t.tag for t in first.tags) == ["merge", "race"]
        first_id = first.id
    monkeypatch.setattr(fragments, "_existing", lambda session, digest: None)
    with session_scope(database_url) as s:
        again, created = fragments.create_from_mass_properties(session=s, fragment_in=fin)
        assert not created and again.id == first_id
        n_tags = s.scalar(
            select(func.count()).select_from(FragmentTag).where(FragmentTag.fragment_id == first_id)
        )
        assert n_tags == 2, "the tags of the first row, once"
    with session_scope(database_url) as s:
        s.delete(s.get(type(again), first_id))


def test_blob_put_is_idempotent_through_insert_or_skip(database_url, tmp_path):
    """``BlobStore.put`` (the third user of the one insert): the same bytes twice, one row."""
    from services.catalog.blobs.models import Blob
    from services.catalog.blobs.store import BlobStore, LocalBlobBackend
    from services.catalog.db import session_scope

    store = BlobStore(LocalBlobBackend(tmp_path))
    with session_scope(database_url) as s:
        a = store.put(session=s, data=b"issue 11 merge", media_type="text/plain")
        b = store.put(session=s, data=b"issue 11 merge", media_type="text/plain")
        assert a == b
        assert s.scalar(select(func.count()).select_from(Blob).where(Blob.sha256 == a)) == 1
        s.rollback()
