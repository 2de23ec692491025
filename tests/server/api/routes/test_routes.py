"""GET /v1/buildings/{b}/routes: built on import, GeoJSON nodes+edges, ETag = plan version."""

from __future__ import annotations


def _routes(app_client, auth, token, etag=None):
    headers = auth(token)
    if etag:
        headers["If-None-Match"] = etag
    return app_client.get("/v1/buildings/tiny/routes", headers=headers)


def test_route_network_is_built_on_import_and_served(imported, app_client, auth, user_token,
                                                     tiny_building):
    r = _routes(app_client, auth, user_token)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("application/geo+json")
    doc = r.json()
    assert doc["type"] == "FeatureCollection"
    assert doc["properties"]["plan_version"] == imported["plan_version"] == 1
    nodes = [f for f in doc["features"] if f["properties"]["feature_type"] == "node"]
    edges = [f for f in doc["features"] if f["properties"]["feature_type"] == "edge"]
    assert nodes and edges
    names = {s.name for f in tiny_building.floors for s in f.spaces}
    assert {n["properties"]["space"] for n in nodes} <= names
    # Every accessible space has nodes; the inaccessible one has none (§7.2.2).
    assert "2-AP" not in {n["properties"]["space"] for n in nodes}
    ids = {n["properties"]["id"] for n in nodes}
    for e in edges:
        p = e["properties"]
        assert p["source"] in ids and p["target"] in ids and p["length"] >= 0
    assert {e["properties"]["kind"] for e in edges} >= {"horizontal", "stair"}
    assert doc["properties"]["summary"]["nodes"] == len(nodes)

    # It loads back into the oil model.
    from oil.routes.network import RouteNetwork

    net = RouteNetwork.from_geojson(doc)
    assert net.n_nodes == len(nodes) and net.n_edges == len(edges)


def test_etag_follows_the_plan_version(imported, app_client, auth, user_token, admin_token,
                                       tiny_building):
    from oil.floorplan.geojson import dumps_geojson

    r1 = _routes(app_client, auth, user_token)
    etag = r1.headers["ETag"]
    assert _routes(app_client, auth, user_token, etag).status_code == 304
    r = app_client.post(
        "/v1/admin/buildings/tiny/floorplan",
        content=dumps_geojson(tiny_building),
        headers={**auth(admin_token), "Content-Type": "application/geo+json"},
    )
    assert r.status_code == 200 and r.json()["plan_version"] == 2
    r2 = _routes(app_client, auth, user_token, etag)
    assert r2.status_code == 200 and r2.headers["ETag"] != etag
    assert r2.json()["properties"]["plan_version"] == 2
    # Same plan, same network (determinism).
    assert r2.json()["features"] == r1.json()["features"]


def test_unknown_building_and_auth(app_client, auth, user_token):
    r = app_client.get("/v1/buildings/nope/routes", headers=auth(user_token))
    assert r.status_code == 404
    assert app_client.get("/v1/buildings/nope/routes").status_code == 401
