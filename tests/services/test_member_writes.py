"""Issue 23: members written by COPY, jobs sized from a probe's measured cost, the summary read
straight from the driver, all on a real PostgreSQL database (and the SQLite path beside it).

What must not change: every stored value. The reference below is the per-row builder the
catalogue used before (``to_jsonable`` of one dict per member, sent through SQLAlchemy's JSON
type, i.e. ``json.dumps``): the column builder and the COPY path must store the same text.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from alembic import command
from sqlalchemy import select, text

from fragmodel.jsonsafe import to_jsonable
from services.catalog.blobs.store import BlobStore, LocalBlobBackend
from services.catalog.db import session_scope
from services.catalog.ensembles import creation
from services.catalog.ensembles.members import (
    MEMBER_JSON_COLUMNS,
    MEMBER_WRITE_COLUMNS,
    _member_rows,
    write_members,
)
from services.catalog.ensembles.models import Ensemble, TrajectoryMember
from services.catalog.ensembles.spec import _science
from services.catalog.ensembles.summaries import compute_summary
from services.catalog.fragments import service as fragments
from services.catalog.jobs.execute import execute_job
from services.catalog.jobs.models import Job
from services.catalog.settings import Settings
from tests.services.conftest import alembic_config, create_database, drop_database


def _reference_rows(ensemble_id, results, shas):
    """The catalogue's member rows as built before issue 23, one ``to_jsonable`` dict a member."""
    c = results.columns
    align = np.asarray(c["tumbling_alignment"], dtype=float).reshape(len(results), 3)
    out = []
    for i in range(len(results)):
        fp = np.asarray(c["final_position_m"][i], dtype=float)
        out.append(
            to_jsonable(
                {
                    "ensemble_id": ensemble_id,
                    "member_index": int(c["member_index"][i]),
                    "scale": c["scale"][i],
                    "initial_speed_m_s": c["initial_speed_m_s"][i],
                    "initial_angular_speed_rad_s": c["initial_angular_speed_rad_s"][i],
                    "stop_reason": str(c["stop_reason"][i]),
                    "time_s": c["time_s"][i],
                    "distance_m": c["distance_m"][i],
                    "steps": int(c["steps"][i]),
                    "mach_clamped_evaluations": int(c["mach_clamped_evaluations"][i]),
                    "tumbling_alignment_max_axis": align[i, 0],
                    "tumbling_alignment_mid_axis": align[i, 1],
                    "tumbling_alignment_min_axis": align[i, 2],
                    "final_speed_m_s": c["final_speed_m_s"][i],
                    "final_horizontal_speed_m_s": c["final_horizontal_speed_m_s"][i],
                    "final_angular_speed_rad_s": c["final_angular_speed_rad_s"][i],
                    "final_drift_m": c["final_drift_m"][i],
                    "tumbling": str(c["tumbling"][i] or ""),
                    "final_x_m": fp[0],
                    "final_y_m": fp[1],
                    "final_z_m": fp[2],
                    "initial_state": {
                        "position_m": c["initial_position_m"][i].tolist(),
                        "velocity_m_s": c["initial_velocity_m_s"][i].tolist(),
                        "quaternion": c["initial_quaternion"][i].tolist(),
                        "omega_body_rad_s": c["initial_omega_body_rad_s"][i].tolist(),
                    },
                    "final_state": {
                        "velocity_m_s": c["final_velocity_m_s"][i].tolist(),
                        "quaternion": c["final_quaternion"][i].tolist(),
                        "omega_body_rad_s": c["final_omega_body_rad_s"][i].tolist(),
                    },
                    "stations": {
                        "drift_m": c["station_drift_m"][i].tolist(),
                        "speed_m_s": c["station_speed_m_s"][i].tolist(),
                        "angular_speed_rad_s": c["station_angular_speed_rad_s"][i].tolist(),
                        "time_s": c["station_time_s"][i].tolist(),
                    },
                    "history_sha256": shas[i],
                }
            )
        )
    return out


