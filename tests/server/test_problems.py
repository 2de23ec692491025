"""Problem documents for what FastAPI and the parsers refuse: authentication before
validation, unreadable JSON named as ``body``, timestamps that are ISO 8601 text."""

from __future__ import annotations

import pytest

from tests.server.conftest import bind_payload

JSON = {"Content-Type": "application/json"}
pytestmark = pytest.mark.usefixtures("no_derived_hooks")


def _problem(r, status: int, field: str | None) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    doc = r.json()
    assert doc["status"] == status and doc.get("field") == field, doc
    return doc


@pytest.mark.parametrize("path", ["/v1/binds", "/v1/scans"])
@pytest.mark.parametrize("body", [b"{}", b"{", b'{"a": "\xff"}', b"[1"])
def test_a_wrong_token_is_401_whatever_the_body(app_client, path, body):
    r = app_client.post(path, content=body, headers={"Authorization": "Bearer nope", **JSON})
    _problem(r, 401, "header.Authorization")
    assert r.headers["www-authenticate"].startswith("Bearer")


def test_a_revoked_token_is_401_before_validation(app_client, app, make_token):
    from server.auth import revoke_tokens

    token = make_token("user", name="gone")
    with app.state.sessionmaker() as s:
        revoke_tokens(s, name="gone")
        s.commit()
    r = app_client.post(
        "/v1/binds", content=b"{}", headers={"Authorization": f"Bearer {token}", **JSON}
    )
    _problem(r, 401, "header.Authorization")


def test_a_wrong_token_with_another_media_type_is_401(app_client):
    r = app_client.post(
        "/v1/binds",
        content=b"x",
        headers={"Authorization": "Bearer nope", "Content-Type": "text/plain"},
    )
    _problem(r, 401, "header.Authorization")


def test_a_valid_token_still_gets_the_validation_problem(app_client, user_token, auth):
    r = app_client.post("/v1/binds", content=b"{}", headers={**auth(user_token), **JSON})
    _problem(r, 422, "body.id")


def test_malformed_json_names_the_body_and_the_position(app_client, user_token, auth):
    raw = b'{"device": {"client_id": 7x}}'
    r = app_client.post("/v1/scans", content=raw, headers={**auth(user_token), **JSON})
    doc = _problem(r, 422, "body")
    assert "character 26" in doc["detail"] and doc["errors"][0]["code"] == "json_invalid"


@pytest.mark.parametrize(
    ("raw", "code"),
    [
        (b'{"device": "\xff\xfe"}', "invalid-utf8"),
        (b'{"device": ' + b"1" * 10_000 + b"}", "json_invalid"),
    ],
)
def test_unreadable_bodies_are_422_naming_the_body(app_client, user_token, auth, raw, code):
    r = app_client.post("/v1/scans", content=raw, headers={**auth(user_token), **JSON})
    doc = _problem(r, 422, "body")
    assert doc["errors"][0]["code"] == code


@pytest.mark.parametrize("stamp", [12345, 12345.5, "12345", True])
def test_timestamps_must_be_iso_8601_text(post_bind, imported, stamp):
    body = bind_payload()
    body["start"] = stamp
    _problem(post_bind(body), 422, "body.start")


def test_scan_timestamps_must_be_iso_8601_text(app_client, user_token, auth):
    body = {
        "device": {"client_id": "p"},
        "scans": [
            {"timestamp": 1_767_600_000, "readings": [{"bssid": "00:11:22:33:44:55", "rssi": -50}]}
        ],
    }
    r = app_client.post("/v1/scans", json=body, headers=auth(user_token))
    _problem(r, 422, "body.scans.0.timestamp")


def test_naive_iso_timestamps_are_still_utc(post_bind, imported):
    body = bind_payload()
    body["start"], body["end"] = "2026-01-05T09:00:00", "2026-01-05T09:01:00"
    for scan in body["scans"]:
        scan["timestamp"] = "2026-01-05T09:00:30"
    r = post_bind(body)
    assert r.status_code == 201, r.text
    assert r.json()["start"] == "2026-01-05T09:00:00Z"
