"""Slow and idle connections to a real ``fragcat serve`` are closed (issue 25, item 10).

Before, uvicorn timed out only an idle keep-alive connection after a response: a connection that
sent part of a request and then nothing (or one byte every second) stayed open for good, each one
holding a socket of the server.
"""

from __future__ import annotations

import os
import socket
import time

import httpx
import pytest

from tests.services.conftest import REPO, serve_fragcat

REQUEST_TIMEOUT_S = 2.0
KEEP_ALIVE_S = 1.0


def _env() -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FRAGCAT_")}
    env["PYTHONPATH"] = str(REPO)
    env["FRAGCAT_JOB_WORKERS"] = "1"
    env["FRAGCAT_HTTP_REQUEST_TIMEOUT_S"] = str(REQUEST_TIMEOUT_S)
    env["FRAGCAT_HTTP_KEEP_ALIVE_TIMEOUT_S"] = str(KEEP_ALIVE_S)
    return env


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with serve_fragcat(tmp_path_factory.mktemp("slow"), _env(), ["--log-level", "warning"]) as srv:
        yield srv


def _address(srv) -> tuple[str, int]:
    host, port = srv.base.removeprefix("http://").split(":")
    return host, int(port)


def _closed_after(sock: socket.socket, limit_s: float) -> float:
    """Seconds until the server closes ``sock`` (reads return b""), failing after ``limit_s``."""
    t0 = time.monotonic()
    sock.settimeout(limit_s)
    try:
        while True:
            data = sock.recv(4096)
            if not data:
                return time.monotonic() - t0
    except TimeoutError:
        raise AssertionError(f"the server kept the connection open for {limit_s} s") from None
    except ConnectionResetError:
        return time.monotonic() - t0


def test_a_partial_request_is_closed_within_the_timeout(server):
    with socket.create_connection(_address(server)) as sock:
        sock.sendall(b"GET /health HTTP/1.1\r\nHost: localhost\r\nX-Slow: ")  # the head never ends
        took = _closed_after(sock, 5 * REQUEST_TIMEOUT_S)
    assert REQUEST_TIMEOUT_S * 0.8 <= took <= REQUEST_TIMEOUT_S + 2.0, took


def test_a_trickling_request_head_is_closed_however_the_bytes_arrive(server):
    head = b"GET /health HTTP/1.1\r\nHost: localhost\r\nX-Slow: " + b"a" * 200
    with socket.create_connection(_address(server)) as sock:
        t0 = time.monotonic()
        sock.settimeout(0.3)
        closed = False
        for byte in head:  # one byte every 0.3 s: each byte would reset a mere idle timer
            try:
                sock.sendall(bytes([byte]))
                if sock.recv(4096) == b"":
                    closed = True
                    break
            except TimeoutError:
                continue
            except (BrokenPipeError, ConnectionResetError):
                closed = True
                break
            if time.monotonic() - t0 > 5 * REQUEST_TIMEOUT_S:
                break
        took = time.monotonic() - t0
    assert closed, f"a head trickling in kept the connection open for {took:.1f} s"
    assert took <= REQUEST_TIMEOUT_S + 2.0, took


def test_a_connection_that_sends_nothing_is_closed(server):
    with socket.create_connection(_address(server)) as sock:
        took = _closed_after(sock, 5 * REQUEST_TIMEOUT_S)
    assert took <= REQUEST_TIMEOUT_S + 2.0, took


def test_a_stalled_body_is_closed_and_normal_requests_still_work(server):
    with socket.create_connection(_address(server)) as sock:
        sock.sendall(b"POST /fragments HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
                     b"Content-Length: 1000\r\n\r\n{\"name\": ")  # 991 bytes of the body never come
        took = _closed_after(sock, 5 * REQUEST_TIMEOUT_S)
    assert took <= REQUEST_TIMEOUT_S + 2.0, took
    # an ordinary request is unaffected, and an idle keep-alive connection closes after its timeout
    with socket.create_connection(_address(server)) as sock:
        sock.sendall(b"GET /health HTTP/1.1\r\nHost: localhost\r\n\r\n")
        sock.settimeout(10)
        answer = sock.recv(65536)
        assert answer.startswith(b"HTTP/1.1 200"), answer[:200]
        took = _closed_after(sock, 5 * REQUEST_TIMEOUT_S)
    assert took <= KEEP_ALIVE_S + 2.0, took
    assert httpx.get(server.base + "/health", timeout=10).status_code == 200


def test_a_request_head_growing_past_16_kib_is_refused(server):
    with socket.create_connection(_address(server)) as sock:
        sock.sendall(b"GET /health HTTP/1.1\r\nHost: localhost\r\nX-Big: " + b"a" * (17 * 1024))
        time.sleep(0.5)  # the server has buffered 17 KiB of a head that is not complete
        sock.settimeout(10)
        try:
            sock.sendall(b"\r\n\r\n")
        except (BrokenPipeError, ConnectionResetError):
            pass
        answer = sock.recv(65536)
    assert answer.startswith(b"HTTP/1.1 400"), answer[:200]
