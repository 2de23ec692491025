"""Floor-plan import endpoint: formats, report, re-import, orphans, bad input."""

from __future__ import annotations

from dataclasses import replace

import pytest

from oil.datasets import ilc_site
from oil.floorplan.geojson import dumps_geojson

pytestmark = pytest.mark.usefixtures("no_derived_hooks")  # storage alone; see conftest

URL = "/v1/admin/buildings/tiny/floorplan"


def _post(client, token, auth, data: bytes, content_type="application/geo+json", **params):
    return client.post(
        URL, content=data, params=params, headers={**auth(token), "Content-Type": content_type}
    )


def test_import_reports_counts_and_version(imported, app_client, user_token, auth) -> None:
    assert imported["building"] == "tiny"
    assert imported["plan_version"] == 1
    assert imported["format"] == "geojson"  # detected
    assert (imported["floors"], imported["spaces"], imported["portals"]) == (2, 8, 6)
    # the fixture draws each door once: one missing-partner warning per one-way portal
    assert [(e["severity"], e["code"], e["space"]) for e in imported["report"]] == [
        ("warning", "missing-partner", sp) for sp in ("1-A", "1-B", "1-C", "1-CORR")
    ]
    r = app_client.get("/v1/buildings/tiny", headers=auth(user_token))
    assert r.status_code == 200
    body = r.json()
    assert [f["name"] for f in body["floors"]] == ["1", "2"]
    assert body["space_count"] == 8


def test_import_needs_admin(app_client, user_token, auth, tiny_building) -> None:
    r = _post(app_client, user_token, auth, dumps_geojson(tiny_building))
    assert r.status_code == 403
    assert r.headers["content-type"].startswith("application/problem+json")
    r = app_client.post(
        URL, content=dumps_geojson(tiny_building), headers={"Content-Type": "application/geo+json"}
    )
    assert r.status_code == 401


def test_reimport_relinks_binds_and_reports_orphans(
    imported, app_client, admin_token, user_token, auth, tiny_building, post_bind, make_bind
) -> None:
    kept = post_bind(make_bind("1-A")).json()
    doomed = post_bind(make_bind("1-C")).json()
    assert kept["space_id"] is not None and doomed["space_id"] is not None
    # Re-import without room 1-C (and without its door).
    f1 = tiny_building.floors[0]
    f1b = replace(
        f1,
        spaces=tuple(s for s in f1.spaces if s.name != "1-C"),
        portals=tuple(p for p in f1.portals if "1-C" not in (p.source, p.target)),
    )
    smaller = replace(tiny_building, floors=(f1b, tiny_building.floors[1]))
    r = _post(app_client, admin_token, auth, dumps_geojson(smaller))
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["plan_version"] == 2
    assert out["spaces"] == 7
    assert [o["id"] for o in out["orphaned_binds"]] == [doomed["id"]]
    assert out["orphaned_binds"][0]["space"] == "1-C"
    a = app_client.get(f"/v1/binds/{kept['id']}", headers=auth(user_token)).json()
    c = app_client.get(f"/v1/binds/{doomed['id']}", headers=auth(user_token)).json()
    assert a["space_id"] == kept["space_id"] and not a["orphaned"]  # same id: upserted by name
    assert c["space_id"] is None and c["orphaned"] and c["space"] == "1-C"
    # Bring 1-C back: the orphan is re-linked.
    r = _post(app_client, admin_token, auth, dumps_geojson(tiny_building))
    assert r.json()["binds_relinked"] == 1 and r.json()["orphaned_binds"] == []
    c = app_client.get(f"/v1/binds/{doomed['id']}", headers=auth(user_token)).json()
    assert c["space_id"] is not None and not c["orphaned"]


def test_failed_reimport_leaves_previous_plan(imported, app_client, admin_token, auth) -> None:
    r = _post(app_client, admin_token, auth, b'{"type": "FeatureCollection", "oil:building": 1}')
    assert r.status_code == 422
    assert r.headers["content-type"].startswith("application/problem+json")
    body = app_client.get("/v1/buildings/tiny", headers=auth(admin_token)).json()
    assert body["plan_version"] == 1 and body["space_count"] == 8


