"""Member queries of an ensemble: filters, sorting, one member, its history, the stored rows
as a ``fragmodel.ensemble.results.MemberResults`` (exports), and the rows a batch inserts.

A batch inserts its members with ``ON CONFLICT (ensemble_id, member_index) DO NOTHING``
(:func:`write_members`: COPY through a staging table on PostgreSQL, executemany on SQLite).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from services.catalog.blobs.store import BlobStore
from services.catalog.ensembles.models import Ensemble, TrajectoryMember
from services.catalog.errors import Invalid, NotFound

# fragmodel (geometry: trimesh and scipy; aero: numba; ensemble) is imported inside the functions that
# use it, not here: this module is loaded when every API and worker process starts, and module-level
# science imports measured +3.6 s to `fragcat serve` answering /health (10.3 s instead of 6.7 s) and
# an embedded restart resuming its batches after 18-21 s instead of < 15 s
# (tests/services/test_runner_scale.py). `fragcat --help` loads none of it either way.
if TYPE_CHECKING:  # annotations only
    from fragmodel.ensemble.results import MemberResults

INSERT_ROWS = 500  # members per INSERT statement (~25 parameters each)
MEMBER_FILTERS = ("stop_reason", "tumbling")
#: Values of the member filter ``tumbling`` (``fragmodel.ensemble.tumbling`` classes; unclassified
#: members, e.g. of an ensemble without histories, have an empty class).
TUMBLING_FILTER = {"max": "max", "min": "min", "other": "other", "unclassified": ""}
MEMBER_SORTABLE = (
    "member_index",
    "distance_m",
    "time_s",
    "final_speed_m_s",
    "final_angular_speed_rad_s",
    "final_drift_m",
    "initial_angular_speed_rad_s",
)


def member_conditions(
    *,
    ensemble_id: int,
    stop_reason: str | None = None,
    tumbling: str | None = None,
    distance_min_m: float | None = None,
    distance_max_m: float | None = None,
    index_min: int | None = None,
    index_max: int | None = None,
) -> list:
    cond = [TrajectoryMember.ensemble_id == ensemble_id]
    if stop_reason is not None:
        cond.append(TrajectoryMember.stop_reason == stop_reason)
    if tumbling is not None:
        if tumbling not in TUMBLING_FILTER:
            raise Invalid(
                f"unknown tumbling class {tumbling!r}; use one of {', '.join(TUMBLING_FILTER)}",
                field="tumbling",
            )
        cond.append(TrajectoryMember.tumbling == TUMBLING_FILTER[tumbling])
    if distance_min_m is not None:
        cond.append(TrajectoryMember.distance_m >= distance_min_m)
    if distance_max_m is not None:
        cond.append(TrajectoryMember.distance_m <= distance_max_m)
    if index_min is not None:
        cond.append(TrajectoryMember.member_index >= index_min)
    if index_max is not None:
        cond.append(TrajectoryMember.member_index <= index_max)
    return cond


def _member_order(sort: str) -> tuple:
    """The ORDER BY of a member listing: ``sort`` (``-`` prefix: descending), then the index."""
    key = sort.lstrip("-")
    if key not in MEMBER_SORTABLE:
        raise Invalid(
            f"cannot sort members by {sort!r}; use one of {', '.join(MEMBER_SORTABLE)}", field="sort"
        )
    column = getattr(TrajectoryMember, key)
    return (column.desc() if sort.startswith("-") else column.asc(), TrajectoryMember.member_index)


def list_members(
    *, session: Session, conditions: list, sort: str = "member_index", offset: int = 0, limit: int | None = 50
) -> tuple[list[TrajectoryMember], int]:
    order = _member_order(sort)
    count = session.scalar(select(func.count()).select_from(TrajectoryMember).where(*conditions))
    q = select(TrajectoryMember).where(*conditions).order_by(*order).offset(offset)
    if limit is not None:
        q = q.limit(limit)
    return list(session.scalars(q)), int(count or 0)


def get_member(*, session: Session, ensemble_id: int, member_index: int) -> TrajectoryMember:
    row = session.scalar(
        select(TrajectoryMember).where(
            TrajectoryMember.ensemble_id == ensemble_id, TrajectoryMember.member_index == member_index
        )
    )
    if row is None:
        raise NotFound(
            f"member {member_index} of ensemble {ensemble_id} not found (not computed yet, or beyond n)"
        )
    return row


def stations_of(ensemble: Ensemble) -> list[float]:
    return [float(x) for x in ensemble.spec.get("output", {}).get("drift_stations_m", [])]


#: Where each vector column of ``fragmodel.ensemble.results.MEMBER_COLUMNS`` is stored in a
#: member row: a JSON object and its key, or the row's own columns.
_STORED_VECTORS = {
    "initial_position_m": ("initial_state", "position_m"),
    "initial_velocity_m_s": ("initial_state", "velocity_m_s"),
    "initial_quaternion": ("initial_state", "quaternion"),
    "initial_omega_body_rad_s": ("initial_state", "omega_body_rad_s"),
    "final_position_m": ("final_x_m", "final_y_m", "final_z_m"),
    "final_velocity_m_s": ("final_state", "velocity_m_s"),
    "final_quaternion": ("final_state", "quaternion"),
    "final_omega_body_rad_s": ("final_state", "omega_body_rad_s"),
    "tumbling_alignment": (
        "tumbling_alignment_max_axis",
        "tumbling_alignment_mid_axis",
        "tumbling_alignment_min_axis",
    ),
}
_STORED_STATIONS = {
    "station_drift_m": "drift_m",
    "station_speed_m_s": "speed_m_s",
    "station_angular_speed_rad_s": "angular_speed_rad_s",
    "station_time_s": "time_s",
}
_INTEGER_COLUMNS = ("member_index", "steps", "mach_clamped_evaluations")
_TEXT_COLUMNS = ("case", "stop_reason", "tumbling")


def member_results(*, ensemble: Ensemble, rows: list[TrajectoryMember]) -> MemberResults:
    """The stored rows as a ``fragmodel.ensemble.results.MemberResults`` (for CSV/Parquet export;
    :func:`stored_results` reads the same without ORM rows)."""
    return _results_of(ensemble, len(rows), lambda c: [getattr(r, c) for r in rows])


def _results_of(ensemble: Ensemble, n: int, stored: Callable[[str], Sequence]) -> MemberResults:
    """``MemberResults`` of ``n`` stored members, ``stored(column)`` giving a stored column's
    ``n`` values (the JSON columns decoded to dicts).

    Built column by column from the library's one list, ``MEMBER_COLUMNS``, so the export has
    every column ``fragmodel study`` writes; a library column this catalogue does not store is a
    RuntimeError here, not a silently shorter file.
    """

    from fragmodel.ensemble.results import MEMBER_COLUMNS, STATION_COLUMNS, VECTOR_COLUMNS, MemberResults

    k = len(stations_of(ensemble))

    def column(name: str) -> np.ndarray:
        if name == "case":
            return np.array([ensemble.spec.get("label", "ensemble")] * n, dtype=object)
        if name in VECTOR_COLUMNS:
            where = _STORED_VECTORS[name]
            if len(where) == 2:
                values = [o[where[1]] for o in stored(where[0])]
            else:
                values = list(zip(*(stored(c) for c in where), strict=True))
            return np.array(values, dtype=float).reshape(n, VECTOR_COLUMNS[name])
        if name in STATION_COLUMNS:
            key = _STORED_STATIONS[name]
            per_station = [o.get(key, [math.nan] * k) for o in stored("stations")]
            return np.array(per_station, dtype=float).reshape(n, k)
        scalars = stored(name)
        if name in _INTEGER_COLUMNS:
            return np.array([0 if v is None else v for v in scalars], dtype=np.int64)
        if name in _TEXT_COLUMNS:
            return np.array(scalars, dtype=object)
        return np.array(scalars, dtype=float)

    cols = {}
    for name in MEMBER_COLUMNS:
        try:
            cols[name] = column(name)
        except (KeyError, AttributeError):
            raise RuntimeError(
                f"member column {name!r} of fragmodel.ensemble.results.MEMBER_COLUMNS is not stored "
                "by the catalogue (TrajectoryMember and member_columns need it)"
            ) from None
    return MemberResults(cols, np.array(stations_of(ensemble), dtype=float))


@contextmanager
def driver_errors(statement: str) -> Iterator[None]:
    """Raise the driver's errors of a block that uses psycopg directly (COPY, a plain fetch) as
    SQLAlchemy's, as every other statement's are: a lock or statement timeout, a lost
    connection is then ``sqlalchemy.exc.OperationalError``, which the job machinery retries
    (``jobs.execute.is_transient``); seen: a lock timeout inside the COPY failed its job at once."""
    import psycopg
    from sqlalchemy.exc import DBAPIError

    try:
        yield
    except psycopg.Error as exc:
        raise DBAPIError.instance(statement, None, exc, psycopg.Error) from exc


def fetch_plain(session: Session, query) -> list[tuple]:
    """The rows of a Core ``select`` of plain columns as tuples. On PostgreSQL straight from the
    driver's cursor: SQLAlchemy's row objects cost ~1 s of the ~3 s a summary of 10^5 members
    took (the selected types need no result processing there: floats, integers, text)."""
    if session.get_bind().dialect.name != "postgresql":
        return [tuple(r) for r in session.execute(query).all()]
    compiled = query.compile(dialect=session.get_bind().dialect)
    raw = session.connection().connection.driver_connection
    with driver_errors(str(compiled)), raw.cursor() as cur:  # type: ignore[union-attr]
        cur.execute(str(compiled), compiled.params)
        return cur.fetchall()


def _json_rows(texts, n: int) -> list[dict]:
    """Each row's JSON object text (None: SQL NULL, an empty object) decoded in one ``json.loads``."""
    import json

    if n == 0:
        return []
    return json.loads("[" + ",".join("{}" if t is None else t for t in texts) + "]")