@pytest.fixture(scope="module")
def iso(pg_server, tmp_path_factory):
    host, port = pg_server
    name = create_database(host, port)
    url = f"postgresql+psycopg://postgres@{host}:{port}/{name}"
    command.upgrade(alembic_config(url), "head")
    settings = Settings(
        database_url=url,
        blob_dir=str(tmp_path_factory.mktemp("writes-blobs")),
        job_executor="thread",
        max_ensemble_members=5000,
    )
    yield settings
    from services.catalog.db import dispose_engines

    dispose_engines()
    drop_database(host, port, name)


def _ensemble(settings, n, seed, batch_size=None, stations=(50.0, 400.0)):
    """An ensemble of an analytic-drag fragment whose farther drift station most members do not
    reach (NaN drifts: stored as null), created but not run."""
    blobs = BlobStore(LocalBlobBackend(settings.blob_location))
    with session_scope(settings.database_url_value) as s:
        frag, _ = fragments.create_from_mass_properties(
            session=s,
            fragment_in=fragments.MassPropertiesInput(
                name=f"writes-{seed}",
                mass_kg=0.05,
                inertia_kg_m2=[[5e-6, 0, 0], [0, 4e-6, 0], [0, 0, 3e-6]],
                center_of_mass_m=[0, 0, 0],
            ),
        )
        row, created, ids = creation.create_ensemble(
            session=s,
            blobs=blobs,
            fragment_id=frag.id,
            aero_database_id=None,
            tree={
                "n": n,
                "seed": seed,
                "stop": {"horizontal_speed_m_s": 2000.0},
                "aero": {"kind": "constant_drag", "cd": 1.0, "reference_area_m2": 3e-4},
                "output": {"drift_stations_m": list(stations)},
                "label": f"writes-{seed}",
            },
            max_members=settings.max_ensemble_members,
            batch_size=batch_size,
        )
        assert created
        spec = _science(session=s, blobs=blobs, ensemble=row, mesh=False)
        return row.id, ids, spec


def _flown(spec, indices):
    from fragmodel.ensemble.run import run_members

    return run_members(spec, indices=np.asarray(indices), workers=1, progress=False)


def test_column_builder_makes_the_rows_of_the_per_row_builder(iso):
    eid, _, spec = _ensemble(iso, n=40, seed=1)
    res = _flown(spec, range(40))
    assert np.isnan(res.columns["station_drift_m"]).any(), "the test needs members short of a station"
    shas = [None if i % 3 else f"{i:064x}" for i in range(40)]
    got, want = _member_rows(eid, res, shas), _reference_rows(eid, res, shas)
    assert got == want  # == on floats: the same values, NaN stored as None (null) in both
    for g, w in zip(got, want, strict=True):
        for name in MEMBER_JSON_COLUMNS:  # and the same JSON text
            assert json.dumps(g[name]) == json.dumps(w[name])
    assert tuple(got[0]) == MEMBER_WRITE_COLUMNS


def test_copy_writes_the_same_text_and_skips_stored_members(iso):
    eid, _, spec = _ensemble(iso, n=300, seed=2)
    res = _flown(spec, range(300))
    url = iso.database_url_value
    with session_scope(url) as s:
        assert write_members(s, eid, res.take(np.arange(0, 200)), [None] * 200) == 200
    with session_scope(url) as s:  # overlapping range: the stored 100..199 are skipped
        assert write_members(s, eid, res.take(np.arange(100, 300)), [None] * 200) == 100
    with pytest.raises(RuntimeError), session_scope(url) as s:  # a rolled-back write leaves nothing
        write_members(s, eid, res, [None] * 300)
        raise RuntimeError("the batch's finish failed")
    with session_scope(url) as s:
        stored = s.execute(
            text(
                "SELECT member_index, initial_state::text, final_state::text, stations::text, "
                "distance_m, tumbling_alignment_max_axis FROM trajectory_members "
                "WHERE ensemble_id = :e ORDER BY member_index"
            ),
            {"e": eid},
        ).all()
        assert [r[0] for r in stored] == list(range(300)), "every member exactly once"
        want = _reference_rows(eid, res, [None] * 300)
        for r, w in zip(stored, want, strict=True):
            assert r[1:4] == tuple(json.dumps(w[k]) for k in MEMBER_JSON_COLUMNS)
            assert r[4] == w["distance_m"]
            assert (r[5] is None and w["tumbling_alignment_max_axis"] is None) or r[5] == w[
                "tumbling_alignment_max_axis"
            ]


