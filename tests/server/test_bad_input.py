"""Bad input is a named 4xx problem, never a 500: size limit, media type, broken JSON."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.usefixtures("no_derived_hooks")  # storage alone; see conftest


@pytest.fixture
def small_app_client(settings):
    from fastapi.testclient import TestClient

    from server.main import create_app

    app = create_app(settings.model_copy(update={"max_body_bytes": 2000}))
    with TestClient(app, raise_server_exceptions=False) as client:
        yield client, app


def test_body_over_limit_is_413_from_content_length(small_app_client, make_token, auth):
    client, app = small_app_client
    from server.auth import create_token

    with app.state.sessionmaker() as s:
        token = create_token(s, name="u", role="user").token
    r = client.post(
        "/v1/scans",
        content=b"{" + b" " * 5000 + b"}",
        headers={**auth(token), "Content-Type": "application/json"},
    )
    assert r.status_code == 413
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["field"] == "body"


def test_streamed_body_over_limit_is_413(small_app_client, auth):
    client, app = small_app_client
    from server.auth import create_token

    with app.state.sessionmaker() as s:
        token = create_token(s, name="a", role="admin").token

    def chunks():  # no Content-Length: chunked transfer
        for _ in range(10):
            yield b"x" * 500

    r = client.post(
        "/v1/admin/buildings/b/floorplan",
        content=chunks(),
        headers={**auth(token), "Content-Type": "application/xml"},
    )
    assert r.status_code == 413, r.text
    assert r.json()["status"] == 413


@pytest.mark.parametrize("content_type", ["text/plain", "application/x-www-form-urlencoded", None])
def test_json_endpoints_refuse_other_media_types(app_client, user_token, auth, content_type):
    headers = auth(user_token)
    if content_type:
        headers["Content-Type"] = content_type
    r = app_client.post("/v1/scans", content=b'{"device": {}, "scans": []}', headers=headers)
    assert r.status_code == 415 and r.json()["field"] == "header.Content-Type"


@pytest.mark.parametrize(
    "raw",
    [
        b"{",
        (
            b'{"device": {"client_id": "p"}, "scans": [{"timestamp": "2026-01-01T00:00:00Z", '
            b'"readings": [{"bssid": "00:11:22:33:44:55", "rssi": NaN}]}]}'
        ),
        b"[]",
        b"null",
    ],
)
def test_broken_json_is_422(app_client, user_token, auth, raw):
    r = app_client.post(
        "/v1/scans", content=raw, headers={**auth(user_token), "Content-Type": "application/json"}
    )
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["errors"][0]["field"].startswith("body")


def test_unknown_route_and_method_are_problems(app_client, user_token, auth):
    assert app_client.get("/v1/nothing").json()["status"] == 404
    r = app_client.delete("/v1/buildings", headers=auth(user_token))
    assert r.status_code == 405 and r.headers["content-type"].startswith("application/problem+json")


def test_out_of_range_timestamps_are_422(app_client, user_token, auth):
    body = {
        "device": {"client_id": "p"},
        "scans": [
            {
                "timestamp": "0001-01-01T00:00:00+14:00",
                "readings": [{"bssid": "00:11:22:33:44:55", "rssi": -50}],
            }
        ],
    }
    r = app_client.post("/v1/scans", json=body, headers=auth(user_token))
    assert r.status_code == 422 and r.json()["field"] == "body.scans.0.timestamp"
