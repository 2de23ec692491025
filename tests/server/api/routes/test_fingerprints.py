"""GET /v1/fingerprints (wire form, ETag/304, since deltas, removals) and /nearby."""

from __future__ import annotations

from dataclasses import replace
from datetime import timedelta

import numpy as np
import pytest

from oil.fingerprint.wire import from_wire, merge_wire

AP = "aa:bb:cc:00:00:{:02x}"


def scans_for(t0, aps: dict[int, float], n: int = 3) -> list[dict]:
    from tests.server.conftest import iso

    return [
        {
            "timestamp": iso(t0 + timedelta(seconds=10 * i)),
            "readings": [{"bssid": AP.format(a), "rssi": v - i} for a, v in aps.items()],
        }
        for i in range(n)
    ]


def bind(make_bind, space: str, aps: dict[int, float], n: int = 3) -> dict:
    body = make_bind(space, scans=n, seconds=60)
    from tests.server.conftest import T0

    body["scans"] = scans_for(T0, aps, n)
    return body


def get(app_client, auth, token, **params):
    headers = auth(token)
    inm = params.pop("if_none_match", None)
    if inm:
        headers["If-None-Match"] = inm
    return app_client.get("/v1/fingerprints", params=params, headers=headers)


def test_bind_builds_the_space_fingerprint(
    imported, post_bind, make_bind, app_client, auth, user_token
):
    assert post_bind(bind(make_bind, "1-A", {1: -50, 2: -70})).status_code == 201
    r = get(app_client, auth, user_token, building="tiny")
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["format"] == "oil.fingerprints" and doc["since"] == 0 and doc["version"] >= 1
    assert [s["id"] for s in doc["spaces"]] == ["1-A"]
    db = from_wire(doc)
    fp = db.space("1-A")
    assert fp.n_scans == 3 and fp.floor == "1" and fp.building == "tiny"
    assert set(fp.counts) == {AP.format(1), AP.format(2)}
    row = fp.counts[AP.format(1)]
    assert row.sum() == 3 and np.flatnonzero(row).tolist() == [
        db.grid.index(v).item() for v in (-52, -51, -50)
    ]
    assert fp.position == (2.0, 2.0)  # the space centroid (local metres)


def test_etag_304_and_change(imported, post_bind, make_bind, app_client, auth, user_token):
    post_bind(bind(make_bind, "1-A", {1: -50}))
    r1 = get(app_client, auth, user_token, building="tiny")
    etag = r1.headers["ETag"]
    r2 = get(app_client, auth, user_token, building="tiny", if_none_match=etag)
    assert r2.status_code == 304 and r2.headers["ETag"] == etag and r2.content == b""
    post_bind(bind(make_bind, "1-B", {2: -60}))
    r3 = get(app_client, auth, user_token, building="tiny", if_none_match=etag)
    assert r3.status_code == 200 and r3.headers["ETag"] != etag
    assert r3.json()["version"] > r1.json()["version"]


def test_since_delta_carries_only_changes_and_merges_to_the_snapshot(
    imported, post_bind, make_bind, app_client, auth, user_token
):
    post_bind(bind(make_bind, "1-A", {1: -50, 2: -60}))
    first = get(app_client, auth, user_token, building="tiny").json()
    post_bind(bind(make_bind, "1-B", {2: -55, 3: -65}))
    post_bind(bind(make_bind, "2-HALL", {4: -45}))
    delta = get(app_client, auth, user_token, building="tiny", since=first["version"]).json()
    assert delta["since"] == first["version"]
    assert sorted(s["id"] for s in delta["spaces"]) == ["1-B", "2-HALL"]
    full = get(app_client, auth, user_token, building="tiny").json()
    merged = merge_wire(from_wire(first), delta)
    ref = from_wire(full)
    assert merged.version == ref.version and sorted(merged.space_ids) == sorted(ref.space_ids)
    for s in ref.space_ids:
        a, b = merged.space(s), ref.space(s)
        assert a.n_scans == b.n_scans and a.counts.keys() == b.counts.keys()
        assert all(np.array_equal(a.counts[k], b.counts[k]) for k in a.counts)
    # Nothing changed since the newest version: an empty delta.
    empty = get(app_client, auth, user_token, building="tiny", since=full["version"]).json()
    assert empty["spaces"] == [] and empty["removed"] == []
    # A version from the future cannot be a delta base: a full snapshot instead.
    future = get(app_client, auth, user_token, building="tiny", since=10_000).json()
    assert future["since"] == 0 and len(future["spaces"]) == 3