def test_a_concurrent_attempt_on_the_same_members_stores_each_once(iso):
    """Two attempts of one batch (an expired lease re-claimed while the first owner still runs):
    both see nothing stored and COPY straight into the table; the second blocks on the first's
    unique keys, fails with a unique violation when the first commits, and falls back to the
    staged ON CONFLICT path inside its savepoint: it inserts 0 and its transaction stays usable."""
    import threading

    from services.catalog.db import session_factory

    eid, _, spec = _ensemble(iso, n=50, seed=6)
    res = _flown(spec, range(50))
    sessions = session_factory(iso.database_url_value)
    first = sessions()
    first.begin()
    assert write_members(first, eid, res, [None] * 50) == 50  # not committed yet
    got = {}

    def second():
        with sessions.begin() as s:
            got["n"] = write_members(s, eid, res, [None] * 50)
            got["usable"] = s.scalar(text("SELECT 1"))

    t = threading.Thread(target=second)
    t.start()
    t.join(1.0)
    assert t.is_alive(), "the second attempt waits on the first's uncommitted keys"
    first.commit()
    first.close()
    t.join(30)
    assert got == {"n": 0, "usable": 1}
    with session_scope(iso.database_url_value) as s:
        n = s.scalar(text("SELECT count(*) FROM trajectory_members WHERE ensemble_id = :e"), {"e": eid})
    assert n == 50


def test_copy_on_sqlite_path_stores_the_same_rows(tmp_path):
    """The embedded default keeps the executemany INSERT; the same rows come back."""
    from services.catalog.db import get_engine

    url = f"sqlite:///{tmp_path / 'c.sqlite3'}"
    command.upgrade(alembic_config(url), "head")
    s = Settings(database_url=url, blob_dir=str(tmp_path / "blobs"), max_ensemble_members=5000)
    eid, _, spec = _ensemble(s, n=30, seed=3)
    res = _flown(spec, range(30))
    with session_scope(url) as ss:
        assert write_members(ss, eid, res, [None] * 30) == 30
        assert write_members(ss, eid, res, [None] * 30) == 0
    with session_scope(url) as ss:
        rows = ss.scalars(select(TrajectoryMember).where(TrajectoryMember.ensemble_id == eid)).all()
        want = {w["member_index"]: w for w in _reference_rows(eid, res, [None] * 30)}
        for r in rows:
            assert r.stations == want[r.member_index]["stations"]
            assert r.final_drift_m == want[r.member_index]["final_drift_m"]
    get_engine(url).dispose()


@pytest.mark.parametrize(
    ("start", "stop", "cost", "target", "cap"),
    [(128, 20_000, 1.5e-3, 1.5, 20_000), (64, 1000, 1e-4, 1.5, 20_000), (0, 100_000, 1e-5, 1.5, 5000),
     (128, 129, 1e-3, 1.5, 100), (10, 5000, 10.0, 1.5, 20_000)],
)  # fmt: skip
def test_plan_covers_the_range_once_with_jobs_of_the_target_cost(start, stop, cost, target, cap):
    ranges = creation.plan_sizes(start=start, stop=stop, member_cost_s=cost, target_s=target, max_members=cap)
    assert ranges[0][0] == start and ranges[-1][1] == stop
    assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:], strict=False)), "contiguous, no overlap"
    sizes = [b - a for a, b in ranges]
    full = max(creation.PROBE_MEMBERS, min(round(target / cost), cap, math.ceil((stop - start) / 8)))
    assert max(sizes) == min(full, stop - start)
    assert all(k >= creation.PROBE_MEMBERS for k in sizes[:-1]), "no job below two lane groups but the last"
    assert sizes == sorted(sizes, reverse=True), "the last jobs shrink: the workers finish together"


