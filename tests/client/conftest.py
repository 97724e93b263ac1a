"""Fixtures of the client tests: the REAL servers the client talks to over HTTP.

* ``embedded``: ``fragcat serve`` in a subprocess on SQLite (what a newcomer runs);
* ``postgres``: the service app on the PostgreSQL test database of ``tests/services/conftest.py``
  (its ``settings``, ``api_key`` ... fixtures, imported), served by
  uvicorn on a free port in a background thread, with its own job runner.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import httpx
import pytest

from tests.client.embedded import EmbeddedServer, free_port

# the PostgreSQL fixtures of the service tests (a pytest_plugins entry is refused outside the root
# conftest); imported names are registered as this directory's fixtures
from tests.services.conftest import (  # noqa: E402, F401
    api_key,
    blob_dir,
    database_url,
    pg_server,
    settings,
)


@dataclass
class Server:
    url: str
    key: str
    kind: str


@pytest.fixture(scope="session")
def embedded(tmp_path_factory):
    # one server for every test here (a fresh one costs ~15 s: migrations, start, the first job's
    # worker process and its compilation); tests count what they add, never absolute totals
    # history pages of 7 samples, so that the client's history() must follow next_offset
    srv = EmbeddedServer(
        tmp_path_factory.mktemp("embedded"), FRAGCAT_ENSEMBLE_BATCH_SIZE="2", FRAGCAT_HISTORY_PAGE_SAMPLES="7"
    ).start()
    yield Server(srv.url, srv.key, "sqlite")
    log = srv.stop()
    assert "Traceback" not in log, log[-3000:]


@pytest.fixture(scope="session")
def postgres(settings, api_key):  # noqa: F811 - the imported fixtures
    import uvicorn

    from services.api.app import create_app

    app = create_app(settings.model_copy(update={"ensemble_batch_size": 4, "history_page_samples": 7}))
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, name="uvicorn-client-tests", daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    t0 = time.monotonic()
    while True:
        try:
            if httpx.get(url + "/health", timeout=2).status_code == 200:
                break
        except httpx.HTTPError:
            pass
        assert thread.is_alive() and time.monotonic() - t0 < 60, "uvicorn on PostgreSQL did not start"
        time.sleep(0.1)
    yield Server(url, api_key, "postgresql")
    server.should_exit = True
    thread.join(timeout=30)


@pytest.fixture(params=["embedded", "postgres"])
def catalogue(request):
    """Each client test runs against both servers."""
    return request.getfixturevalue(request.param)


def pytest_collection_modifyitems(config, items):
    """Tests on the PostgreSQL server are ``service`` tests (``-m "not service"`` skips them)."""
    for item in items:
        callspec = getattr(item, "callspec", None)
        if callspec is not None and callspec.params.get("catalogue") == "postgres":
            item.add_marker(pytest.mark.service)