def test_floor_scope(imported, post_bind, make_bind, app_client, auth, user_token):
    post_bind(bind(make_bind, "1-A", {1: -50}))
    post_bind(bind(make_bind, "2-HALL", {4: -45}))
    f2 = get(app_client, auth, user_token, building="tiny", floor="2").json()
    assert [s["id"] for s in f2["spaces"]] == ["2-HALL"] and f2["floor"] == "2"
    etag2 = get(app_client, auth, user_token, building="tiny", floor="2").headers["ETag"]
    post_bind(bind(make_bind, "1-B", {2: -50}))  # floor 1 changes, floor 2 does not
    r = get(app_client, auth, user_token, building="tiny", floor="2", if_none_match=etag2)
    assert r.status_code == 304
    r = get(app_client, auth, user_token, building="tiny", floor="nope")
    assert r.status_code == 404 and r.json()["field"] == "query.floor"  # a query parameter
    r = get(app_client, auth, user_token, building="nope")
    assert r.status_code == 404 and r.json()["field"] == "query.building"


def test_reimport_without_a_space_sends_its_removal(
    imported, post_bind, make_bind, app_client, auth, user_token, admin_token, tiny_building
):
    from oil.floorplan.geojson import dumps_geojson

    post_bind(bind(make_bind, "1-A", {1: -50}))
    post_bind(bind(make_bind, "1-C", {3: -50}))
    v = get(app_client, auth, user_token, building="tiny").json()["version"]
    f1 = tiny_building.floors[0]
    smaller = replace(
        tiny_building,
        floors=(
            replace(
                f1,
                spaces=tuple(s for s in f1.spaces if s.name != "1-C"),
                portals=tuple(p for p in f1.portals if "1-C" not in (p.source, p.target)),
            ),
            *tiny_building.floors[1:],
        ),
    )
    r = app_client.post(
        "/v1/admin/buildings/tiny/floorplan",
        content=dumps_geojson(smaller),
        headers={**auth(admin_token), "Content-Type": "application/geo+json"},
    )
    assert r.status_code == 200, r.text
    delta = get(app_client, auth, user_token, building="tiny", since=v).json()
    assert delta["removed"] == ["1-C"] and delta["version"] > v
    full = get(app_client, auth, user_token, building="tiny").json()
    assert [s["id"] for s in full["spaces"]] == ["1-A"]


@pytest.mark.parametrize("bad", ["aa-bb-cc-dd-ee-ff", "zz", ""])
def test_nearby_refuses_a_malformed_bssid_naming_it(imported, app_client, auth, user_token, bad):
    # It used to answer 200 with nothing nearby: a device sending dash-separated BSSIDs
    # would silently never prefetch (POST /v1/scans refuses the same BSSID with a 422).
    r = app_client.get(
        "/v1/fingerprints/nearby",
        params=[("bssid", AP.format(1)), ("bssid", bad)],
        headers=auth(user_token),
    )
    assert r.status_code == 422, r.text
    assert r.json()["field"] == "query.bssid.1"


def test_nearby_ranks_spaces_by_shared_aps(
    imported, post_bind, make_bind, app_client, auth, user_token
):
    post_bind(bind(make_bind, "1-A", {1: -50, 2: -60, 3: -70}))
    post_bind(bind(make_bind, "1-B", {3: -50, 4: -60}))
    post_bind(bind(make_bind, "2-HALL", {9: -50}))
    r = app_client.get(
        "/v1/fingerprints/nearby",
        params=[("bssid", AP.format(1)), ("bssid", AP.format(3).upper())],
        headers=auth(user_token),
    )
    assert r.status_code == 200, r.text
    out = r.json()
    assert [(s["space"], s["shared"]) for s in out["spaces"]] == [("1-A", 2), ("1-B", 1)]
    assert [(f["building"], f["floor"]) for f in out["floors"]] == [("tiny", "1")]
    assert out["floors"][0]["version"] >= 1
    r = app_client.get("/v1/fingerprints/nearby", headers=auth(user_token))
    assert r.status_code == 422


def test_auth_and_bad_input(imported, app_client, auth, user_token):
    assert app_client.get("/v1/fingerprints", params={"building": "tiny"}).status_code == 401
    r = get(app_client, auth, user_token, building="nope")
    assert r.status_code == 404
    r = get(app_client, auth, user_token, building="tiny", since=-1)
    assert r.status_code == 422 and r.json()["field"] == "query.since"
