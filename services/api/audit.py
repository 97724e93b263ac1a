"""The audit log of write requests: which key did what, when, and what the service answered.

A pure ASGI middleware. For every POST, PUT, PATCH and DELETE it records, after the answer has
been sent, the name of the key that authenticated the request (``request.state.api_key_name``,
set by :func:`services.api.deps.require_write_key`; None when no valid key was given), the
method, the path, the status code, the ``Location`` of a created resource and the client's
address. A failure to record is logged and never changes the answer.
"""

from __future__ import annotations

import logging

from starlette.concurrency import run_in_threadpool

from services.catalog.auth import service as auth
from services.catalog.db import committing

log = logging.getLogger(__name__)

WRITE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})


class AuditLog:
    def __init__(self, app, sessions_of) -> None:
        self.app = app
        self.sessions_of = sessions_of  # () -> the app's session factory (set after the app is built)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope.get("method") not in WRITE_METHODS:
            await self.app(scope, receive, send)
            return
        state = scope.setdefault("state", {})  # shared with the routes' request.state
        answer: dict = {"status": 500, "location": None}

        async def sending(message):
            if message["type"] == "http.response.start":
                answer["status"] = message["status"]
                for name, value in message.get("headers", ()):
                    if name.lower() == b"location":
                        answer["location"] = value.decode("latin-1")
            await send(message)

        try:
            await self.app(scope, receive, sending)
        finally:
            client = scope.get("client")
            await run_in_threadpool(
                self._record,
                state.get("api_key_name"),
                scope["method"],
                scope.get("path", ""),
                answer["status"],
                answer["location"],
                None if not client else str(client[0]),
            )

    def _record(self, key_name, method, path, status, location, client) -> None:
        try:
            with committing(self.sessions_of()()) as session:
                auth.record_write(
                    session=session, key_name=key_name, method=method, path=path, status_code=status,
                    location=location, client=client,
                )
        except Exception:  # noqa: BLE001 - the audit must never change the answer
            log.exception("could not record %s %s in the audit log", method, path)