def stored_results(
    *,
    session: Session,
    ensemble: Ensemble,
    conditions: list,
    sort: str = "member_index",
    offset: int = 0,
    limit: int | None = None,
) -> MemberResults:
    """The members :func:`list_members` selects, as :func:`member_results` builds them, read
    column by column straight from the driver with each JSON column decoded in one call: the
    exports and figures of a 250,000-member ensemble spent ~90 us a member building ORM rows
    (a CSV export took 31 s, docs/benchmarks.md issue 23)."""
    from sqlalchemy import Text, cast

    names = [c for c in MEMBER_WRITE_COLUMNS if c not in ("ensemble_id", "history_sha256")]
    selected = [
        cast(getattr(TrajectoryMember, c), Text) if c in MEMBER_JSON_COLUMNS else getattr(TrajectoryMember, c)
        for c in names
    ]
    q = select(*selected).where(*conditions).order_by(*_member_order(sort)).offset(offset)
    if limit is not None:
        q = q.limit(limit)
    raw = list(zip(*fetch_plain(session, q), strict=True))
    n = len(raw[0]) if raw else 0
    stored: dict[str, Sequence] = dict(zip(names, raw, strict=True)) if raw else {c: () for c in names}
    stored.update({c: _json_rows(stored[c], n) for c in MEMBER_JSON_COLUMNS})
    return _results_of(ensemble, n, stored.__getitem__)


