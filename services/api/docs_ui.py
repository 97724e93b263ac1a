"""The Swagger UI page at ``/docs``, served with its JavaScript and CSS from this server.

FastAPI's default page loads Swagger UI from a public CDN, so it is blank offline or behind a
firewall. This is FastAPI's "self-hosting JavaScript and CSS for docs" recipe: the assets come
from the ``swagger-ui-bundle-v2`` package (Swagger UI 5.x, Apache-2.0, the one connexion uses),
mounted at ``/docs-assets``; the page names no external URL. ReDoc (``/redoc``, CDN-only) is off.

Its own Content-Security-Policy (the app's default forbids inline script): the page's one inline
start script is allowed by its SHA-256, the bundle comes from this server, inline styles are
allowed (Swagger UI's stylesheet and components set them), the validator badge is off (it
loaded an image from validator.swagger.io). With ``FRAGCAT_REQUIRE_API_KEY_FOR_READS`` the page
needs the key like every read (as ``/openapi.json`` does, see :mod:`services.api.openapi_doc`).
"""

from __future__ import annotations

import base64
import hashlib
import re

from fastapi import Depends, FastAPI
from fastapi.openapi.docs import get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

from services.api.deps import read_access

ASSETS = "/docs-assets"
_INLINE_SCRIPT = re.compile(r"<script>(.*?)</script>", re.DOTALL)


def page_policy(html: str) -> str:
    """The Content-Security-Policy of a Swagger UI page: its inline scripts by SHA-256."""
    hashes = " ".join(
        "'sha256-" + base64.b64encode(hashlib.sha256(body.encode()).digest()).decode() + "'"
        for body in _INLINE_SCRIPT.findall(html)
    )
    return (
        f"default-src 'none'; script-src 'self' {hashes}; style-src 'self' 'unsafe-inline'; "
        "img-src 'self' data:; connect-src 'self'; font-src 'self'; form-action 'self'; "
        "base-uri 'none'; frame-ancestors 'none'"
    )


def _with_policy(page: HTMLResponse) -> HTMLResponse:
    page.headers["Content-Security-Policy"] = page_policy(bytes(page.body).decode())
    return page


def assets_dir() -> str:
    """The directory of the installed Swagger UI distribution (swagger-ui-bundle.js, swagger-ui.css)."""
    from swagger_ui_bundle import swagger_ui_path

    return str(swagger_ui_path)


def install(app: FastAPI, title: str) -> None:
    """Serve ``/docs`` (and its OAuth2 redirect page) with local assets; ``app`` must have been
    made with ``docs_url=None, redoc_url=None``."""
    app.mount(ASSETS, StaticFiles(directory=assets_dir()), name="docs-assets")
    redirect = app.swagger_ui_oauth2_redirect_url or "/docs/oauth2-redirect"

    @app.get("/docs", include_in_schema=False, dependencies=[Depends(read_access)])
    def swagger_ui() -> HTMLResponse:
        return _with_policy(
            get_swagger_ui_html(
                openapi_url=app.openapi_url or "/openapi.json",
                title=f"{title} - Swagger UI",
                oauth2_redirect_url=redirect,
                swagger_js_url=f"{ASSETS}/swagger-ui-bundle.js",
                swagger_css_url=f"{ASSETS}/swagger-ui.css",
                swagger_favicon_url=f"{ASSETS}/favicon-32x32.png",
                swagger_ui_parameters={"validatorUrl": None},
            )
        )

    @app.get(redirect, include_in_schema=False)
    def swagger_ui_redirect() -> HTMLResponse:
        return _with_policy(get_swagger_ui_oauth2_redirect_html())
