"""Unexpected errors: a 500 problem with a request id, logged, and the keep-alive
connection kept (against a real uvicorn server); request ids and JSON log lines."""

from __future__ import annotations

import json
import logging

import httpx
import pytest

from tests.server.faults import live_server

pytestmark = pytest.mark.usefixtures("no_derived_hooks")


@pytest.fixture
def failing_app(app):
    """The real app with one route that fails unexpectedly, and the client ports seen."""
    seen: list[int] = []

    @app.get("/boom-for-test")
    def boom() -> None:
        raise RuntimeError("an unexpected bug")

    @app.middleware("http")
    async def record_client(request, call_next):
        seen.append(request.client.port)
        return await call_next(request)

    app.state.seen_ports = seen
    return app


def test_a_500_keeps_the_connection_and_is_a_problem_with_a_request_id(
    failing_app, caplog, user_token, auth
):
    with (
        live_server(failing_app) as base,
        httpx.Client(base_url=base, timeout=10, limits=httpx.Limits(max_connections=1)) as c,
        caplog.at_level(logging.ERROR, logger="oil.server"),
    ):
        r = c.get("/boom-for-test", headers={"X-Request-ID": "req-42"})
        assert r.status_code == 500
        assert r.headers["content-type"] == "application/problem+json"
        assert r.json()["request_id"] == "req-42" and r.headers["x-request-id"] == "req-42"
        after = c.get("/v1/buildings", headers=auth(user_token))  # same connection
        assert after.status_code == 200
        assert r.json()["status"] == 500 and "req-42" in r.json()["detail"]
    ports = failing_app.state.seen_ports
    assert len(ports) == 2 and ports[0] == ports[1]  # one TCP connection served both
    (record,) = [rec for rec in caplog.records if "unhandled error" in rec.getMessage()]
    assert record.request_id == "req-42" and record.exc_info is not None


def test_each_response_carries_a_request_id(app_client):
    a, b = app_client.get("/healthz"), app_client.get("/healthz")
    assert a.headers["x-request-id"] != b.headers["x-request-id"]
    assert len(a.headers["x-request-id"]) == 32
    # a client's id is kept when it is a short token, replaced otherwise
    assert app_client.get("/healthz", headers={"X-Request-ID": "abc.1"}).headers[
        "x-request-id"
    ] == ("abc.1")
    odd = app_client.get("/healthz", headers={"X-Request-ID": 'a b"c' * 30})
    assert odd.headers["x-request-id"] != 'a b"c' * 30


def test_json_log_lines_have_request_id_status_and_duration(app_client, capsys):
    from server.logs import configure_logging

    root = logging.getLogger("oil")
    saved = (root.handlers[:], root.level, root.propagate)
    configure_logging("json", "info")
    try:
        r = app_client.get("/healthz", headers={"X-Request-ID": "log-1"})
    finally:
        root.handlers[:], root.level, root.propagate = saved
    assert r.status_code == 200
    lines = [json.loads(ln) for ln in capsys.readouterr().err.splitlines() if ln.startswith("{")]
    (line,) = [ln for ln in lines if ln.get("request_id") == "log-1"]
    assert line["logger"] == "oil.request" and line["status"] == 200
    assert line["method"] == "GET" and line["path"] == "/healthz" and line["route"] == "/healthz"
    assert isinstance(line["duration_ms"], float) and line["duration_ms"] >= 0
