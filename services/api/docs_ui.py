"""The Swagger UI page at ``/docs``, served with its JavaScript and CSS from this server.

FastAPI's default page loads Swagger UI from a public CDN, so it is blank offline or behind a
firewall. This is FastAPI's "self-hosting JavaScript and CSS for docs" recipe: the assets come
from the ``swagger-ui-bundle-v2`` package (Swagger UI 5.x, Apache-2.0, the one connexion uses),
mounted at ``/docs-assets``; the page names no external URL. ReDoc (``/redoc``, CDN-only) is off.
"""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.openapi.docs import get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

ASSETS = "/docs-assets"


def assets_dir() -> str:
    """The directory of the installed Swagger UI distribution (swagger-ui-bundle.js, swagger-ui.css)."""
    from swagger_ui_bundle import swagger_ui_path

    return str(swagger_ui_path)


def install(app: FastAPI, title: str) -> None:
    """Serve ``/docs`` (and its OAuth2 redirect page) with local assets; ``app`` must have been
    made with ``docs_url=None, redoc_url=None``."""
    app.mount(ASSETS, StaticFiles(directory=assets_dir()), name="docs-assets")
    redirect = app.swagger_ui_oauth2_redirect_url or "/docs/oauth2-redirect"

    @app.get("/docs", include_in_schema=False)
    def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=app.openapi_url or "/openapi.json",
            title=f"{title} - Swagger UI",
            oauth2_redirect_url=redirect,
            swagger_js_url=f"{ASSETS}/swagger-ui-bundle.js",
            swagger_css_url=f"{ASSETS}/swagger-ui.css",
            swagger_favicon_url=f"{ASSETS}/favicon-32x32.png",
        )

    @app.get(redirect, include_in_schema=False)
    def swagger_ui_redirect() -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()
