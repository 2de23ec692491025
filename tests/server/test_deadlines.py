"""Bounded requests against a real uvicorn server: a body that declares more bytes than
it sends gets a 408 problem, a request with no answer in time a 503 with Retry-After."""

from __future__ import annotations

import json
import socket
import threading
import time

import httpx
import pytest

from tests.server.faults import live_server

pytestmark = pytest.mark.usefixtures("no_derived_hooks")


@pytest.fixture
def make_app(settings):
    from server.main import create_app

    apps = []

    def make(**update):
        apps.append(create_app(settings.model_copy(update=update)))
        return apps[-1]

    yield make
    for app in apps:
        app.state.engine.dispose()


def _read_response(sock: socket.socket) -> bytes:
    data = b""
    while b"\r\n\r\n" not in data or len(data) < data.index(b"\r\n\r\n") + 4 + _length(data):
        chunk = sock.recv(65536)
        if not chunk:
            break
        data += chunk
    return data


def _length(data: bytes) -> int:
    head = data.split(b"\r\n\r\n", 1)[0].decode("latin-1").lower()
    for line in head.split("\r\n"):
        if line.startswith("content-length:"):
            return int(line.split(":", 1)[1])
    return 0


def test_a_body_shorter_than_declared_gets_408_and_the_connection_closes(make_app, user_token):
    with live_server(make_app(body_read_timeout=0.3, request_timeout=5.0)) as base:
        port = int(base.rsplit(":", 1)[1])
        with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
            sock.sendall(
                b"POST /v1/binds HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                + f"Authorization: Bearer {user_token}\r\n".encode()
                + b'Content-Length: 1000\r\n\r\n{"id": '
            )
            raw = _read_response(sock)  # on a server without a read timeout: socket.timeout
            assert raw.startswith(b"HTTP/1.1 408 "), raw[:200]
            head, body = raw.split(b"\r\n\r\n", 1)
            assert b"content-type: application/problem+json" in head.lower()
            assert json.loads(body)["type"] == "urn:oil:problem:body-timeout"
            assert sock.recv(100) == b""  # closed by the server


def test_a_request_not_answered_in_time_is_503_with_retry_after(make_app):
    gate = threading.Event()
    short_app = make_app(request_timeout=0.5)

    @short_app.get("/slow-for-test")
    def slow() -> dict:
        gate.wait(10)
        return {}

    with live_server(short_app) as base, httpx.Client(base_url=base, timeout=10) as c:
        t0 = time.monotonic()
        r = c.get("/slow-for-test")
        waited = time.monotonic() - t0
        gate.set()
        assert r.status_code == 503 and r.headers["retry-after"] == "1"
        assert r.json()["type"] == "urn:oil:problem:timeout" and r.json()["request_id"]
        assert c.get("/healthz").status_code == 200  # the connection still serves
    assert waited < 5.0, waited