def test_a_cost_planned_ensemble_lands_every_member_once_as_flown(iso):
    """The default: a probe job of 64 members, a second beside it, the rest planned by the probe
    in one transaction with its members; the stored members are those run_members flies."""
    n = 1500
    eid, ids, spec = _ensemble(iso, n=n, seed=4)
    with session_scope(iso.database_url_value) as s:
        first = [s.get(Job, i).payload for i in ids]
    assert first == [
        {"start": 0, "stop": 64, "plan_from": 128, "plan_until": n},
        {"start": 64, "stop": 128},
    ]
    assert execute_job(ids[1], iso).status == "done"  # the second lands before the probe: no harm
    out = execute_job(ids[0], iso)
    assert out.status == "done" and out.follow_ups, "the probe planned the rest"
    for j in out.follow_ups:
        assert execute_job(j, iso).status == "done"
        assert execute_job(j, iso).status == "skipped", "a redelivered job does nothing"
    with session_scope(iso.database_url_value) as s:
        e = s.get(Ensemble, eid)
        assert (e.status, e.n_done) == ("done", n)
        planned = s.scalars(select(Job).where(Job.ensemble_id == eid))
        payloads = sorted((j.payload["start"], j.payload["stop"]) for j in planned)
        assert payloads[0] == (0, 64) and payloads[-1][1] == n
        assert all(a[1] == b[0] for a, b in zip(payloads, payloads[1:], strict=False)), "a partition of 0..n"
        stored = s.execute(
            select(TrajectoryMember.member_index, TrajectoryMember.distance_m, TrajectoryMember.stations)
            .where(TrajectoryMember.ensemble_id == eid)
            .order_by(TrajectoryMember.member_index)
        ).all()
        summary = compute_summary(session=s, ensemble=e)
    assert [r[0] for r in stored] == list(range(n))
    res = _flown(spec, range(n))
    want = _reference_rows(eid, res, [None] * n)
    assert [r[1] for r in stored] == [w["distance_m"] for w in want], "bit for bit what the library flies"
    assert [r[2] for r in stored] == [w["stations"] for w in want]
    assert e.summary["n"] == n and e.summary["distance_m"] == summary["distance_m"]


def test_summary_from_the_driver_equals_the_orm_rows(iso):
    """compute_summary reads the members straight from psycopg's cursor (and the station drifts in
    one JSON decode): the same summary as the library's summarize on the flown members."""
    from fragmodel.ensemble.summary import SummaryOptions, summarize

    n = 200
    eid, _, spec = _ensemble(iso, n=n, seed=5)
    res = _flown(spec, range(n))
    with session_scope(iso.database_url_value) as s:
        write_members(s, eid, res, [None] * n)
    with session_scope(iso.database_url_value) as s:
        got = compute_summary(session=s, ensemble=s.get(Ensemble, eid))
    want = to_jsonable(summarize(res, stations_m=res.stations_m, options=SummaryOptions()), nonfinite="null")
    for key in ("n", "stop_reasons", "lateral_drift", "histogram", "distance_m", "time_s", "final_drift_m"):
        assert got[key] == want[key], key


