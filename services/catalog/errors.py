"""Domain errors raised by the catalogue's service functions; the API maps each to one status."""

from __future__ import annotations


class CatalogError(Exception):
    """Base of the catalogue's errors; ``code`` is a stable machine-readable name."""

    code = "catalog_error"

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.field = field


class NotFound(CatalogError):
    """An id that does not exist (HTTP 404)."""

    code = "not_found"


class Conflict(CatalogError):
    """The request contradicts the stored state, e.g. deleting a referenced fragment (HTTP 409)."""

    code = "conflict"


class Invalid(CatalogError):
    """Bad input with its reason: a refused mesh, negative density, unknown method (HTTP 422)."""

    code = "invalid"


class Forbidden(CatalogError):
    """A valid key acting on another key's data without being an admin key (HTTP 403)."""

    code = "forbidden"


class TooLarge(CatalogError):
    """An upload above ``FRAGCAT_MAX_UPLOAD_BYTES`` (HTTP 413)."""

    code = "too_large"


class NotAvailable(CatalogError):
    """A capability the installed science code does not provide (HTTP 501)."""

    code = "not_available"
