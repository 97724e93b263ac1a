"""The page tests without a browser (tests/web/test_page.py) use the service tests' fixtures: a
real PostgreSQL database migrated by Alembic and the app on it (tests/services/conftest.py)."""

from tests.services.conftest import (  # noqa: F401  (fixtures, found by name)
    anon,
    api_key,
    app,
    blob_dir,
    client,
    database_url,
    pg_server,
    settings,
)