def test_an_extension_is_planned_from_its_own_probe_and_equals_a_fresh_ensemble(iso):
    """extend(n -> n + k) on the default plan: a probe at n, a second job beside it, the rest
    planned; members 0..n+k-1 exactly once, each what the library flies for its index."""
    n, k = 300, 900
    eid, ids, spec = _ensemble(iso, n=n, seed=7)

    def run_all(job_ids):
        pending = list(job_ids)
        while pending:
            out = execute_job(pending.pop(0), iso)
            assert out.status == "done"
            pending += out.follow_ups

    run_all(ids)
    with session_scope(iso.database_url_value) as s:
        new = creation.extend_ensemble(
            session=s, ensemble=s.get(Ensemble, eid), additional=k, max_members=5000, batch_size=None
        )
        first = [s.get(Job, i).payload for i in new]
    assert first == [
        {"start": n, "stop": n + 64, "plan_from": n + 128, "plan_until": n + k},
        {"start": n + 64, "stop": n + 128},
    ]
    run_all(new)
    with session_scope(iso.database_url_value) as s:
        e = s.get(Ensemble, eid)
        assert (e.status, e.n_done, e.summary["n"]) == ("done", n + k, n + k)
        stored = s.execute(
            select(TrajectoryMember.member_index, TrajectoryMember.final_x_m)
            .where(TrajectoryMember.ensemble_id == eid)
            .order_by(TrajectoryMember.member_index)
        ).all()
    assert [r[0] for r in stored] == list(range(n + k))
    fresh = _flown(spec, range(n + k))
    assert [r[1] for r in stored] == [float(x) for x in fresh.columns["final_position_m"][:, 0]]


def _same_results(a, b) -> None:
    assert len(a) == len(b)
    assert list(a.columns) == list(b.columns)
    for name in a.columns:
        x, y = np.asarray(a.columns[name]), np.asarray(b.columns[name])
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), name  # bit for bit, NaN where NaN
        else:
            assert x.tolist() == y.tolist(), name
    assert np.array_equal(a.stations_m, b.stations_m)


@pytest.mark.parametrize("dialect", ["postgresql", "sqlite"])
def test_exports_read_from_the_driver_equal_the_orm_rows(iso, tmp_path, dialect):
    """stored_results (the exports' and figures' reader: columns straight from the driver, each
    JSON column decoded in one call) builds exactly what member_results builds from ORM rows,
    for filters, both sort directions, offsets and limits."""
    from services.catalog.ensembles.members import (
        list_members,
        member_conditions,
        member_results,
        stored_results,
    )

    settings = iso
    if dialect == "sqlite":
        url = f"sqlite:///{tmp_path / 'e.sqlite3'}"
        command.upgrade(alembic_config(url), "head")
        settings = Settings(database_url=url, blob_dir=str(tmp_path / "blobs"), max_ensemble_members=5000)
    eid, _, spec = _ensemble(settings, n=120, seed=8)
    res = _flown(spec, range(120))
    with session_scope(settings.database_url_value) as s:
        write_members(s, eid, res, [None] * 120)
    with session_scope(settings.database_url_value) as s:
        e = s.get(Ensemble, eid)
        cases = [
            ({}, "member_index", 0, None),
            ({"distance_min_m": float(np.median(res.columns["distance_m"]))}, "-distance_m", 3, 20),
            ({"stop_reason": "horizontal_speed"}, "final_drift_m", 0, 7),
        ]
        for filters, sort, offset, limit in cases:
            cond = member_conditions(ensemble_id=eid, **filters)
            rows, _ = list_members(session=s, conditions=cond, sort=sort, offset=offset, limit=limit)
            want = member_results(ensemble=e, rows=rows)
            got = stored_results(
                session=s, ensemble=e, conditions=cond, sort=sort, offset=offset, limit=limit
            )
            _same_results(got, want)
        beyond = member_conditions(ensemble_id=eid, index_min=10**6)
        empty = stored_results(session=s, ensemble=e, conditions=beyond)
        assert len(empty) == 0
    if dialect == "sqlite":
        from services.catalog.db import get_engine

        get_engine(settings.database_url_value).dispose()