def history(*, blobs: BlobStore, member: TrajectoryMember) -> dict:
    if not member.history_sha256:
        raise NotFound(
            f"member {member.member_index} has no stored history (the ensemble was run with "
            "output.history_every = 0)"
        )
    return blobs.get_arrays(member.history_sha256)


def _finite_or_none(a: np.ndarray) -> list:
    """``a.tolist()`` with every non-finite value None (what ``to_jsonable`` stores: null)."""
    finite = np.isfinite(a)
    if finite.all():
        return a.tolist()
    out = a.astype(object)
    out[~finite] = None
    return out.tolist()


#: The ``trajectory_members`` columns a batch writes, in the order of :func:`member_columns`
#: (every column but ``id``).
MEMBER_WRITE_COLUMNS = (
    "ensemble_id", "member_index", "scale", "initial_speed_m_s", "initial_angular_speed_rad_s",
    "stop_reason", "time_s", "distance_m", "steps", "mach_clamped_evaluations",
    "tumbling_alignment_max_axis", "tumbling_alignment_mid_axis", "tumbling_alignment_min_axis",
    "final_speed_m_s", "final_horizontal_speed_m_s", "final_angular_speed_rad_s", "final_drift_m",
    "tumbling", "final_x_m", "final_y_m", "final_z_m", "initial_state", "final_state", "stations",
    "history_sha256",
)  # fmt: skip
#: Of those, the JSON objects (``{key: list of floats}``)
MEMBER_JSON_COLUMNS = ("initial_state", "final_state", "stations")


