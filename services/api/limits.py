"""Request-body limits enforced before the body is parsed.

``BodySizeLimit``: a declared ``Content-Length`` above the limit is refused at once (413); a body
without one (chunked) is counted as it streams and refused as soon as it passes the limit.
``JsonLimits``: a JSON body is bounded in size (413) and nesting depth (400) before any route
parses it (a 100,000-deep array made Python's json module raise RecursionError: a 500).
"""

from __future__ import annotations

import json
import re

import numpy as np


class _BodyTooLarge(Exception):
    pass


class BodySizeLimit:
    """Pure ASGI middleware: refuse request bodies larger than ``max_bytes`` with 413."""

    def __init__(self, app, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = int(max_bytes)

    async def _reject(self, send) -> None:
        body = json.dumps(
            {
                "error": {
                    "code": "too_large",
                    "message": (
                        f"request body is larger than the limit of {self.max_bytes} bytes "
                        "(FRAGCAT_MAX_UPLOAD_BYTES)"
                    ),
                }
            }
        ).encode()
        await send(
            {
                "type": "http.response.start",
                "status": 413,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"content-length", str(len(body)).encode()),
                    (b"connection", b"close"),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = 0
                if declared > self.max_bytes:
                    return await self._reject(send)
        seen = 0
        started = False

        async def counting_receive():
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    raise _BodyTooLarge
            return message

        async def tracking_send(message):
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, counting_receive, tracking_send)
        except _BodyTooLarge:
            if not started:
                await self._reject(send)


#: Deepest JSON nesting accepted in a request body. The catalogue's bodies nest at most ~5 levels
#: (an ensemble's sampling distribution); Python's json module recurses once per level and raises
#: RecursionError near 1,000, so anything deeper must be refused before it is parsed.
MAX_JSON_DEPTH = 64
_JSON_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)
_BODY_METHODS = ("POST", "PUT", "PATCH")


def json_depth(data: bytes) -> int:
    """Largest nesting depth of ``[`` / ``{`` in a JSON text, without parsing it (no recursion).

    String contents are removed first, so brackets inside strings do not count; an unbalanced or
    otherwise malformed text is left for the JSON parser to refuse.
    """
    if not data:
        return 0
    stripped = _JSON_STRING.sub(b'""', data)
    a = np.frombuffer(stripped, dtype=np.uint8)
    step = ((a == 0x5B) | (a == 0x7B)).astype(np.int32) - ((a == 0x5D) | (a == 0x7D)).astype(np.int32)
    return int(np.cumsum(step).max(initial=0))


def _is_json(scope) -> bool:
    """A body the API parses as JSON: ``application/json``, ``*/*+json``, or no content type at all
    (FastAPI parses a body without one as JSON)."""
    for name, value in scope.get("headers", ()):
        if name == b"content-type":
            main = value.split(b";", 1)[0].strip().lower()
            plus_json = main.startswith(b"application/") and main.endswith(b"+json")
            return main == b"application/json" or plus_json
    return True


async def _send_error(send, status: int, code: str, message: str) -> None:
    body = json.dumps({"error": {"code": code, "message": message, "field": "body"}}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class JsonLimits:
    """Pure ASGI middleware: a JSON request body is read (at most ``max_bytes``, else 413) and its
    nesting depth checked (above ``max_depth``: 400) before any route parses it; the body is then
    handed to the route unchanged. Non-JSON bodies (mesh and CSV uploads) pass straight through."""

    def __init__(self, app, max_bytes: int, max_depth: int = MAX_JSON_DEPTH) -> None:
        self.app = app
        self.max_bytes = int(max_bytes)
        self.max_depth = int(max_depth)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope.get("method") not in _BODY_METHODS or not _is_json(scope):
            return await self.app(scope, receive, send)
        too_large = (
            f"JSON request body is larger than the limit of {self.max_bytes} bytes (FRAGCAT_MAX_JSON_BYTES)"
        )
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return None
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                return await _send_error(send, 413, "too_large", too_large)
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        data = b"".join(chunks)
        depth = json_depth(data)
        if depth > self.max_depth:
            return await _send_error(
                send,
                400,
                "json_too_deep",
                f"JSON body nests {depth} levels deep; the limit is {self.max_depth}",
            )
        replayed = False

        async def replay():
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": data, "more_body": False}
            return await receive()

        return await self.app(scope, replay, send)


# ----------------------------------------------------------------------------- slow connections

#: Largest request head (request line and headers) h11 buffers before it refuses the request
#: with 400 (uvicorn's own default, stated here so that the limit is documented in one place).
MAX_REQUEST_HEAD_BYTES = 16 * 1024


def guarded_h11_protocol(request_timeout_s: float) -> type:
    """uvicorn's h11 protocol with a deadline on slow and idle requests.

    uvicorn times out only an idle keep-alive connection, and only after a first response; a
    connection that never completes its request (a partial head, or one byte every few
    seconds: "slowloris") held its socket and its slot forever. With this protocol the server
    closes a connection when

    * no complete request head has arrived ``request_timeout_s`` after the connection opened
      (or after the previous response ended), however the bytes trickle in, or
    * a request body stalls: no body byte for ``request_timeout_s``.

    A request whose head and body have arrived is not timed (the route may take as long as it
    needs); the keep-alive timeout then applies between requests as before.
    """
    import asyncio

    import h11
    from uvicorn.protocols.http.h11_impl import H11Protocol

    class SlowRequestGuard(H11Protocol):
        _request_timer: asyncio.TimerHandle | None = None

        def _arm(self) -> None:
            self._disarm()
            self._request_timer = self.loop.call_later(request_timeout_s, self._timed_out)

        def _disarm(self) -> None:
            timer, self._request_timer = self._request_timer, None
            if timer is not None:
                timer.cancel()

        def _timed_out(self) -> None:
            self._request_timer = None
            if self.flow is not None and self.flow.read_paused:
                self._arm()  # the application is not reading the body yet: not the client's delay
                return
            if not self.transport.is_closing():
                self.logger.info("closing a connection whose request did not arrive within %g s",
                                 request_timeout_s)
                self.transport.close()

        def connection_made(self, transport) -> None:
            super().connection_made(transport)
            self._arm()

        def data_received(self, data: bytes) -> None:
            super().data_received(data)
            state = self.conn.their_state
            if state is h11.SEND_BODY:
                self._arm()  # the head is in, or body bytes arrived: the body's idle deadline restarts
            elif state is not h11.IDLE:
                self._disarm()  # the whole request is in (DONE), or the connection is ending

        def on_response_complete(self) -> None:
            super().on_response_complete()
            if not self.transport.is_closing() and self.conn.their_state is h11.IDLE:
                self._arm()  # the next request's head must arrive in time too

        def connection_lost(self, exc) -> None:
            self._disarm()
            super().connection_lost(exc)

    return SlowRequestGuard


def uvicorn_options(*, keep_alive_timeout_s: float, request_timeout_s: float) -> dict:
    """The options of ``uvicorn.run`` that bound idle and slow connections (``fragcat serve``):
    the keep-alive timeout between requests, the request deadline of
    :func:`guarded_h11_protocol` and h11's request-head size."""
    return {
        "http": guarded_h11_protocol(request_timeout_s),
        "timeout_keep_alive": keep_alive_timeout_s,
        "h11_max_incomplete_event_size": MAX_REQUEST_HEAD_BYTES,
    }
