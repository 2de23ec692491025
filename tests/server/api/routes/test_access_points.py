"""GET /v1/buildings/{b}/floors/{f}/access-points[/{bssid}]: the BSSID picker and one
AP's mean dBm and detection rate per space, read off the stored fingerprints."""

from __future__ import annotations

from tests.server.conftest import bind_payload

A, B, C = "aa:bb:cc:00:00:01", "aa:bb:cc:00:00:02", "aa:bb:cc:00:00:03"


def _bind(space, scans):
    return bind_payload(space, readings=scans)


def test_picker_and_one_bssid_hand_checked(imported, post_bind, app_client, auth, user_token):
    # 1-A: 4 scans, A heard in all (-50, -52, -50, -52), B in one (-70).
    post_bind(_bind("1-A", [{A: -50, B: -70}, {A: -52}, {A: -50}, {A: -52}]))
    # 1-B: 2 scans, A at -60 twice, C once at -80.
    post_bind(_bind("1-B", [{A: -60, C: -80}, {A: -60}]))
    post_bind(_bind("2-HALL", [{C: -40}]))  # another floor
    r = app_client.get("/v1/buildings/tiny/floors/1/access-points", headers=auth(user_token))
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["fingerprint_version"] >= 1
    assert doc["access_points"] == [
        {"bssid": A, "spaces": 2, "mean_dbm": round((-50 - 52 - 50 - 52 - 60 - 60) / 6, 2)},
        {"bssid": B, "spaces": 1, "mean_dbm": -70.0},
        {"bssid": C, "spaces": 1, "mean_dbm": -80.0},
    ]
    r = app_client.get(
        f"/v1/buildings/tiny/floors/1/access-points/{A.upper()}", headers=auth(user_token)
    )
    assert r.status_code == 200, r.text
    assert r.json()["bssid"] == A
    assert r.json()["spaces"] == [
        {"space": "1-A", "mean_dbm": -51.0, "detection_rate": 1.0, "detections": 4, "n_scans": 4},
        {"space": "1-B", "mean_dbm": -60.0, "detection_rate": 1.0, "detections": 2, "n_scans": 2},
    ]
    (b,) = app_client.get(
        f"/v1/buildings/tiny/floors/1/access-points/{B}", headers=auth(user_token)
    ).json()["spaces"]
    assert (b["space"], b["detection_rate"], b["detections"], b["n_scans"]) == ("1-A", 0.25, 1, 4)
    # The rooms listed are exactly the fingerprints holding the BSSID.
    fp = app_client.get(
        "/v1/fingerprints", params={"building": "tiny", "floor": "1"}, headers=auth(user_token)
    ).json()
    for ap in (A, B, C):
        spaces = app_client.get(
            f"/v1/buildings/tiny/floors/1/access-points/{ap}", headers=auth(user_token)
        ).json()["spaces"]
        assert {s["space"] for s in spaces} == {s["id"] for s in fp["spaces"] if ap in s["aps"]}
    none = app_client.get(
        "/v1/buildings/tiny/floors/1/access-points/00:00:00:00:00:00", headers=auth(user_token)
    )
    assert none.status_code == 200 and none.json()["spaces"] == []


def test_bad_input(imported, app_client, auth, user_token):
    r = app_client.get(
        "/v1/buildings/tiny/floors/1/access-points/not-a-mac", headers=auth(user_token)
    )
    assert r.status_code == 422 and r.json()["field"] == "path.bssid"
    r = app_client.get("/v1/buildings/tiny/floors/9/access-points", headers=auth(user_token))
    assert r.status_code == 404 and r.json()["field"] == "path.floor"
    assert app_client.get("/v1/buildings/tiny/floors/1/access-points").status_code == 401
    r = app_client.get("/v1/buildings/tiny/floors/1/access-points", headers=auth(user_token))
    assert r.json()["access_points"] == []  # no accepted binds yet
