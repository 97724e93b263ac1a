"""The catalogue browser served by the API under ``/ui`` (see :mod:`services.api.web.routes`).

``install(app)`` adds the page routes and the static assets (``/ui/static``: one stylesheet and
one script, served from this package; nothing from a CDN).
"""

from __future__ import annotations

from pathlib import Path

STATIC_DIR = Path(__file__).resolve().parent / "static"


def install(app) -> None:
    from starlette.staticfiles import StaticFiles

    from services.api.web.routes import router

    app.include_router(router)
    app.mount("/ui/static", StaticFiles(directory=str(STATIC_DIR)), name="ui-static")
