"""GET /v1/fingerprints/scans: the accepted binds' scans (CSR), ETag, scope, cap, rejects."""

from __future__ import annotations

from datetime import timedelta

from tests.server.api.routes.test_fingerprints import AP, bind
from tests.server.conftest import T0, iso


def get(app_client, auth, token, **params):
    headers = auth(token)
    inm = params.pop("if_none_match", None)
    if inm:
        headers["If-None-Match"] = inm
    return app_client.get("/v1/fingerprints/scans", params=params, headers=headers)


def scans_of(doc) -> list[tuple[str, dict[str, int]]]:
    """(space, {bssid: dBm}) per scan, in the document's order."""
    out = []
    for i, s in enumerate(doc["space"]):
        lo, hi = doc["ptr"][i], doc["ptr"][i + 1]
        out.append(
            (
                doc["spaces"][s],
                {
                    doc["aps"][a]: v
                    for a, v in zip(doc["ap"][lo:hi], doc["rssi"][lo:hi], strict=True)
                },
            )
        )
    return out


def test_accepted_binds_scans_are_served_as_posted(
    imported, post_bind, make_bind, app_client, auth, user_token
):
    empty = get(app_client, auth, user_token, building="tiny").json()
    assert empty["space"] == [] and empty["ptr"] == [0] and empty["format"] == "oil.reference_scans"
    body = bind(make_bind, "1-A", {1: -50.4, 2: -70.0})
    assert post_bind(body).status_code == 201
    assert post_bind(bind(make_bind, "2-HALL", {4: -45})).status_code == 201
    r = get(app_client, auth, user_token, building="tiny")
    assert r.status_code == 200, r.text
    doc = r.json()
    fp = app_client.get("/v1/fingerprints", params={"building": "tiny"}, headers=auth(user_token))
    assert doc["version"] == fp.json()["version"] and doc["per_space"] == 100
    assert set(doc) >= {"aps", "spaces", "space", "ptr", "ap", "rssi"}
    assert "timestamp" not in r.text and "device" not in r.text  # readings only
    got = scans_of(doc)
    # latest scan of a space first; the readings rounded to whole dB (scans_for: v - i)
    want_a = [{AP.format(1): round(-50.4 - i), AP.format(2): -70 - i} for i in (2, 1, 0)]
    assert [s for s, _ in got] == ["1-A"] * 3 + ["2-HALL"] * 3
    assert [r for _, r in got[:3]] == want_a
    floor2 = get(app_client, auth, user_token, building="tiny", floor="2").json()
    assert [s for s, _ in scans_of(floor2)] == ["2-HALL"] * 3 and floor2["floor"] == "2"


def test_etag_follows_the_fingerprint_version(
    imported, post_bind, make_bind, app_client, auth, user_token
):
    post_bind(bind(make_bind, "1-A", {1: -50}))
    etag = get(app_client, auth, user_token, building="tiny").headers["ETag"]
    assert get(app_client, auth, user_token, building="tiny", if_none_match=etag).status_code == 304
    post_bind(bind(make_bind, "1-B", {2: -50}))
    r = get(app_client, auth, user_token, building="tiny", if_none_match=etag)
    assert r.status_code == 200 and r.headers["ETag"] != etag
    assert {s for s, _ in scans_of(r.json())} == {"1-A", "1-B"}


def test_per_space_keeps_the_latest_scans(
    imported, post_bind, make_bind, app_client, auth, user_token
):
    body = make_bind("1-A", seconds=60)
    body["scans"] = [
        {
            "timestamp": iso(T0 + timedelta(seconds=10 * i)),
            "readings": [{"bssid": AP.format(1), "rssi": -40 - i}],
        }
        for i in range(5)
    ]
    assert post_bind(body).status_code == 201
    doc = get(app_client, auth, user_token, building="tiny", per_space=2).json()
    assert doc["per_space"] == 2 and doc["rssi"] == [-44, -43]
    r = get(app_client, auth, user_token, building="tiny", per_space=0)
    assert r.status_code == 422 and r.json()["field"] == "query.per_space"


def test_rejected_binds_are_not_served(
    imported, post_bind, make_bind, app_client, auth, user_token, admin_token
):
    body = bind(make_bind, "1-A", {1: -50})
    post_bind(body)
    post_bind(bind(make_bind, "1-B", {2: -60}))
    r = app_client.patch(
        f"/v1/admin/binds/{body['id']}", json={"override": "reject"}, headers=auth(admin_token)
    )
    assert r.status_code == 200, r.text
    doc = get(app_client, auth, user_token, building="tiny").json()
    assert {s for s, _ in scans_of(doc)} == {"1-B"}


def test_auth_and_unknown_scope(imported, app_client, auth, user_token):
    assert app_client.get("/v1/fingerprints/scans", params={"building": "tiny"}).status_code == 401
    r = get(app_client, auth, user_token, building="nope")
    assert r.status_code == 404 and r.json()["field"] == "query.building"  # query parameters
    r = get(app_client, auth, user_token, building="tiny", floor="nope")
    assert r.status_code == 404 and r.json()["field"] == "query.floor"
