"""Python client of the fragment catalogue's REST API: ``from services.client import CatalogueClient``.

See :mod:`services.client.client` for the methods, retries and waiting, and
:mod:`services.client.aio` for ``AsyncCatalogueClient`` (asyncio, the create/poll/read calls).
"""

from services.client.aio import AsyncCatalogueClient
from services.client.client import FIGURE_NAMES, CatalogueClient
from services.client.errors import (
    ApiError,
    AuthError,
    CatalogueError,
    ConflictError,
    InvalidError,
    JobFailed,
    NotFoundError,
    UnavailableError,
    WaitTimeout,
)

__all__ = [
    "FIGURE_NAMES",
    "ApiError",
    "AsyncCatalogueClient",
    "AuthError",
    "CatalogueClient",
    "CatalogueError",
    "ConflictError",
    "InvalidError",
    "JobFailed",
    "NotFoundError",
    "UnavailableError",
    "WaitTimeout",
]
