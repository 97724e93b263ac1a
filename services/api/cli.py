"""The ``fragcat`` command: run the catalogue service and administer it.

    fragcat serve [--host H] [--port P]   start the API (embedded default: SQLite + local blobs +
                                          local job pool; the schema is migrated on start for SQLite)
    fragcat db upgrade [--revision REV]   apply the Alembic migrations (alembic upgrade head)
    fragcat db downgrade --revision REV   revert migrations
    fragcat apikey create --name NAME     create an API key and print it once
    fragcat apikey list | revoke --name NAME | admin --name NAME [--remove]
    fragcat audit [--key NAME] [--json]    which key made which write request
    fragcat worker [--queues Q,...] [--concurrency N]   a Celery worker (services/api/ops_cli.py)
    fragcat beat                          the periodic job reaper for a Celery fleet
    fragcat jobs list | requeue ID... | cancel ID...    operate on jobs
    fragcat submit | status | fetch MANIFEST.csv, fragcat query   batch campaigns (batch.py, query.py)

Settings come from ``FRAGCAT_*`` environment variables (see docs/service.md). Exit status 2 with
one line on stderr for bad input or configuration, no traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]


class UserError(Exception):
    """Bad input or configuration: one line on stderr, exit status 2."""


def _settings():
    from pydantic import ValidationError

    from services.catalog.settings import get_settings

    try:
        return get_settings()
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(x) for x in first.get("loc", ()))
        where = f"setting FRAGCAT_{loc.upper()}" if loc else "settings"
        msg = str(first.get("msg", "")).removeprefix("Value error, ")
        raise UserError(f"bad {where}: {msg}") from None


def _alembic_ini() -> Path:
    """``alembic.ini`` of the source checkout, else of the current directory.

    A non-editable install (the Docker image: ``pip install .`` in ``/app``) puts this module in
    site-packages, where there is no ``alembic.ini``; the image's working directory has it.
    """
    candidates = [REPO_ROOT / "alembic.ini", Path.cwd() / "alembic.ini"]
    for ini in candidates:
        if ini.is_file() and (ini.parent / "migrations" / "env.py").is_file():
            return ini
    raise UserError(
        f"alembic.ini with its migrations/ directory not found in {REPO_ROOT} or {Path.cwd()} "
        "(run fragcat from the source checkout or the directory holding alembic.ini)"
    )


def alembic_config(database_url: str):
    """The Alembic configuration of the repository, pointed at ``database_url``."""
    from alembic.config import Config

    ini = _alembic_ini()
    cfg = Config(str(ini))
    cfg.set_main_option("script_location", str(ini.parent / "migrations"))
    cfg.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    cfg.attributes["configure_logger"] = False
    return cfg


def upgrade(database_url: str, revision: str = "head") -> None:
    from alembic import command

    command.upgrade(alembic_config(database_url), revision)


def _db_error(exc: Exception) -> UserError:
    return UserError(f"database unavailable: {type(exc).__name__}: {str(exc).splitlines()[0][:300]}")


def cmd_serve(args) -> int:
    import uvicorn

    from services.api.app import create_app
    from services.catalog.jobs.runner import make_runner

    settings = _settings()
    runner = make_runner(settings)  # an unavailable runner is refused (one line) before "serving on"
    if settings.is_sqlite:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        upgrade(settings.database_url_value)
    print(
        f"fragcat: serving on http://{args.host}:{args.port} (database "
        f"{'SQLite ' + str(settings.data_dir) if settings.is_sqlite else 'PostgreSQL'}, "
        f"blobs {settings.blob_location}, {settings.job_runner} job runner with {settings.job_workers} "
        f"{settings.job_executor} workers); OpenAPI at /docs",
        file=sys.stderr,
    )
    from services.api.limits import uvicorn_options

    # idle and slow connections are closed (docs/service.md, "Limits"): FRAGCAT_HTTP_*_TIMEOUT_S
    uvicorn.run(
        create_app(settings, runner=runner),
        host=args.host,
        port=args.port,
        log_level=args.log_level,
        **uvicorn_options(
            keep_alive_timeout_s=settings.http_keep_alive_timeout_s,
            request_timeout_s=settings.http_request_timeout_s,
        ),
    )
    return 0


def cmd_db_upgrade(args) -> int:
    from sqlalchemy.exc import OperationalError

    settings = _settings()
    if settings.is_sqlite:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
    try:
        upgrade(settings.database_url_value, args.revision)
    except OperationalError as exc:
        raise _db_error(exc) from None
    print(f"fragcat: database at revision {args.revision}", file=sys.stderr)
    return 0


def cmd_db_downgrade(args) -> int:
    from alembic import command
    from sqlalchemy.exc import OperationalError

    settings = _settings()
    try:
        command.downgrade(alembic_config(settings.database_url_value), args.revision)
    except OperationalError as exc:
        raise _db_error(exc) from None
    return 0


def _session():
    """A session on a migrated database (UserError if the schema is missing or the server is down)."""
    from sqlalchemy import inspect
    from sqlalchemy.exc import OperationalError

    from services.catalog.db import get_engine, session_scope

    settings = _settings()
    url = settings.database_url_value
    if settings.is_sqlite and not settings.data_dir.exists():
        raise UserError(f"no catalogue database in {settings.data_dir}: run `fragcat db upgrade` first")
    try:
        has_schema = inspect(get_engine(url)).has_table("api_keys")
    except OperationalError as exc:
        raise _db_error(exc) from None
    if not has_schema:
        raise UserError("the database has no catalogue schema yet: run `fragcat db upgrade` first")
    return session_scope(url)


def cmd_apikey_create(args) -> int:
    from sqlalchemy.exc import OperationalError

    from services.catalog.auth.service import create_key
    from services.catalog.errors import CatalogError

    try:
        with _session() as session:
            key = create_key(session=session, name=args.name, admin=args.admin)
    except CatalogError as exc:
        raise UserError(exc.message) from None
    except OperationalError as exc:
        raise _db_error(exc) from None
    if args.json:
        print(json.dumps({"name": args.name, "key": key}))
    else:
        print(key)
        print(
            f"fragcat: API key {args.name!r} created; it is shown only this once. Send it in the "
            "X-API-Key header.",
            file=sys.stderr,
        )
    return 0


def cmd_apikey_list(args) -> int:
    from services.catalog.auth.service import list_keys

    with _session() as session:
        keys = [
            {
                "name": k.name,
                "prefix": k.prefix,
                "created_at": k.created_at.isoformat(),
                "revoked": k.revoked_at is not None,
                "admin": bool(k.is_admin),
            }
            for k in list_keys(session=session)
        ]
    if args.json:
        print(json.dumps(keys))
    else:
        for k in keys:
            state = "revoked" if k["revoked"] else "active"
            role = "admin" if k["admin"] else "key"
            print(f"{k['name']}\t{k['prefix']}...\t{k['created_at']}\t{state}\t{role}")
    return 0


def cmd_apikey_revoke(args) -> int:
    from services.catalog.auth.service import revoke_key
    from services.catalog.errors import CatalogError

    try:
        with _session() as session:
            revoke_key(session=session, name=args.name)
    except CatalogError as exc:
        raise UserError(exc.message) from None
    return 0


def cmd_apikey_admin(args) -> int:
    from services.catalog.auth.service import set_admin
    from services.catalog.errors import CatalogError

    try:
        with _session() as session:
            set_admin(session=session, name=args.name, admin=not args.remove)
    except CatalogError as exc:
        raise UserError(exc.message) from None
    return 0


def cmd_audit(args) -> int:
    from services.catalog.auth.service import list_audit

    with _session() as session:
        rows = [
            {
                "at": r.at.isoformat(),
                "key": r.key_name,
                "method": r.method,
                "path": r.path,
                "status": r.status_code,
                "location": r.location,
                "client": r.client,
            }
            for r in list_audit(session=session, key_name=args.key, limit=args.limit)
        ]
    if args.json:
        print(json.dumps(rows))
    else:
        for r in rows:
            where = f" -> {r['location']}" if r["location"] else ""
            who = r["key"] if r["key"] is not None else "(no valid key)"
            print(f"{r['at']}\t{who}\t{r['method']} {r['path']}\t{r['status']}{where}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fragcat",
        description="The fragment trajectory catalogue service. Settings from FRAGCAT_* environment "
        "variables (FRAGCAT_DATABASE_URL, FRAGCAT_BLOB_DIR, FRAGCAT_JOB_WORKERS, ...); with none "
        "set it runs embedded: SQLite and blobs under ./var/fragcat, a local job pool.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    serve = sub.add_parser("serve", help="run the HTTP API (OpenAPI at /docs)")
    serve.add_argument("--host", default="127.0.0.1", help="interface to listen on (default 127.0.0.1)")
    serve.add_argument("--port", type=int, default=8000, help="TCP port (default 8000)")
    serve.add_argument(
        "--log-level", default="info", choices=["critical", "error", "warning", "info", "debug"]
    )
    serve.set_defaults(func=cmd_serve)

    db = sub.add_parser("db", help="database schema (Alembic migrations)")
    dbsub = db.add_subparsers(dest="db_command", metavar="ACTION")
    up = dbsub.add_parser("upgrade", help="apply migrations (default: to head)")
    up.add_argument("--revision", default="head")
    up.set_defaults(func=cmd_db_upgrade)
    down = dbsub.add_parser("downgrade", help="revert migrations to REVISION (e.g. base)")
    down.add_argument("--revision", required=True)
    down.set_defaults(func=cmd_db_downgrade)

    key = sub.add_parser("apikey", help="API keys (stored hashed; shown once)")
    keysub = key.add_subparsers(dest="key_command", metavar="ACTION")
    create = keysub.add_parser("create", help="create a key and print it once")
    create.add_argument("--name", required=True, help="who or what the key is for (unique)")
    create.add_argument("--json", action="store_true", help="print {name, key} as JSON")
    create.add_argument(
        "--admin", action="store_true", help="an admin key: may rename and delete every key's data"
    )
    create.set_defaults(func=cmd_apikey_create)
    ls = keysub.add_parser("list", help="list keys (names and prefixes, never the keys)")
    ls.add_argument("--json", action="store_true")
    ls.set_defaults(func=cmd_apikey_list)
    revoke = keysub.add_parser("revoke", help="revoke a key by name")
    revoke.add_argument("--name", required=True)
    revoke.set_defaults(func=cmd_apikey_revoke)
    admin = keysub.add_parser("admin", help="make a key an admin key (or, with --remove, an ordinary one)")
    admin.add_argument("--name", required=True)
    admin.add_argument("--remove", action="store_true", help="take the admin right away")
    admin.set_defaults(func=cmd_apikey_admin)

    audit = sub.add_parser("audit", help="the audit log: which key made which write request, newest first")
    audit.add_argument("--key", metavar="NAME", help="only this key's requests")
    audit.add_argument("--limit", type=int, default=100, help="how many entries (default 100)")
    audit.add_argument("--json", action="store_true", help="print a JSON array")
    audit.set_defaults(func=cmd_audit)

    from services.api import batch, query

    batch.add_parsers(sub)  # submit, status, fetch (a campaign manifest)
    from services.api import hazard_cli

    hazard_cli.add_parsers(sub)  # hazard submit, status, extend, fetch
    q = sub.add_parser("query", help="query the catalogue (filters, sort, CSV/Parquet/JSON, figures)")
    query.add_arguments(q)
    q.set_defaults(func=query.cmd_query)

    from services.api.ops_cli import add_ops_commands

    add_ops_commands(sub)  # worker, beat, jobs
    from fragmodel.cli import no_abbreviations

    return no_abbreviations(parser)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        status = int(args.func(args) or 0)
        sys.stdout.flush()  # a broken pipe shows here, not in the interpreter's exit
        return status
    except BrokenPipeError:
        from fragmodel.cli import reader_gone

        return reader_gone()
    except (UserError, ValueError, FileNotFoundError, PermissionError) as exc:
        print(f"fragcat {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fragcat: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
