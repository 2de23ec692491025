"""Floor-plan import refuses names and numbers the back ends treat differently, with the
same 422 naming the field on SQLite and PostgreSQL; Chinese names import and export."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from shapely.geometry import box

from oil.floorplan.geojson import dump_geojson
from oil.floorplan.limits import MAX_NAME_LENGTH
from oil.floorplan.model import Building, Floor, Portal, PortalKind, Space, SpaceCategory

pytestmark = pytest.mark.usefixtures("no_derived_hooks")
FIXTURES = Path(__file__).parents[3] / "oil" / "floorplan" / "fixtures"
GEOJSON = {"Content-Type": "application/geo+json"}


def mall_like() -> Building:
    """Two shops and a corridor with Chinese names, one floor (a small synthetic plan)."""
    spaces = (
        Space("一楼/星巴克", "SHOP", SpaceCategory.ROOM, (2.0, 2.0), box(0, 0, 4, 4)),
        Space("一楼/走廊", "CORR", SpaceCategory.CORRIDOR, (6.0, 2.0), box(4, 0, 8, 4)),
        Space('一楼/"书店"', "SHOP", SpaceCategory.ROOM, (10.0, 2.0), box(8, 0, 12, 4)),
    )
    portals = (
        Portal(
            "一楼/星巴克",
            "一楼/走廊",
            PortalKind.IMPLICIT,
            edge_index=0,
            min_param=0.2,
            max_param=0.8,
        ),
        Portal(
            "一楼/走廊",
            "一楼/星巴克",
            PortalKind.IMPLICIT,
            edge_index=2,
            min_param=0.2,
            max_param=0.8,
        ),
    )
    return Building("商场", (Floor("一楼", 1, 0.0, spaces, portals),))


def _post(client, headers, name: str, doc: dict[str, Any] | bytes):
    raw = doc if isinstance(doc, bytes) else json.dumps(doc).encode()
    return client.post(
        f"/v1/admin/buildings/{name}/floorplan", content=raw, headers={**headers, **GEOJSON}
    )


def test_chinese_names_import_and_export_with_a_hashed_etag(app_client, admin_token, auth):
    h = auth(admin_token)
    for name in ("商场", 'mall "one"'):
        r = _post(app_client, h, name, dump_geojson(mall_like()))
        assert r.status_code == 200 and r.json()["report"] == [], r.text
        out = app_client.get(f"/v1/buildings/{name}/floorplan", headers=h)
        assert out.status_code == 200, out.text
        etag = out.headers["etag"]
        assert etag.startswith('"plan-') and etag.isascii() and etag.count('"') == 2
        names = {
            f["properties"]["name"] for f in out.json()["features"] if "name" in f["properties"]
        }
        assert "一楼/星巴克" in names
        again = _post(app_client, h, f"{name} copy", out.content)  # re-importable
        assert again.status_code == 200, again.text


def test_the_etag_follows_the_plan_version(app_client, admin_token, auth):
    h = auth(admin_token)
    tags = []
    for _ in range(2):
        assert _post(app_client, h, "商场", dump_geojson(mall_like())).status_code == 200
        tags.append(app_client.get("/v1/buildings/商场/floorplan", headers=h).headers["etag"])
    assert tags[0] != tags[1]


def _with(change) -> dict[str, Any]:
    doc = dump_geojson(mall_like())
    change(doc)
    return doc


def _floor(key, value):
    return lambda doc: doc["oil:floors"][0].__setitem__(key, value)


def _space_name(value):
    def change(doc):
        doc["features"][0]["properties"]["name"] = value
        doc["features"][0]["id"] = value

    return change


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (_floor("level", 10**20), "body.oil:floors[0].level"),
        (_floor("level", -(10**20)), "body.oil:floors[0].level"),
        (_floor("elevation", math.nan), "body.oil:floors[0].elevation"),
        (_floor("elevation", math.inf), "body.oil:floors[0].elevation"),
        (_space_name("a\x00b"), "body.floors.0.spaces.0.name"),
        (_space_name("x" * (MAX_NAME_LENGTH + 1)), "body.floors.0.spaces.0.name"),
        (_space_name("  "), "body.floors.0.spaces.0.name"),
    ],
)
def test_values_the_back_ends_disagree_on_are_one_422(app_client, admin_token, auth, change, field):
    h = auth(admin_token)
    r = _post(app_client, h, "商场", _with(change))
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["field"] == field
    assert app_client.get("/v1/buildings/商场", headers=h).status_code == 404  # nothing stored


def test_a_nul_in_a_floor_name_is_422(app_client, admin_token, auth):
    def change(doc):
        doc["oil:floors"][0]["name"] = "F\x001"
        for f in doc["features"]:
            f["properties"]["floor"] = "F\x001"

    r = _post(app_client, auth(admin_token), "商场", _with(change))
    assert r.status_code == 422 and r.json()["field"] == "body.floors.0.name", r.text


@pytest.mark.parametrize("name", ["%20%20", "...", "a..b", "x" * (MAX_NAME_LENGTH + 1)])
def test_building_names_are_validated(app_client, admin_token, auth, name):
    r = _post(app_client, auth(admin_token), name, dump_geojson(mall_like()))
    assert r.status_code == 422 and r.json()["field"] == "path.building", r.text


def test_a_space_name_binds_accept_imports(app_client, admin_token, user_token, auth):
    from tests.server.conftest import bind_payload

    longest = "店" * MAX_NAME_LENGTH
    r = _post(app_client, auth(admin_token), "商场", _with(_space_name(longest)))
    assert r.status_code == 200, r.text
    body = bind_payload(longest, building="商场")
    r = app_client.post("/v1/binds", json=body, headers=auth(user_token))
    assert r.status_code == 201, r.text


@pytest.mark.parametrize("ctype", ["application/geo+json", "application/json"])
def test_xml_sent_as_json_is_refused_not_sniffed(app_client, admin_token, auth, ctype):
    xml = (FIXTURES / "figure_7_1.xml").read_bytes()  # a valid thesis plan
    as_xml = {**auth(admin_token), "Content-Type": "application/xml"}
    assert (
        app_client.post("/v1/admin/buildings/x/floorplan", content=xml, headers=as_xml).status_code
        == 200
    )
    r = app_client.post(
        "/v1/admin/buildings/x/floorplan",
        content=xml,
        headers={**auth(admin_token), "Content-Type": ctype},
    )
    assert r.status_code == 422 and r.json()["field"] == "body", r.text