def member_columns(
    ensemble_id: int, results: MemberResults, history_shas: list[str | None]
) -> dict[str, list]:
    """The ``trajectory_members`` values of a ``MemberResults``, column by column (every column of
    ``MEMBER_COLUMNS`` that is not the ensemble's own: ``case`` is its label), as plain Python
    values with non-finite numbers None: what ``to_jsonable`` made of each row before, built a
    column at a time (numpy's ``tolist``) instead of a value at a time."""
    c = results.columns
    n = len(results)

    def floats(name: str, shape: tuple = ()) -> list:
        return _finite_or_none(np.asarray(c[name], dtype=float).reshape((n, *shape)))

    def objects(keys: tuple[str, ...], names: tuple[str, ...]) -> list[dict]:
        cols = [floats(name, (-1,)) for name in names]
        return [dict(zip(keys, vals, strict=True)) for vals in zip(*cols, strict=True)]

    align = floats("tumbling_alignment", (3,))
    final = floats("final_position_m", (3,))
    out = {
        "ensemble_id": [int(ensemble_id)] * n,
        "member_index": np.asarray(c["member_index"], dtype=np.int64).tolist(),
        "scale": floats("scale"),
        "initial_speed_m_s": floats("initial_speed_m_s"),
        "initial_angular_speed_rad_s": floats("initial_angular_speed_rad_s"),
        "stop_reason": [str(x) for x in c["stop_reason"]],
        "time_s": floats("time_s"),
        "distance_m": floats("distance_m"),
        "steps": np.asarray(c["steps"], dtype=np.int64).tolist(),
        "mach_clamped_evaluations": np.asarray(c["mach_clamped_evaluations"], dtype=np.int64).tolist(),
        "tumbling_alignment_max_axis": [a[0] for a in align],
        "tumbling_alignment_mid_axis": [a[1] for a in align],
        "tumbling_alignment_min_axis": [a[2] for a in align],
        "final_speed_m_s": floats("final_speed_m_s"),
        "final_horizontal_speed_m_s": floats("final_horizontal_speed_m_s"),
        "final_angular_speed_rad_s": floats("final_angular_speed_rad_s"),
        "final_drift_m": floats("final_drift_m"),
        "tumbling": [str(x or "") for x in c["tumbling"]],
        "final_x_m": [p[0] for p in final],
        "final_y_m": [p[1] for p in final],
        "final_z_m": [p[2] for p in final],
        "initial_state": objects(
            ("position_m", "velocity_m_s", "quaternion", "omega_body_rad_s"),
            ("initial_position_m", "initial_velocity_m_s", "initial_quaternion", "initial_omega_body_rad_s"),
        ),
        "final_state": objects(
            ("velocity_m_s", "quaternion", "omega_body_rad_s"),
            ("final_velocity_m_s", "final_quaternion", "final_omega_body_rad_s"),
        ),
        "stations": objects(
            ("drift_m", "speed_m_s", "angular_speed_rad_s", "time_s"),
            ("station_drift_m", "station_speed_m_s", "station_angular_speed_rad_s", "station_time_s"),
        ),
        "history_sha256": list(history_shas),
    }
    assert tuple(out) == MEMBER_WRITE_COLUMNS
    return out


def _member_rows(ensemble_id: int, results: MemberResults, history_shas: list[str | None]) -> list[dict]:
    """The ``trajectory_members`` rows of a ``MemberResults``, one dict per member."""
    cols = member_columns(ensemble_id, results, history_shas)
    return [dict(zip(MEMBER_WRITE_COLUMNS, vals, strict=True)) for vals in zip(*cols.values(), strict=True)]


