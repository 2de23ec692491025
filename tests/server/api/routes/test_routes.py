"""GET /v1/buildings/{b}/routes: built on import, GeoJSON nodes+edges, ETag = plan version."""

from __future__ import annotations

from tests.server.conftest import import_plan


def _routes(app_client, auth, token, etag=None):
    headers = auth(token)
    if etag:
        headers["If-None-Match"] = etag
    return app_client.get("/v1/buildings/tiny/routes", headers=headers)


def test_route_network_is_built_on_import_and_served(
    imported, app_client, auth, user_token, tiny_building
):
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


def test_etag_follows_the_plan_version(
    imported, app_client, auth, user_token, admin_token, tiny_building
):
    r1 = _routes(app_client, auth, user_token)
    etag = r1.headers["ETag"]
    assert _routes(app_client, auth, user_token, etag).status_code == 304
    r = import_plan(app_client, auth(admin_token), "tiny", tiny_building)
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


def test_the_network_is_built_before_the_import_transaction(
    app_client, auth, admin_token, user_token, tiny_building, monkeypatch
):
    """The route build (seconds for a large plan) runs on the parsed plan before the
    import's transaction stores anything, so no database lock is held while it runs."""
    from oil.floorplan.geojson import dumps_geojson
    from server.services import buildings, routes

    order: list[str] = []
    build, store_plan = routes.build, buildings.store_plan

    def spy_build(building):
        order.append("build")
        return build(building)

    def spy_import(session, **kw):
        order.append("transaction" if session.in_transaction() else "store")
        return store_plan(session, **kw)

    monkeypatch.setattr(routes, "build", spy_build)
    monkeypatch.setattr(buildings, "store_plan", spy_import)
    r = app_client.post(
        "/v1/admin/buildings/tiny/floorplan",
        content=dumps_geojson(tiny_building),
        headers={**auth(admin_token), "Content-Type": "application/geo+json"},
    )
    assert r.status_code in (200, 201), r.text
    assert order == ["build", "store"]  # built first; the transaction began after it
    doc = _routes(app_client, auth, user_token).json()
    assert doc["properties"]["plan_version"] == 1 and doc["features"]


def test_floor_filter_keeps_that_floors_nodes_and_edges_touching_it(
    imported, app_client, auth, user_token
):
    full = _routes(app_client, auth, user_token).json()
    r = app_client.get("/v1/buildings/tiny/routes", params={"floor": "1"}, headers=auth(user_token))
    assert r.status_code == 200, r.text
    doc = r.json()
    node = lambda f: f["properties"]["feature_type"] == "node"  # noqa: E731
    want_nodes = {f["id"] for f in full["features"] if node(f) and f["properties"]["floor"] == "1"}
    want_edges = {
        f["id"]
        for f in full["features"]
        if not node(f) and "1" in (f["properties"]["floor"], f["properties"]["floor_to"])
    }
    assert {f["id"] for f in doc["features"] if node(f)} == want_nodes
    assert {f["id"] for f in doc["features"] if not node(f)} == want_edges
    assert want_nodes and len(want_nodes) < sum(1 for f in full["features"] if node(f))
    assert any(f["properties"]["kind"] == "stair" for f in doc["features"] if not node(f))
    assert doc["properties"]["floor"] == "1"
    etag = r.headers["ETag"]
    assert etag != _routes(app_client, auth, user_token).headers["ETag"]
    again = app_client.get(
        "/v1/buildings/tiny/routes",
        params={"floor": "1"},
        headers={**auth(user_token), "If-None-Match": etag},
    )
    assert again.status_code == 304
    r = app_client.get("/v1/buildings/tiny/routes", params={"floor": "9"}, headers=auth(user_token))
    assert r.status_code == 404 and r.json()["field"] == "query.floor"
