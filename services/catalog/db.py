"""Database engine, sessions and the declarative base (SQLAlchemy 2.0, typed ORM).

The same models run on PostgreSQL (production, tests) and SQLite (embedded default). The schema
is created only by Alembic (``fragcat db upgrade`` / ``alembic upgrade head``), never by
``create_all`` in a production path.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime

from sqlalchemy import DateTime, Engine, Insert, MetaData, create_engine, event, select
from sqlalchemy.dialects.postgresql import insert as pg_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import DeclarativeBase, Session, sessionmaker
from sqlalchemy.types import TypeDecorator

NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)


class UTCDateTime(TypeDecorator):
    """``DateTime(timezone=True)`` that always hands back aware UTC datetimes.

    PostgreSQL stores ``timestamptz``; SQLite has no time zones, so values are stored as naive
    UTC and made aware again on the way out.
    """

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value, dialect):
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime given to a timezone-aware column")
        value = value.astimezone(UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value, dialect):
        if value is None:
            return None
        if isinstance(value, str):  # SQLite server defaults (CURRENT_TIMESTAMP)
            value = datetime.fromisoformat(value)
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


def utcnow() -> datetime:
    return datetime.now(UTC)


_engines: dict[str, Engine] = {}
_engines_lock = threading.Lock()


def make_engine(url: str) -> Engine:
    """A new engine for ``url`` with the pool settings the service relies on.

    PostgreSQL: ``pool_pre_ping`` (a restarted server does not poison the pool), a small pool,
    a connect timeout (so a dead server answers 503 quickly), statement and lock timeouts.
    SQLite: WAL journal, a busy timeout, foreign keys on, usable from the pool's threads, and every
    transaction opened with ``BEGIN IMMEDIATE``. SQLite ignores ``SELECT ... FOR UPDATE`` and
    Python's sqlite3 module runs a transaction's first SELECT outside any transaction, so two
    workers doing "lock the ensemble row, read n_done, add the batch" would both read the same
    n_done and one increment would be lost (an ensemble stuck at 800 of 1000 members, a table
    whose last chunk never triggers assembly). ``BEGIN IMMEDIATE`` takes SQLite's single write
    lock up front, so such read-modify-write transactions serialise as they do on PostgreSQL
    (the SQLAlchemy "pysqlite serializable" recipe). The embedded default is one machine with
    little concurrency; readers in WAL mode never wait for it outside a transaction.
    """
    if url.startswith("sqlite"):
        engine = create_engine(
            url, connect_args={"check_same_thread": False, "timeout": 30, "isolation_level": None}
        )

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_conn, _record):  # pragma: no cover - trivial
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA busy_timeout=30000")
            cur.close()

        @event.listens_for(engine, "begin")
        def _sqlite_begin(conn):  # the driver no longer begins implicitly (isolation_level=None)
            conn.exec_driver_sql("BEGIN IMMEDIATE")

        return engine
    o = _options
    connect_args = {}
    if url.startswith("postgresql"):
        connect_args = {
            "connect_timeout": 3,
            "options": (
                f"-c statement_timeout={o['statement_timeout_ms']} -c lock_timeout={o['lock_timeout_ms']}"
            ),
        }
    return create_engine(
        url,
        pool_pre_ping=True,
        pool_size=o["pool_size"],
        max_overflow=o["max_overflow"],
        connect_args=connect_args,
    )


#: pool and timeout options of engines made from now on (:func:`configure_engines`)
_options = {"pool_size": 5, "max_overflow": 5, "lock_timeout_ms": 30_000, "statement_timeout_ms": 120_000}


def configure_engines(settings) -> None:
    """Take the pool size and the PostgreSQL timeouts from ``settings`` (a ``Settings``) for the
    engines made after this call (each API process, worker child and pool process calls it once
    at start; a prefork child holds its own small pool)."""
    _options.update(
        pool_size=settings.db_pool_size,
        max_overflow=settings.db_max_overflow,
        lock_timeout_ms=settings.db_lock_timeout_ms,
        statement_timeout_ms=settings.db_statement_timeout_ms,
    )


def get_engine(url: str) -> Engine:
    """The process-wide engine for ``url`` (created on first use)."""
    with _engines_lock:
        engine = _engines.get(url)
        if engine is None:
            engine = _engines[url] = make_engine(url)
        return engine


def dispose_engines() -> None:
    """Forget every engine (call in a child process after fork, or on shutdown)."""
    with _engines_lock:
        for engine in _engines.values():
            engine.dispose(close=False)
        _engines.clear()


def session_factory(url: str) -> sessionmaker[Session]:
    return sessionmaker(bind=get_engine(url), expire_on_commit=False)


@contextmanager
def committing(session: Session) -> Iterator[Session]:
    """Hand out ``session``; commit it when the block ends, roll it back on any error (re-raised,
    ``BaseException`` included: a cancelled request or a closed generator commits nothing) and
    close it in every case. The one transaction block of :func:`session_scope` and of the API's
    per-request session (``services.api.deps.get_session``)."""
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()


@contextmanager
def session_scope(url: str) -> Iterator[Session]:
    """A session that commits on success and rolls back on error (:func:`committing`)."""
    with committing(session_factory(url)()) as session:
        yield session


def insert_or_skip(session: Session, model, *, index_elements: list[str]) -> Insert:
    """``INSERT INTO model ... ON CONFLICT (index_elements) DO NOTHING`` in the session's dialect
    (PostgreSQL's or SQLite's ``insert``; the generic one has no ``on_conflict_do_nothing``).
    Add ``.values(...)`` / ``.returning(...)`` as usual; a conflicting row is skipped and not
    returned."""
    insert = pg_insert if session.get_bind().dialect.name == "postgresql" else sqlite_insert
    return insert(model).on_conflict_do_nothing(index_elements=index_elements)


def add_unless_hashed(session: Session, row, model):
    """Insert ``row`` unless a row of ``model`` with the same ``input_hash`` exists.

    The unique constraint on ``input_hash`` decides (so concurrent identical submissions make
    one row); the insert runs in a savepoint, so a lost race leaves the caller's transaction
    usable. Returns ``(row_or_existing, created)``.
    """
    try:
        with session.begin_nested():
            session.add(row)
            session.flush()
    except IntegrityError:
        existing = session.scalar(select(model).where(model.input_hash == row.input_hash))
        if existing is None:
            raise
        return existing, False
    return row, True