#: The session-local staging table of :func:`write_members` on PostgreSQL (emptied at commit)
_STAGE = "member_stage"


def write_members(
    session: Session, ensemble_id: int, results: MemberResults, history_shas: list[str | None]
) -> int:
    """Insert a batch's members, skipping any ``(ensemble_id, member_index)`` already stored;
    returns the number of rows inserted.

    PostgreSQL: COPY straight into the table when none of the batch's index range is stored (in
    a savepoint); otherwise, or when a concurrent attempt stored some meanwhile, COPY into a
    temporary staging table of this connection, then one ``INSERT ... SELECT ... ON CONFLICT DO
    NOTHING`` (docs/benchmarks.md, issue 23, has the rows/s against the executemany INSERT they
    replace). The JSON columns are written
    as the text ``json.dumps`` makes of them, which is what SQLAlchemy's JSON type sent before,
    so a stored member is the same text either way. SQLite (the embedded default): the
    executemany ``INSERT ... ON CONFLICT DO NOTHING`` of :data:`INSERT_ROWS` rows a statement.
    """
    import json

    from sqlalchemy import text

    from services.catalog.db import insert_or_skip

    cols = member_columns(ensemble_id, results, history_shas)
    if session.get_bind().dialect.name != "postgresql":
        rows = [dict(zip(MEMBER_WRITE_COLUMNS, v, strict=True)) for v in zip(*cols.values(), strict=True)]
        stmt = insert_or_skip(session, TrajectoryMember, index_elements=["ensemble_id", "member_index"])
        stmt = stmt.returning(TrajectoryMember.member_index)
        return sum(
            len(session.execute(stmt, rows[k : k + INSERT_ROWS]).all())
            for k in range(0, len(rows), INSERT_ROWS)
        )
    for name in MEMBER_JSON_COLUMNS:
        cols[name] = [json.dumps(v) for v in cols[name]]
    names = ", ".join(MEMBER_WRITE_COLUMNS)
    raw = session.connection().connection.driver_connection
    records = list(zip(*cols.values(), strict=True))

    def copy_into(table: str) -> None:
        with raw.cursor() as cur:  # type: ignore[union-attr]
            with cur.copy(f"COPY {table} ({names}) FROM STDIN") as copy:
                for record in records:
                    copy.write_row(record)

    index = cols["member_index"]
    stored = (
        session.scalar(
            select(func.count())
            .select_from(TrajectoryMember)
            .where(
                TrajectoryMember.ensemble_id == ensemble_id,
                TrajectoryMember.member_index.between(min(index), max(index)),
            )
        )
        if records
        else 0
    )
    if not stored:
        # The usual case, nothing of this range stored: straight into the table (the server
        # handles each row once, not twice through the staging table: on two cores the database
        # server's CPU is taken from the workers' flights)
        import psycopg

        with driver_errors("COPY trajectory_members"), raw.cursor() as cur:  # type: ignore[union-attr]
            cur.execute("SAVEPOINT member_copy")
            try:
                copy_into("trajectory_members")
                cur.execute("RELEASE SAVEPOINT member_copy")
                return len(records)
            except psycopg.errors.UniqueViolation:
                # a concurrent attempt stored some of them meanwhile: the staged path skips those
                cur.execute("ROLLBACK TO SAVEPOINT member_copy")
    session.execute(
        text(
            f"CREATE TEMPORARY TABLE IF NOT EXISTS {_STAGE} ON COMMIT DELETE ROWS AS "
            f"SELECT {names} FROM trajectory_members WITH NO DATA"
        )
    )
    with driver_errors(f"COPY {_STAGE}"):
        copy_into(_STAGE)
    result = session.execute(
        text(
            f"INSERT INTO trajectory_members ({names}) SELECT {names} FROM {_STAGE} "
            "ON CONFLICT (ensemble_id, member_index) DO NOTHING"
        )
    )
    return int(result.rowcount)  # type: ignore[attr-defined]
