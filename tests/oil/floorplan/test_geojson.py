"""OIL's own GeoJSON: a lossless round trip of every Building field."""

from __future__ import annotations

import json

import pytest
import shapely
from floorplan_strategies import buildings
from hypothesis import HealthCheck, given, settings

from oil.floorplan.errors import FloorPlanError
from oil.floorplan.geojson import dump_geojson, dumps_geojson, is_oil_geojson, load_geojson
from oil.floorplan.model import Building, Floor, Portal, PortalKind, Space, SpaceCategory
from oil.sim.building import generate_office_building

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _same(a: Building, b: Building) -> None:
    assert a == b
    assert a.metadata == b.metadata  # not part of Building equality
    for f, g in zip(a.floors, b.floors, strict=True):
        for s, t in zip(f.spaces, g.spaces, strict=True):
            # exact floats, including the holes
            if s.polygon is not None:
                assert shapely.equals_identical(s.polygon, t.polygon)
            assert s.centroid == t.centroid


@SETTINGS
@given(buildings(holes=True))
def test_lossless_round_trip_through_json_text(b):
    text = dumps_geojson(b)
    res = load_geojson(text, validate=False)
    _same(res.building, b)
    # and the dict form, and the serialisation is stable
    _same(load_geojson(dump_geojson(b), validate=False).building, b)
    assert dumps_geojson(res.building) == text


@SETTINGS
@given(buildings(holes=True))
def test_validation_leaves_a_clean_building_unchanged(b):
    res = load_geojson(dumps_geojson(b))
    assert res.report == ()
    _same(res.building, b)


def test_generated_building_round_trip_and_layout():
    b = generate_office_building(seed=3, floors=2)
    doc = json.loads(dumps_geojson(b))
    assert doc["type"] == "FeatureCollection" and is_oil_geojson(doc)
    assert doc["oil:floors"][1] == {"name": "F2", "level": 1, "elevation": 3.5}
    kinds = {f["properties"]["oil:feature"] for f in doc["features"]}
    assert kinds == {"space", "portal"}
    door = next(f for f in doc["features"] if f["properties"].get("kind") == "explicit")
    assert door["geometry"]["type"] == "Point"  # display geometry of a door
    opening = next(f for f in doc["features"] if f["properties"].get("kind") == "implicit")
    assert opening["geometry"]["type"] == "LineString"
    res = load_geojson(doc)
    assert res.report == ()
    _same(res.building, b)


def test_point_only_space_and_missing_centroid():
    sq = Space("a", "OFF", SpaceCategory.ROOM, (0.5, 0.5))
    b = Building("x", (Floor("0", 0, 0.0, (sq,)),))
    doc = dump_geojson(b)
    assert doc["features"][0]["geometry"] is None
    _same(load_geojson(doc).building, b)
    doc["features"][0]["properties"]["centroid"] = None
    with pytest.raises(FloorPlanError) as e:
        load_geojson(doc)
    assert e.value.code == "missing-geometry" and e.value.space == "a"


def _doc_with(**props):
    b = Building(
        "x",
        (
            Floor(
                "0",
                0,
                0.0,
                (
                    Space("a", "OFF", SpaceCategory.ROOM, (0.5, 0.5)),
                    Space("b", "OFF", SpaceCategory.ROOM, (1.5, 0.5)),
                ),
                (Portal("a", "b", PortalKind.EXPLICIT),),
            ),
        ),
    )
    doc = dump_geojson(b)
    for feature, updates in props.items():
        idx = {"space": 0, "portal": 2}[feature]
        doc["features"][idx]["properties"].update(updates)
    return doc


@pytest.mark.parametrize(
    ("doc", "code", "field"),
    [
        (b"not json", "invalid-json", "body"),
        (b"[1, 2]", "invalid-json", "body"),
        (b'{"type": "FeatureCollection", "features": []}', "unsupported-format", "oil:building"),
        (b'{"oil:building": {}, "oil:version": 7}', "unsupported-format", "oil:version"),
        (_doc_with(space={"category": "nope"}), "invalid-value", "properties.category"),
        (_doc_with(portal={"kind": "wormhole"}), "invalid-value", "properties.kind"),
        (_doc_with(portal={"direction": "sideways"}), "invalid-value", "properties.direction"),
        (_doc_with(portal={"edge_index": 1.5}), "invalid-value", "properties.edge_index"),
        (_doc_with(portal={"param": "half"}), "invalid-value", "properties.param"),
        (_doc_with(space={"centroid": [1]}), "invalid-value", "properties.centroid"),
        (_doc_with(space={"triangles": [[0, None, 1]]}), "invalid-value", "properties.triangles"),
        (_doc_with(space={"triangles": 7}), "invalid-value", "properties.triangles"),
        (_doc_with(space={"triangles": [[0, 1]]}), "invalid-value", "properties.triangles"),
    ],
)
def test_bad_documents(doc, code, field):
    with pytest.raises(FloorPlanError) as e:
        load_geojson(doc)
    assert (e.value.code, e.value.field) == (code, field)


def test_bad_polygon_geometry_names_the_space():
    doc = _doc_with()
    doc["features"][0]["geometry"] = {"type": "Polygon", "coordinates": [[[0, 0], [1, 0]]]}
    with pytest.raises(FloorPlanError) as e:
        load_geojson(doc)
    assert (e.value.code, e.value.space) == ("degenerate-polygon", "a")
    doc["features"][0]["geometry"] = {
        "type": "Polygon",
        "coordinates": [[[0, 0], [1, 1], [1, 0], [0, 1], [0, 0]]],
    }  # a bow tie: not repairable
    with pytest.raises(FloorPlanError) as e:
        load_geojson(doc)
    assert (e.value.code, e.value.space) == ("invalid-polygon", "a")
