"""Exceptions of the catalogue client: every HTTP error carries the API's error body."""

from __future__ import annotations


class CatalogueError(Exception):
    """Base class of the client's errors."""


class ApiError(CatalogueError):
    """The API answered with an error status.

    Attributes
    ----------
    status : the HTTP status (401, 404, 409, 413, 415, 422, 503, ...)
    code : the body's ``error.code`` (``not_found``, ``invalid``, ``database_unavailable``, ...)
    message : the body's ``error.message``, the server's reason in words
    field : the input field the error names (``length_unit``, ``mesh``, ...), when it names one
    details : the validation errors (``[{loc, msg, type}]``) of a 422, when given
    body : the whole decoded body (or the raw text when it was not JSON)
    method, url : the request that failed
    """

    def __init__(
        self,
        status: int,
        code: str,
        message: str,
        *,
        field: str | None = None,
        details: list | None = None,
        body=None,
        method: str = "",
        url: str = "",
    ) -> None:
        self.status = status
        self.code = code
        self.message = message
        self.field = field
        self.details = details
        self.body = body
        self.method = method
        self.url = url
        where = f" (field {field})" if field else ""
        super().__init__(f"{method} {url}: {status} {code}: {message}{where}")

    @classmethod
    def from_response(cls, response) -> ApiError:
        """Build from an ``httpx.Response`` with an error status."""
        try:
            body = response.json()
        except ValueError:
            body = response.text
        err = body.get("error") if isinstance(body, dict) else None
        if isinstance(err, dict):
            code = str(err.get("code", "error"))
            message = str(err.get("message", ""))
            field, details = err.get("field"), err.get("details")
        else:  # not the catalogue's body (a proxy's page, ...): keep what came
            code, message, field, details = "error", str(body)[:500], None, None
        cls_ = _BY_STATUS.get(response.status_code, ApiError)
        return cls_(
            response.status_code,
            code,
            message,
            field=field,
            details=details,
            body=body,
            method=response.request.method,
            url=str(response.request.url),
        )


class NotFoundError(ApiError):
    """404: unknown id (or no such figure, member or history)."""


class ConflictError(ApiError):
    """409: the resource is referenced or not ready yet, or a concurrent change won."""


class InvalidError(ApiError):
    """422 (bad input, with the reason), 413 (too large) or 415 (wrong content type)."""


class AuthError(ApiError):
    """401: missing or invalid API key."""


class UnavailableError(ApiError):
    """503: the database is unavailable (retried for idempotent requests before this is raised)."""


_BY_STATUS = {
    401: AuthError,
    404: NotFoundError,
    409: ConflictError,
    413: InvalidError,
    415: InvalidError,
    422: InvalidError,
    503: UnavailableError,
}


class JobFailed(CatalogueError):
    """A coefficient table or an ensemble the client waited for ended ``failed``."""

    def __init__(self, what: str, error: str | None, resource=None) -> None:
        self.what = what
        self.error = error
        self.resource = resource
        super().__init__(f"{what} failed: {error}")


class WaitTimeout(CatalogueError):
    """A wait ran out of time; ``resource`` is the last state seen."""

    def __init__(self, what: str, timeout_s: float, resource=None) -> None:
        self.what = what
        self.resource = resource
        status = getattr(resource, "status", "?")
        super().__init__(f"{what} still {status} after {timeout_s:g} s")
