"""Bounded floor-plan imports: coordinates and size checked before any geometry work, the
route-network build within a time and memory budget (a child process for large plans)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from shapely.geometry import Polygon

from oil.floorplan.geojson import dumps_geojson
from oil.floorplan.model import Building, Floor, Space, SpaceCategory
from server.services import plan_limits
from server.services.plan_limits import PlanLimits, PlanTooLarge
from tests.oil.floorplan.test_mall import mall_doc
from tests.server.conftest import import_plan


def _post(client, headers, body: bytes, media="application/geo+json", **params):
    return client.post(
        "/v1/admin/buildings/mall/floorplan",
        content=body,
        params=params,
        headers={**headers, "Content-Type": media},
    )


def test_a_mall_plan_with_coordinates_out_of_range_is_refused_before_geometry(
    app_client, admin_token, auth, monkeypatch
):
    doc = mall_doc()
    doc["features"][3]["geometry"]["coordinates"][0][2] = [1.0e7, 30.0]
    called = []
    monkeypatch.setattr(
        "server.services.floorplans.load_floorplan", lambda *a, **k: called.append(1)
    )
    r = _post(app_client, auth(admin_token), json.dumps(doc).encode(), format="mall")
    assert r.status_code == 422, r.text
    assert r.json()["field"] == "body.features.3.geometry.coordinates.0.2"
    assert "longitude/latitude" in r.json()["detail"]
    assert called == []  # refused before the parser built any geometry


@pytest.mark.parametrize(
    ("value", "words"), [(1.0e9, "beyond ±10000000 m"), (float("nan"), "not finite")]
)
def test_an_oil_geojson_plan_with_wild_coordinates_is_422(
    app_client, admin_token, auth, tiny_building, value, words
):
    doc = json.loads(dumps_geojson(tiny_building))
    feature = next(f for f in doc["features"] if f["geometry"]["type"] == "Polygon")
    feature["geometry"]["coordinates"][0][1] = [value, 0.0]
    r = _post(app_client, auth(admin_token), json.dumps(doc).encode())
    assert r.status_code == 422, r.text
    assert r.json()["field"].startswith("body.features.") and words in r.json()["detail"]


def test_vertex_limit(tiny_building):
    n = plan_limits.check_building(tiny_building, PlanLimits())
    assert n == plan_limits.vertex_count(tiny_building) > 20
    with pytest.raises(PlanTooLarge, match="35 vertices, more than 20"):
        plan_limits.check_building(tiny_building, PlanLimits(max_vertices=20))
    doc = dumps_geojson(tiny_building)
    with pytest.raises(PlanTooLarge, match="more than 20 vertices"):
        plan_limits.check_document(doc, "geojson", PlanLimits(max_vertices=20))


def test_a_floor_wider_than_the_extent_bound_is_refused(tiny_building):
    plan_limits.check_building(tiny_building, PlanLimits())
    with pytest.raises(PlanTooLarge, match="floor '1' spans .* m, more than 5 m"):
        plan_limits.check_building(tiny_building, PlanLimits(max_extent=5.0))


def test_the_thesis_plans_projected_coordinates_are_accepted(app_client, admin_token, auth):
    # The thesis plans carry state-plane coordinates (hundreds of km from the origin).
    from tests.server.api.routes.test_admin_values import FIXTURES

    xml = (FIXTURES / "figure_7_1.xml").read_bytes()
    r = _post(app_client, auth(admin_token), xml, media="application/xml")
    assert r.status_code == 200, r.text


def test_a_parsed_plan_beyond_the_coordinate_bound_is_refused(tiny_building):
    with pytest.raises(PlanTooLarge, match="space '1-B' on floor '1'.*beyond ±5 m"):
        plan_limits.check_building(tiny_building, PlanLimits(max_coordinate=5.0))


@pytest.fixture
def isolated(app):
    """Every plan's route network built in a child process (the large-plan path)."""

    def use(**limits):
        s = app.state.settings.model_copy(update={"route_build_isolate_vertices": 0, **limits})
        app.state.settings = s
        return s

    return use


