"""The catalogue's FastAPI application: ``create_app(settings)``.

Routes are thin: parse, call one service function, shape the answer. OpenAPI at ``/docs``
(Swagger UI) and ``/openapi.json``.
"""

from __future__ import annotations

import logging
from contextlib import asynccontextmanager

from fastapi import FastAPI
from starlette.datastructures import MutableHeaders

from services.api import docs_ui, errors, openapi_doc
from services.api.audit import AuditLog
from services.api.limits import BodySizeLimit, JsonLimits
from services.catalog.blobs.store import BlobStore, make_backend
from services.catalog.db import session_factory
from services.catalog.hashing import MODEL_VERSION
from services.catalog.jobs.runner import JobRunner, make_runner
from services.catalog.settings import Settings, get_settings

log = logging.getLogger("fragcat.api")

#: The Content-Security-Policy of every response that does not set its own: the web page (/ui)
#: loads one stylesheet and one script from this server, images from this server (and the
#: ``data:`` favicon), fetches only this server's JSON API, has no inline script or style, and is
#: never framed. ``/docs`` sets its own (Swagger UI's inline start script by hash, see docs_ui).
CONTENT_SECURITY_POLICY = (
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; font-src 'self'; form-action 'self'; base-uri 'none'; frame-ancestors 'none'"
)
SECURITY_HEADERS = (
    ("Content-Security-Policy", CONTENT_SECURITY_POLICY),
    ("X-Content-Type-Options", "nosniff"),
    ("X-Frame-Options", "DENY"),
    ("Referrer-Policy", "no-referrer"),
    ("Cross-Origin-Opener-Policy", "same-origin"),
)


class SecurityHeaders:
    """Pure ASGI middleware: the :data:`SECURITY_HEADERS` on every HTTP response (a header the
    response already has, such as the /docs page's own policy, is kept).

    It wraps the whole middleware stack, Starlette's ServerErrorMiddleware included (see
    :func:`_outermost`), so a 500, a 413 from the body limit and a static file carry them too."""

    def __init__(self, app, headers=SECURITY_HEADERS) -> None:
        self.app = app
        self.headers = tuple(headers)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def send_with_headers(message):
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                for name, value in self.headers:
                    headers.setdefault(name, value)
            await send(message)

        return await self.app(scope, receive, send_with_headers)


def _outermost(app: FastAPI, middleware) -> None:
    """Wrap the app's whole middleware stack in ``middleware`` (``app.add_middleware`` puts user
    middleware inside ServerErrorMiddleware, whose 500 answers would go out without it)."""
    build = app.build_middleware_stack

    def build_middleware_stack():
        return middleware(build())

    app.build_middleware_stack = build_middleware_stack  # type: ignore[method-assign]

DESCRIPTION = """
The fragment trajectory catalogue: fragments (meshes or mass properties), their aerodynamic
coefficient databases and Monte Carlo trajectory ensembles, stored in PostgreSQL (or SQLite for the
embedded default). SI units throughout; every field name carries its unit (`mass_kg`,
`distance_m`, `angular_speed_rad_s`).

Writes need an API key in the `X-API-Key` header (`fragcat apikey create --name NAME`); reads are
open unless the service is configured with `FRAGCAT_REQUIRE_API_KEY_FOR_READS=true`.

Long computations (aero databases, ensembles) answer 202 with a status URL; submitting the same
input again returns the existing resource (200) instead of computing it twice.
"""


def create_app(
    settings: Settings | None = None, runner: JobRunner | None = None, start_runner: bool = True
) -> FastAPI:
    """Build the application.

    Parameters
    ----------
    settings : the service settings (default: from the environment)
    runner : the job runner (default: the one the settings ask for)
    start_runner : start the runner (and its reaper) with the app's lifespan
    """
    from services.api.aero.cfd_routes import router as cfd_router
    from services.api.aero.routes import router as aero_router
    from services.api.ensembles.routes import router as ensembles_router
    from services.api.fragments.routes import router as fragments_router
    from services.api.hazard.routes import router as hazard_router
    from services.api.system.metrics import router as metrics_router
    from services.api.system.routes import router as system_router

    settings = settings or get_settings()
    runner = runner or make_runner(settings)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if start_runner:
            runner.start()
        try:
            yield
        finally:
            if start_runner:
                runner.shutdown(wait=False)

    app = FastAPI(
        title="Fragment trajectory catalogue",
        version=openapi_doc.document_version(),
        description=DESCRIPTION + f"\nModel version (part of every input hash): `{MODEL_VERSION}`.\n",
        generate_unique_id_function=openapi_doc.operation_id,
        lifespan=lifespan,
        docs_url=None,  # docs_ui serves /docs with local assets (the default page loads a CDN)
        redoc_url=None,
        responses={
            401: {"model": errors.ErrorBody, "description": "missing or invalid API key"},
            422: {"model": errors.ErrorBody, "description": "bad input, with the reason"},
            503: {"model": errors.ErrorBody, "description": "database unavailable"},
        },
    )
    app.state.settings = settings
    app.state.runner = runner
    app.state.sessions = session_factory(settings.database_url_value)
    app.state.blobs = BlobStore(make_backend(settings.blob_location, settings.s3_endpoint_url))
    errors.install(app)
    docs_ui.install(app, app.title)
    openapi_doc.install(app, reads_need_key=settings.require_api_key_for_reads)
    app.add_middleware(JsonLimits, max_bytes=settings.max_json_bytes)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_upload_bytes)
    app.add_middleware(AuditLog, sessions_of=lambda: app.state.sessions)  # first: sees every answer
    _outermost(app, SecurityHeaders)  # around everything, the 500 handler included
    routers = (
        system_router,
        metrics_router,
        fragments_router,
        aero_router,
        cfd_router,
        ensembles_router,
        hazard_router,
    )
    for router in routers:
        app.include_router(router)
    from services.api import web

    web.install(app)  # the catalogue browser under /ui (not in the OpenAPI document)
    return app