def test_type_override_changes_category(app_client, admin_token, auth, tiny_building) -> None:
    r = _post(app_client, admin_token, auth, dumps_geojson(tiny_building), override="CONF=common")
    assert r.status_code == 200, r.text
    fc = app_client.get("/v1/buildings/tiny/floors/1/spaces", headers=auth(admin_token)).json()
    cats = {f["id"]: f["properties"]["category"] for f in fc["features"]}
    assert cats["1-C"] == "common" and cats["1-A"] == "room"


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"override": "CONF=nonsense"}, "query.override.0"),
        ({"override": "CONF"}, "query.override.0"),
        ({"units": "furlongs"}, "query.units"),
        ({"format": "pdf"}, "query.format"),
    ],
)
def test_bad_query_parameters(app_client, admin_token, auth, tiny_building, params, field) -> None:
    r = _post(app_client, admin_token, auth, dumps_geojson(tiny_building), **params)
    assert r.status_code == 422
    assert r.json()["field"] == field


def test_unsupported_content_type_is_415(app_client, admin_token, auth, tiny_building) -> None:
    r = _post(app_client, admin_token, auth, dumps_geojson(tiny_building), content_type="text/csv")
    assert r.status_code == 415
    assert r.json()["field"] == "header.Content-Type"


def _office_dxf(insunits: int, scale: float) -> bytes:
    import io

    from tests.oil.floorplan.test_dxf import office_doc

    out = io.StringIO()
    office_doc(insunits=insunits, scale=scale).write(out)
    return out.getvalue().encode()


def test_dxf_imports_with_its_header_units_dry_run_first(app_client, admin_token, auth) -> None:
    body = _office_dxf(insunits=4, scale=1000.0)  # millimetres, said by $INSUNITS
    headers = {**auth(admin_token), "Content-Type": "application/dxf"}
    url = "/v1/admin/buildings/cad/floorplan"
    dry = app_client.post(url, content=body, headers=headers, params={"dry_run": "true"})
    assert dry.status_code == 200, dry.text
    assert dry.json()["dry_run"] is True and dry.json()["spaces"] == 6
    assert app_client.get("/v1/buildings/cad", headers=auth(admin_token)).status_code == 404
    r = app_client.post(url, content=body, headers=headers)
    assert r.status_code == 200, r.text
    assert r.json()["format"] == "dxf" and r.json()["spaces"] == 6
    spaces = app_client.get("/v1/buildings/cad/floors/F1/spaces", headers=auth(admin_token))
    r1 = next(f for f in spaces.json()["features"] if f["properties"]["name"] == "R1")
    xs = [p[0] for p in r1["geometry"]["coordinates"][0]]
    assert (min(xs), max(xs)) == (0.0, 8.0)  # 0-8000 mm in metres


def test_a_broken_dxf_is_422_not_500(app_client, admin_token, auth) -> None:
    r = app_client.post(
        "/v1/admin/buildings/cad/floorplan",
        content=b"0\nSECTION\n2\nENTITIES\n0\nLWPOLYLINE\n10\nnot-a-number\n",
        headers={**auth(admin_token), "Content-Type": "application/dxf"},
    )
    assert r.status_code == 422, r.text
    assert r.json()["field"].startswith("body")


def test_empty_body_is_422(app_client, admin_token, auth) -> None:
    r = _post(app_client, admin_token, auth, b"  ")
    assert r.status_code == 422 and r.json()["field"] == "body"


BILLION_LAUGHS = b"""<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
<!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">]>
<corpus><building name="&lol3;"/></corpus>"""

XXE = b"""<?xml version="1.0"?>
<!DOCTYPE corpus [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>
<corpus><building name="&xxe;"/></corpus>"""


@pytest.mark.parametrize("doc", [BILLION_LAUGHS, XXE], ids=["entity-expansion", "external-entity"])
def test_xml_entities_are_refused(app_client, admin_token, auth, doc) -> None:
    r = _post(app_client, admin_token, auth, doc, content_type="application/xml")
    assert r.status_code in (400, 422), r.text
    assert r.json()["type"] == "urn:oil:problem:unsafe-xml"
    assert app_client.get("/v1/buildings", headers=auth(admin_token)).json() == []


