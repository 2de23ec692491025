"""GET /v1/me and POST /v1/me/devices."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.usefixtures("no_derived_hooks")  # storage alone; see conftest


def test_me_names_the_user_role_and_devices(
    app_client, auth, admin_token, user_token, post_bind, imported, make_bind
):
    me = app_client.get("/v1/me", headers=auth(admin_token)).json()
    assert me["role"] == "admin" and me["devices"] == [] and me["name"]
    post_bind(make_bind("1-A", client_id="phone-9", model="Moto G"))
    r = app_client.get("/v1/me", headers=auth(user_token))
    assert r.status_code == 200, r.text
    me = r.json()
    assert me["role"] == "user" and isinstance(me["id"], int)
    (d,) = me["devices"]
    assert (d["client_id"], d["model"], d["positions_consent"]) == ("phone-9", "Moto G", False)


def test_register_device_is_idempotent(app_client, auth, user_token):
    body = {"client_id": "tab-1", "model": "Tab S9"}
    r1 = app_client.post("/v1/me/devices", json=body, headers=auth(user_token))
    assert r1.status_code == 201, r1.text
    r2 = app_client.post("/v1/me/devices", json=body, headers=auth(user_token))
    assert r2.status_code == 200 and r2.json() == r1.json()
    assert [
        d["id"] for d in app_client.get("/v1/me", headers=auth(user_token)).json()["devices"]
    ] == [r1.json()["id"]]


def test_needs_a_token(app_client):
    r = app_client.get("/v1/me")
    assert r.status_code == 401 and r.headers["content-type"].startswith("application/problem+json")
