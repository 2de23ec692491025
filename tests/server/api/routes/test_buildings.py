"""GET /v1/buildings, /{b}, /{b}/floors, /{b}/floors/{f}/spaces (GeoJSON)."""

from __future__ import annotations

import pytest
from shapely.geometry import shape

pytestmark = pytest.mark.usefixtures("no_derived_hooks")  # storage alone; see conftest


def test_list_and_read(imported, app_client, user_token, auth):
    h = auth(user_token)
    (b,) = app_client.get("/v1/buildings", headers=h).json()
    assert b["name"] == "tiny" and b["floor_count"] == 2 and b["space_count"] == 8
    floors = app_client.get("/v1/buildings/tiny/floors", headers=h).json()
    assert [(f["name"], f["level"], f["elevation"], f["space_count"]) for f in floors] == [
        ("1", 1, 0.0, 5),
        ("2", 2, 3.5, 3),
    ]


def test_spaces_are_geojson_in_metres(imported, app_client, user_token, auth, tiny_building):
    r = app_client.get("/v1/buildings/tiny/floors/2/spaces", headers=auth(user_token))
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("application/geo+json")
    fc = r.json()
    assert fc["type"] == "FeatureCollection" and fc["properties"]["units"] == "m"
    feats = {f["id"]: f for f in fc["features"]}
    assert set(feats) == {"2-HALL", "2-STAIR", "2-AP"}
    assert feats["2-AP"]["geometry"] == {"type": "Point", "coordinates": [13.0, 1.0]}
    hall = shape(feats["2-HALL"]["geometry"])
    assert hall.equals(tiny_building.floors[1].spaces[0].polygon)
    assert feats["2-HALL"]["properties"]["category"] == "common"


@pytest.mark.parametrize(
    ("url", "field"),
    [
        ("/v1/buildings/nope", "path.building"),
        ("/v1/buildings/nope/floors", "path.building"),
        ("/v1/buildings/tiny/floors/9/spaces", "path.floor"),
    ],
)
def test_unknown_names_are_404(imported, app_client, user_token, auth, url, field):
    r = app_client.get(url, headers=auth(user_token))
    assert r.status_code == 404 and r.json()["field"] == field
    assert r.headers["content-type"].startswith("application/problem+json")


def test_stored_plan_round_trips_to_the_model(imported, app, tiny_building):
    from server.services.buildings import load_building

    with app.state.sessionmaker() as s:
        back = load_building(s, name="tiny")
    assert [f.name for f in back.floors] == ["1", "2"]
    for f0, f1 in zip(tiny_building.floors, back.floors, strict=True):
        assert [s.name for s in f0.spaces] == [s.name for s in f1.spaces]
        for a, b in zip(f0.spaces, f1.spaces, strict=True):
            assert (a.type_code, a.category) == (b.type_code, b.category)
            assert a.centroid == pytest.approx(b.centroid)
            assert (a.polygon is None) == (b.polygon is None)
            if a.polygon is not None:
                assert a.polygon.equals(b.polygon)
        assert {(p.source, p.target, p.kind) for p in f0.portals} == {
            (p.source, p.target, p.kind) for p in f1.portals
        }


def test_floorplan_export_is_lossless_and_reimportable(
    imported, app_client, user_token, admin_token, auth, tiny_building
):
    from oil.floorplan.geojson import load_geojson

    r = app_client.get("/v1/buildings/tiny/floorplan", headers=auth(user_token))
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("application/geo+json")
    assert r.headers["ETag"] == '"tiny:1"'
    doc = r.json()
    assert doc["oil:plan_version"] == 1
    back = load_geojson(r.content).building
    assert [f.name for f in back.floors] == [f.name for f in tiny_building.floors]
    assert back.spaces().keys() == tiny_building.spaces().keys()
    assert set(back.portals()) == set(tiny_building.portals())
    r2 = app_client.post(
        "/v1/admin/buildings/tiny/floorplan",
        content=r.content,
        headers={**auth(admin_token), "Content-Type": "application/geo+json"},
    )
    assert r2.status_code == 200 and r2.json()["plan_version"] == 2
    assert r2.json()["spaces"] == 8 and r2.json()["portals"] == 6


def test_floorplan_export_of_one_floor(imported, app_client, auth, user_token):
    r = app_client.get(
        "/v1/buildings/tiny/floorplan", params={"floor": "2"}, headers=auth(user_token)
    )
    assert r.status_code == 200, r.text
    doc = r.json()
    assert [f["name"] for f in doc["oil:floors"]] == ["2"]
    assert doc["features"] and {f["properties"]["floor"] for f in doc["features"]} == {"2"}
    spaces = {
        f["properties"]["name"]
        for f in doc["features"]
        if f["properties"]["oil:feature"] == "space"
    }
    assert spaces == {"2-HALL", "2-AP", "2-STAIR"}
    assert (
        r.headers["ETag"]
        != app_client.get("/v1/buildings/tiny/floorplan", headers=auth(user_token)).headers["ETag"]
    )
    r = app_client.get(
        "/v1/buildings/tiny/floorplan", params={"floor": "9"}, headers=auth(user_token)
    )
    assert r.status_code == 404 and r.json()["field"] == "query.floor"
