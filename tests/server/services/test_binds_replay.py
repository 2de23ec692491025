"""A reused bind id is a replay only when it is the same bind: same space, interval,
device and (inline) scans; anything else is a 409 naming ``body.id``."""

from __future__ import annotations

import uuid

import pytest

from tests.server.conftest import bind_payload

pytestmark = pytest.mark.usefixtures("no_derived_hooks")


@pytest.fixture
def first(post_bind, imported):
    body = bind_payload(bind_id=uuid.uuid4())
    r = post_bind(body)
    assert r.status_code == 201 and r.headers["Idempotent-Replayed"] == "false", r.text
    return body


def test_the_same_request_is_replayed(post_bind, first):
    r = post_bind(first)
    assert r.status_code == 201 and r.headers["Idempotent-Replayed"] == "true"


def test_scans_in_another_order_are_the_same_bind(post_bind, first):
    again = {**first, "scans": list(reversed(first["scans"]))}
    assert post_bind(again).headers["Idempotent-Replayed"] == "true"


def _conflict(r) -> None:
    assert r.status_code == 409, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["field"] == "body.id" and r.json()["type"].endswith("bind-id-reused")


def test_other_scans_are_409(post_bind, first):
    other = bind_payload(bind_id=uuid.UUID(first["id"]))
    other["scans"][0]["readings"][0]["rssi"] = -99.0
    _conflict(post_bind(other))


def test_fewer_scans_are_409(post_bind, first):
    _conflict(post_bind({**first, "scans": first["scans"][:1]}))


def test_another_device_is_409(post_bind, first):
    _conflict(post_bind({**first, "device": {"client_id": "phone-2", "model": "Pixel 7"}}))


def test_nothing_is_stored_by_a_refused_replay(post_bind, first, app_client, user_token, auth):
    other = bind_payload(bind_id=uuid.UUID(first["id"]))
    other["scans"][0]["readings"][0]["rssi"] = -99.0
    _conflict(post_bind(other))
    r = app_client.get(f"/v1/binds/{first['id']}", headers=auth(user_token))
    assert r.json()["scan_count"] == len(first["scans"])
