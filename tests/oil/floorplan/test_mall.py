"""The ILC shopping-mall format: a tiny synthetic floor (lon/lat) and, when present, the real
site (../shared/data/ilc/site1)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from oil.datasets import ilc_site
from oil.floorplan.mall import MallOptions, load_mall_floor, load_mall_site
from oil.floorplan.model import PortalKind, SpaceCategory
from oil.floorplan.validation import validate_and_repair


def _ll(pts):
    return [[120.0 + x * 1e-5, 30.0 + y * 1e-5] for x, y in pts]


def _rect(x0, y0, x1, y1):
    return _ll([(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)])


def mall_doc() -> dict:
    """Two outline parts (0-60 and 70-100 m wide, 100 m tall, frame 100 x 100 m); units: a
    back room B behind shop A, shop C, an atrium void, a kiosk in the walkway, shop E."""
    feats = [
        {
            "type": "Feature",
            "properties": {"type": "floor", "name": "F1"},
            "geometry": {
                "type": "MultiPolygon",
                "coordinates": [[_rect(0, 0, 60, 100)], [_rect(70, 0, 100, 100)]],
            },
        }
    ]
    units = {
        "B": (0, 0, 20, 5),
        "A": (0, 5, 20, 15),
        "C": (20, 0, 40, 15),
        "zhongkong": (25, 40, 35, 60),
        "kiosk": (10, 70, 14, 74),
        "E": (70, 0, 100, 20),
        "fuzhumian": (50, 90, 60, 100),
    }
    for name, r in units.items():
        feats.append(
            {
                "type": "Feature",
                "properties": {"name": name, "display": name},
                "geometry": {"type": "Polygon", "coordinates": [_rect(*r)]},
            }
        )
    return {"type": "FeatureCollection", "features": feats}


@pytest.fixture
def floor():
    res = load_mall_floor(
        json.dumps(mall_doc()).encode(), floor_name="F1", level=1, width=100.0, height=100.0
    )
    return res


def test_frame_and_spaces(floor):
    f = floor.building.floors[0]
    names = set(f.space_names)
    assert {"F1/A", "F1/B", "F1/C", "F1/zhongkong", "F1/kiosk", "F1/E"} <= names
    walks = [s for s in f.spaces if s.name.startswith("F1/walk#")]
    assert len(walks) == 2  # one per outline part: nothing bridged
    assert all(s.category is SpaceCategory.CORRIDOR for s in walks)
    a = f.space("F1/A")
    assert np.allclose(a.polygon.bounds, (0, 5, 20, 15), atol=1e-6)  # metric frame
    assert f.space("F1/zhongkong").category is SpaceCategory.INACCESSIBLE
    assert f.space("F1/A").category is SpaceCategory.ROOM
    assert f.space("F1/fuzhumian").type_code == "AUX"
    area = sum(s.polygon.area for s in f.spaces)
    assert area == pytest.approx(60 * 100 + 30 * 100, rel=0.01)  # a partition of the outline
    assert any(i.code == "walkable_components" for i in floor.report)


def test_implicit_portals_on_shared_boundary(floor):
    f = floor.building.floors[0]
    a = f.space("F1/A")
    ps = [p for p in f.portals if p.source == "F1/A" and p.kind is PortalKind.IMPLICIT]
    assert ps
    for p in ps:
        assert p.target.startswith("F1/walk#")
        assert 0 <= p.min_param <= p.max_param <= 1
        pa, pb = (
            a.point_on_edge(p.edge_index, p.min_param),
            a.point_on_edge(p.edge_index, p.max_param),
        )
        walk = f.space(p.target).polygon
        assert walk.distance(__import__("shapely").Point(*((pa + pb) / 2))) < 0.6
    # the partner on the walkable side
    assert any(p.source.startswith("F1/walk#") and p.target == "F1/A" for p in f.portals)
    # the kiosk sits in a hole of the walkable area: partner without a position
    back = [p for p in f.portals if p.target == "F1/kiosk"]
    assert back and all(p.edge_index is None for p in back)


def test_back_room_gets_a_door_to_its_longest_neighbour(floor):
    f = floor.building.floors[0]
    doors = [p for p in f.portals if p.kind is PortalKind.EXPLICIT]
    assert {(p.source, p.target) for p in doors} == {("F1/B", "F1/A"), ("F1/A", "F1/B")}
    b = f.space("F1/B")
    d = next(p for p in doors if p.source == "F1/B")
    pt = b.point_on_edge(d.edge_index, d.param)
    assert pt[1] == pytest.approx(5.0, abs=1e-6)  # on the wall shared with A
    assert not any(i.code == "unit_unreachable" for i in floor.report)


def test_isolated_unit_reported():
    doc = mall_doc()
    # a unit enclosed by inaccessible units only
    doc["features"] += [
        {
            "type": "Feature",
            "properties": {"name": "feikaifangquyu"},
            "geometry": {"type": "Polygon", "coordinates": [_rect(80, 50, 90, 60)]},
        },
    ]
    doc["features"][0]["geometry"]["coordinates"].append([_rect(200, 200, 210, 210)])
    doc["features"].append(
        {
            "type": "Feature",
            "properties": {"name": "island"},
            "geometry": {"type": "Polygon", "coordinates": [_rect(200, 200, 210, 210)]},
        }
    )
    res = load_mall_floor(doc, floor_name="F1", level=1, width=210.0, height=210.0)
    assert [i.space for i in res.report if i.code == "unit_unreachable"] == ["F1/island"]


def test_without_width_uses_equirectangular():
    res = load_mall_floor(mall_doc(), floor_name="F1", level=0)
    b = res.building.floors[0].space("F1/A").polygon.bounds
    # 20 m of 1e-5 deg longitude at 30 deg N ~ 19.3 m
    assert b[2] - b[0] == pytest.approx(20 * 1e-5 * 111_320 * np.cos(np.radians(30.0005)), rel=1e-3)
    assert "equirectangular" in res.building.metadata["frame"]


def test_bad_input():
    with pytest.raises(ValueError):
        load_mall_floor(b"not json", floor_name="F1", level=0)
    with pytest.raises(ValueError):
        load_mall_floor({"type": "FeatureCollection", "features": []}, floor_name="F1", level=0)


def test_options_tolerance_changes_nothing_structural(floor):
    res = load_mall_floor(
        mall_doc(),
        floor_name="F1",
        level=1,
        width=100.0,
        height=100.0,
        options=MallOptions(tolerance=0.3),
    )
    assert res.building.floors[0].space_names == floor.building.floors[0].space_names


def test_io_dispatches_mall_format():
    from oil.floorplan.io import load_floorplan

    res = load_floorplan(json.dumps(mall_doc()).encode(), format="mall", floor_name="F1", level=1)
    assert "F1/A" in res.building.floors[0].space_names


site = ilc_site("site1")
needs_site = pytest.mark.data(site / "F1" / "geojson_map.json", site / "F1" / "floor_info.json")


@needs_site
def test_real_floor_f1():
    info = json.loads((site / "F1" / "floor_info.json").read_text())["map_info"]
    res = load_mall_floor(
        (site / "F1" / "geojson_map.json").read_bytes(),
        floor_name="F1",
        level=1,
        width=info["width"],
        height=info["height"],
    )
    f = res.building.floors[0]
    xs = np.concatenate([s.contour[:, 0] for s in f.spaces if s.name.startswith("F1/walk")])
    assert xs.min() >= -1 and xs.max() <= info["width"] + 1
    assert len(f.spaces) > 150
    assert not [i for i in res.report if i.code == "unit_unreachable"]
    names = f.space_names
    assert len(set(names)) == len(names)


def test_site_folder_floor_order(tmp_path):
    for name in ("F2", "B1", "F1"):
        d = tmp_path / name
        d.mkdir()
        (d / "geojson_map.json").write_text(json.dumps(mall_doc()))
        (d / "floor_info.json").write_text(
            json.dumps({"map_info": {"width": 100.0, "height": 100.0}})
        )
    (tmp_path / "notes").mkdir()
    res = load_mall_site(tmp_path)
    b = res.building
    assert [f.name for f in b.floors] == ["B1", "F1", "F2"]
    assert [f.level for f in b.floors] == [-1, 1, 2]
    assert not any(p.is_vertical for p in b.portals())  # escalators are not drawn
    names = [s.name for f in b.floors for s in f.spaces]
    assert len(set(names)) == len(names)  # floor-prefixed: building-unique
    assert np.allclose(b.floors[0].space("B1/A").polygon.bounds, (0, 5, 20, 15), atol=1e-6)
    with pytest.raises(ValueError):
        load_mall_site(tmp_path / "notes")


def test_unit_inside_another_gets_an_inner_door():
    doc = mall_doc()
    doc["features"].append(
        {
            "type": "Feature",
            "properties": {"name": "xiuxiqu"},
            "geometry": {"type": "Polygon", "coordinates": [_rect(5, 8, 8, 10)]},
        }
    )
    f = load_mall_floor(doc, floor_name="F1", level=1, width=100.0, height=100.0).building.floors[0]
    seat = f.space("F1/xiuxiqu")
    assert seat.category is SpaceCategory.COMMON
    out = [p for p in f.portals if p.source == "F1/xiuxiqu"]
    assert [(p.target, p.kind) for p in out] == [("F1/A", PortalKind.EXPLICIT)]
    pt = seat.point_on_edge(out[0].edge_index, out[0].param)
    assert f.space("F1/A").polygon.contains(__import__("shapely").Point(*pt))
    back = [p for p in f.portals if p.source == "F1/A" and p.target == "F1/xiuxiqu"]
    assert len(back) == 1 and back[0].edge_index is None
    from oil.routes.build import build_route_network

    net = build_route_network(
        load_mall_floor(doc, floor_name="F1", level=1, width=100.0, height=100.0).building
    )
    assert "F1/xiuxiqu" not in net.unreachable_spaces(["F1/xiuxiqu", "F1/A"])


@needs_site
def test_real_floor_f1_has_no_within_tolerance_warnings():
    # Partner distances of 0.5004 m were reported "0.500 m away (tolerance 0.5 m)": 32 on F1.
    info = json.loads((site / "F1" / "floor_info.json").read_text())["map_info"]
    res = load_mall_floor(
        (site / "F1" / "geojson_map.json").read_bytes(),
        floor_name="F1",
        level=1,
        width=info["width"],
        height=info["height"],
    )
    checked = validate_and_repair(res.building)  # as oil.floorplan.io's import runs it
    printed = [i.message for i in checked.report if "(tolerance 0.5 m)" in i.message]
    assert not [m for m in printed if " 0.500 m " in m], printed[:3]