def test_the_route_build_in_a_child_process_stores_the_same_network(
    app_client, admin_token, auth, tiny_building, isolated, app
):
    assert import_plan(app_client, auth(admin_token), "tiny", tiny_building).status_code == 200
    here = app_client.get("/v1/buildings/tiny/routes", headers=auth(admin_token)).json()
    isolated(route_build_seconds=120.0)
    assert import_plan(app_client, auth(admin_token), "tiny", tiny_building).status_code == 200
    there = app_client.get("/v1/buildings/tiny/routes", headers=auth(admin_token)).json()
    assert there["features"] == here["features"]


def test_a_route_build_beyond_its_time_budget_is_a_422_and_nothing_is_stored(
    app_client, admin_token, auth, tiny_building, isolated
):
    isolated(route_build_seconds=0.001)
    r = import_plan(app_client, auth(admin_token), "tiny", tiny_building)
    assert r.status_code == 422 and r.json()["type"] == "urn:oil:problem:route-build-budget"
    assert "within 0.001 s" in r.json()["detail"]
    assert app_client.get("/v1/buildings/tiny", headers=auth(admin_token)).status_code == 404
    assert plan_limits.abandon_builds() == 0  # the child was killed and reaped


def _hall(n: int) -> Building:
    """One floor, one round hall of ``n`` vertices (its triangulation needs memory)."""
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    hall = Polygon(np.column_stack((50 * np.cos(t), 50 * np.sin(t))))
    s = Space("hall", "LOBBY", SpaceCategory.COMMON, (0.0, 0.0), hall)
    return Building("b", (Floor("F1", 0, 0.0, (s,)),))


def test_a_route_build_beyond_its_memory_budget_is_a_422():
    # the child forks from a server that has the builder imported: the budget is met or
    # not by the build itself (here GEOS's allocations), not by its imports
    hall = _hall(20_000)
    budget = PlanLimits(isolate_vertices=0, build_memory_mb=2048, build_seconds=120)
    assert plan_limits.build_routes(hall, budget, vertices=20_000).error is None
    with pytest.raises(PlanTooLarge, match="more than 64 MiB") as err:
        plan_limits.build_routes(
            hall,
            PlanLimits(isolate_vertices=0, build_memory_mb=64, build_seconds=120),
            vertices=20_000,
        )
    assert err.value.code == "route-build-budget"


def _room_xml(x0: float, x1: float) -> bytes:
    return (
        '<corpus><building name="b"><floor name="f" level="0"><space name="s" type="OFF">'
        f'<contour><point x="{x0}" y="0"/><point x="{x1}" y="0"/><point x="{x1}" y="5"/>'
        f'<point x="{x0}" y="5"/></contour></space></floor></building></corpus>'
    ).encode()


@pytest.mark.parametrize(
    ("x0", "x1", "words"),
    [
        (0.0, 6000.0, "spans 6000 m, more than 5000 m (OIL_PLAN_MAX_EXTENT)"),
        (2.0e7, 2.0e7 + 5.0, "beyond ±10000000 m (OIL_PLAN_MAX_COORDINATE)"),
    ],
)
@pytest.mark.parametrize("dry_run", ["true", "false"])
def test_a_dry_run_refuses_what_the_import_refuses(
    app_client, admin_token, auth, x0, x1, words, dry_run
):
    # A thesis XML plan is checked after parsing (check_building); the dry run used to
    # skip that check and answer 200 for a plan the import then refused.
    r = _post(app_client, auth(admin_token), _room_xml(x0, x1), "application/xml", dry_run=dry_run)
    assert r.status_code == 422, r.text
    assert r.json()["field"] == "body" and words in r.json()["detail"]
    assert app_client.get("/v1/buildings/mall", headers=auth(admin_token)).status_code == 404