def test_thesis_xml_import_in_feet(app_client, admin_token, auth) -> None:
    xml = b"""<corpus><building name="X"><floor name="1" level="1">
      <space name="R1" type="OFF"><contour><centroid x="5" y="5"/>
        <extent minx="0" miny="0" maxx="10" maxy="10"/>
        <point x="0" y="0"/><point x="10" y="0"/><point x="10" y="10"/><point x="0" y="10"/>
      </contour></space></floor></building></corpus>"""
    r = _post(app_client, admin_token, auth, xml, content_type="application/xml", units="ft")
    assert r.status_code == 200, r.text
    fc = app_client.get("/v1/buildings/tiny/floors/1/spaces", headers=auth(admin_token)).json()
    (feat,) = fc["features"]
    xs = [p[0] for p in feat["geometry"]["coordinates"][0]]
    assert max(xs) == pytest.approx(3.048)  # 10 ft in metres


@pytest.mark.data(ilc_site("site1") / "F1" / "geojson_map.json")
def test_mall_floor_import_over_http(app_client, admin_token, auth):
    path = ilc_site("site1") / "F1" / "geojson_map.json"
    r = _post(app_client, admin_token, auth, path.read_bytes(), content_type="application/json")
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["format"] in ("mall", None) and out["floors"] == 1
    assert out["spaces"] > 100 and out["portals"] > 100
    fc = app_client.get("/v1/buildings/tiny/floors", headers=auth(admin_token)).json()
    assert len(fc) == 1 and fc[0]["space_count"] == out["spaces"]


def _snapshot(app) -> dict:
    """Every table's rows (what a dry run must leave as it was), but a token's
    ``last_used_at``: access bookkeeping that any request may record (the dry run's own,
    when it is its token's first use)."""
    from sqlalchemy import select

    from server.api.deps import wait_for_touches
    from server.models import Base

    wait_for_touches()
    with app.state.sessionmaker() as s:
        return {
            name: sorted(
                map(repr, s.execute(select(*(c for c in t.c if c.name != "last_used_at"))).all())
            )
            for name, t in Base.metadata.tables.items()
        }


def test_dry_run_reports_orphans_and_writes_nothing(
    imported, app, app_client, admin_token, auth, tiny_building, post_bind, make_bind
) -> None:
    post_bind(make_bind("1-A"))
    doomed = post_bind(make_bind("1-C")).json()
    f1 = tiny_building.floors[0]
    f1b = replace(
        f1,
        spaces=tuple(s for s in f1.spaces if s.name != "1-C"),
        portals=tuple(p for p in f1.portals if "1-C" not in (p.source, p.target)),
    )
    smaller = replace(tiny_building, floors=(f1b, tiny_building.floors[1]))
    before = _snapshot(app)
    r = _post(app_client, admin_token, auth, dumps_geojson(smaller), dry_run="true")
    assert r.status_code == 200, r.text
    dry = r.json()
    assert dry["dry_run"] is True
    assert _snapshot(app) == before  # nothing stored
    # The dry run's answer is the real import's, but for dry_run.
    real = _post(app_client, admin_token, auth, dumps_geojson(smaller)).json()
    assert real["dry_run"] is False
    assert {**dry, "dry_run": False} == real
    assert [o["id"] for o in dry["orphaned_binds"]] == [doomed["id"]]
    assert (dry["plan_version"], dry["spaces"], dry["binds_linked"]) == (2, 7, 1)
    # Bringing 1-C back would re-link the orphan.
    back = _post(app_client, admin_token, auth, dumps_geojson(tiny_building), dry_run="true").json()
    assert back["binds_relinked"] == 1 and back["orphaned_binds"] == []


def test_dry_run_of_a_new_building_and_bad_files(app, app_client, admin_token, auth, tiny_building):
    before = _snapshot(app)
    r = _post(app_client, admin_token, auth, dumps_geojson(tiny_building), dry_run="true")
    assert r.status_code == 200, r.text
    assert r.json()["plan_version"] == 1 and r.json()["orphaned_binds"] == []
    assert _snapshot(app) == before
    r = _post(app_client, admin_token, auth, b'{"type": "FeatureCollection"', dry_run="true")
    assert r.status_code == 422 and r.json()["field"].startswith("body")
    r = _post(app_client, admin_token, auth, dumps_geojson(tiny_building), dry_run="maybe")
    assert r.status_code == 422 and r.json()["field"] == "query.dry_run"
    assert _snapshot(app) == before
