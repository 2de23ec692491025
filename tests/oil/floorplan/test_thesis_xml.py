"""Thesis floor-plan XML (§7.1, Figure 7-1): parsing, safety, writing, round trips."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from floorplan_strategies import buildings, by_source
from hypothesis import HealthCheck, given, settings

from oil.floorplan.errors import FloorPlanError
from oil.floorplan.model import Direction, PortalKind, SpaceCategory
from oil.floorplan.thesis_xml import dump_thesis_xml, load_thesis_xml

FT = 0.3048
FIXTURE = Path(__file__).parent / "fixtures" / "figure_7_1.xml"


@pytest.fixture(scope="module")
def fig():
    return load_thesis_xml(FIXTURE.read_bytes(), units="ft")


def test_figure_7_1_structure(fig):
    b = fig.building
    assert b.name == "32"
    assert [f.name for f in b.floors] == ["32-2", "32-3"]
    assert [f.level for f in b.floors] == [2, 3]
    # no elevation attribute: level * 3.5 m
    assert [f.elevation for f in b.floors] == [7.0, 10.5]
    spaces = b.spaces()
    assert set(spaces) == {"32-200S13", "32-300S13", "32-331CA.b", "32-397"}
    assert spaces["32-300S13"].category is SpaceCategory.VERTICAL
    assert spaces["32-331CA.b"].category is SpaceCategory.CORRIDOR  # "P_CIRC" normalised
    assert spaces["32-397"].category is SpaceCategory.ROOM
    assert b.metadata["format"] == "thesis-xml"


def test_figure_7_1_geometry_in_metres(fig):
    s = fig.building.spaces()["32-300S13"]
    # the closing point (a repeat of the first) is not part of the contour
    assert s.contour.shape == (4, 2)
    np.testing.assert_allclose(s.contour[0], [710440 * FT, 496430 * FT])
    np.testing.assert_allclose(s.centroid, [710445 * FT, 496440 * FT])
    assert s.polygon.area == pytest.approx(10 * 20 * FT * FT)
    # the triangle pointing at the closing point (index 4) is mapped to point 0
    assert s.triangles == ((1, 0, 2), (2, 0, 3))
    # a space without <centroid>/<extent> is fine: centroid from the polygon
    conf = fig.building.spaces()["32-397"]
    np.testing.assert_allclose(conf.centroid, [710460 * FT, 496430 * FT])


def test_figure_7_1_portals(fig):
    ps = {(p.source, p.target): p for p in fig.building.portals()}
    assert len(ps) == 6
    down = ps[("32-300S13", "32-200S13")]
    assert down.kind is PortalKind.STAIR and down.direction is Direction.DOWN
    assert down.is_vertical and down.edge_index is None
    assert ps[("32-200S13", "32-300S13")].direction is Direction.UP
    imp = ps[("32-300S13", "32-331CA.b")]
    assert imp.kind is PortalKind.IMPLICIT
    assert (imp.edge_index, imp.min_param, imp.max_param) == (1, 0.5, 1.0)
    door = ps[("32-331CA.b", "32-397")]
    assert door.kind is PortalKind.EXPLICIT and door.edge_index == 0
    assert door.param == pytest.approx(1 / 3, abs=1e-9)
    # the portal lives on the floor of its source space
    assert down in fig.building.floor("32-3").portals
    # the door's two sides coincide: the report has no partner warnings
    spaces = fig.building.spaces()
    a = spaces["32-331CA.b"].point_on_edge(0, door.param)
    back = ps[("32-397", "32-331CA.b")]
    c = spaces["32-397"].point_on_edge(back.edge_index, back.param)
    assert np.linalg.norm(a - c) < 1e-6
    assert fig.report == ()


def test_units_float_and_metres():
    data = FIXTURE.read_bytes()
    m = load_thesis_xml(data, units="m").building.spaces()["32-397"]
    f = load_thesis_xml(data, units=FT).building.spaces()["32-397"]
    assert f.polygon.area == pytest.approx(m.polygon.area * FT * FT)


@pytest.mark.parametrize("root", ["building", "floor", "space"])
def test_other_roots(root):
    space = (
        '<space type="OFF" name="R1"><contour><point x="0" y="0"/><point x="4" y="0"/>'
        '<point x="4" y="3"/><point x="0" y="3"/></contour></space>'
    )
    doc = {
        "space": space,
        "floor": f'<floor name="L1" level="1">{space}</floor>',
        "building": f'<building name="B"><floor name="L1" level="1">{space}</floor></building>',
    }[root]
    res = load_thesis_xml(doc.encode(), building_name="Named")
    assert res.building.name == "Named"
    s = res.building.spaces()["R1"]
    assert s.polygon.area == 12.0 and s.centroid == (2.0, 1.5)
    assert res.issues(code="centroid-recomputed")


def test_multi_building_corpus_needs_a_name():
    one = (
        '<building name="{n}"><floor name="1"><space type="OFF" name="{n}-1"><contour>'
        '<centroid x="1" y="1"/></contour></space></floor></building>'
    )
    doc = f"<corpus>{one.format(n='A')}{one.format(n='B')}</corpus>".encode()
    with pytest.raises(FloorPlanError) as e:
        load_thesis_xml(doc)
    assert e.value.code == "ambiguous-building"
    b = load_thesis_xml(doc, building_name="B").building
    assert b.name == "B" and set(b.spaces()) == {"B-1"}
    assert b.spaces()["B-1"].polygon is None  # a point-only space


def test_type_overrides_and_category_attribute():
    doc = (
        b'<floor name="1"><space type="WIDGET" name="a" category="common"><contour>'
        b'<centroid x="0" y="0"/></contour></space><space type="OFF" name="b"><contour>'
        b'<centroid x="1" y="0"/></contour></space></floor>'
    )
    s = load_thesis_xml(doc).building.spaces()
    assert s["a"].category is SpaceCategory.COMMON  # OIL's category attribute
    assert s["b"].category is SpaceCategory.ROOM
    s = load_thesis_xml(
        doc, type_overrides={"widget": "vertical", "OFF": "other"}
    ).building.spaces()
    assert s["a"].category is SpaceCategory.VERTICAL  # overrides win over the attribute
    assert s["b"].category is SpaceCategory.OTHER
    with pytest.raises(FloorPlanError) as e:
        load_thesis_xml(doc, type_overrides={"OFF": "nope"})
    assert e.value.code == "invalid-override"


BILLION_LAUGHS = b"""<?xml version="1.0"?>
<!DOCTYPE lolz [
 <!ENTITY lol "lol">
 <!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
 <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
 <!ENTITY lol4 "&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;">
]>
<corpus name="&lol4;"/>"""

EXTERNAL = b"""<?xml version="1.0"?>
<!DOCTYPE corpus [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>
<corpus><building name="&xxe;"/></corpus>"""

DTD_ONLY = b"""<?xml version="1.0"?>
<!DOCTYPE corpus SYSTEM "http://example.com/corpus.dtd">
<corpus/>"""


@pytest.mark.parametrize(
    "doc",
    [BILLION_LAUGHS, EXTERNAL, DTD_ONLY],
    ids=["billion-laughs", "external-entity", "external-dtd"],
)
def test_unsafe_xml_rejected(doc):
    with pytest.raises(FloorPlanError) as e:
        load_thesis_xml(doc)
    assert e.value.code == "unsafe-xml"


@pytest.mark.parametrize(
    ("doc", "code", "space", "field"),
    [
        (b"<corpus><building", "invalid-xml", None, "body"),
        (b"<map/>", "unexpected-root", None, "body"),
        (
            b'<space type="OFF" name="R"><contour><point x="zero" y="0"/></contour></space>',
            "invalid-number",
            "R",
            "contour.point[0].x",
        ),
        (
            b'<space type="OFF" name="R"><contour><point x="1"/></contour></space>',
            "missing-attribute",
            "R",
            "contour.point[0].y",
        ),
        (
            (
                b'<space type="OFF" name="R"><contour><point x="0" y="0"/><point x="1" y="0"/>'
                b"</contour></space>"
            ),
            "degenerate-polygon",
            "R",
            "contour",
        ),
        (
            (
                b'<space type="OFF" name="R"><contour><point x="nan" y="0"/><point x="1" y="0"/>'
                b'<point x="1" y="1"/></contour></space>'
            ),
            "invalid-coordinate",
            "R",
            "contour",
        ),
        (b'<space type="OFF" name="R"/>', "missing-geometry", "R", "centroid"),
        (b'<space type="OFF"/>', "missing-attribute", None, "space.name"),
    ],
)
def test_bad_documents_name_the_problem(doc, code, space, field):
    with pytest.raises(FloorPlanError) as e:
        load_thesis_xml(doc)
    assert (e.value.code, e.value.space, e.value.field) == (code, space, field)


def test_bad_portals_are_reported_and_dropped():
    doc = b"""<floor name="1">
      <space type="OFF" name="a"><contour><point x="0" y="0"/><point x="2" y="0"/>
        <point x="2" y="2"/><point x="0" y="2"/></contour>
        <portal type="teleport" class="horizontal" target="b"><edge index="1" param="0.5"/></portal>
        <portal type="explicit" class="vertical" target="b"><edge index="1" param="0.5"/></portal>
        <portal type="explicit" class="horizontal"/>
      </space>
      <space type="OFF" name="b"><contour><point x="2" y="0"/><point x="4" y="0"/>
        <point x="4" y="2"/><point x="2" y="2"/></contour>
        <portal type="door" target="a"><edge index="3" param="0.5"/></portal>
      </space></floor>"""
    res = load_thesis_xml(doc)
    codes = [(i.severity, i.code) for i in res.report]
    assert ("error", "unknown-portal-type") in codes
    assert ("warning", "portal-class-mismatch") in codes
    assert ("error", "missing-target") in codes
    assert len(res.building.portals()) == 2
    assert not res.issues("warning", "missing-partner")


def test_dump_matches_figure_7_1_layout(fig):
    xml = dump_thesis_xml(fig.building, units="ft").decode()
    assert xml.startswith("<?xml")
    assert '<portal type="stair" class="vertical" target="32-200S13" direction="DOWN"' in xml
    assert '<edge index="1" minparam="0.5" maxparam="1.0"' in xml
    back = load_thesis_xml(xml.encode(), units="ft").building
    assert back.name == fig.building.name
    for s in fig.building.spaces().values():
        t = back.spaces()[s.name]
        np.testing.assert_allclose(t.contour, s.contour, rtol=1e-12)
        assert t.triangles == s.triangles and t.category is s.category
    assert set(back.portals()) == set(fig.building.portals())


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(buildings())
def test_round_trip_metres_is_exact(b):
    res = load_thesis_xml(dump_thesis_xml(b), building_name=b.name)
    assert res.report == ()
    assert res.building == by_source(b)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(buildings())
def test_round_trip_feet_up_to_float_formatting(b):
    back = load_thesis_xml(
        dump_thesis_xml(b, units="ft"), units="ft", building_name=b.name
    ).building
    ref = by_source(b)
    assert [f.name for f in back.floors] == [f.name for f in ref.floors]
    for f, g in zip(ref.floors, back.floors, strict=True):
        assert math.isclose(f.elevation, g.elevation, rel_tol=1e-12, abs_tol=1e-9)
        assert [p for p in f.portals if p.is_vertical] == [p for p in g.portals if p.is_vertical]
        for p, q in zip(f.portals, g.portals, strict=True):
            assert (p.source, p.target, p.kind, p.edge_index) == (
                q.source,
                q.target,
                q.kind,
                q.edge_index,
            )
        for s, t in zip(f.spaces, g.spaces, strict=True):
            assert (s.name, s.type_code, s.category, s.triangles) == (
                t.name,
                t.type_code,
                t.category,
                t.triangles,
            )
            np.testing.assert_allclose(t.centroid, s.centroid, rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(t.contour, s.contour, rtol=1e-12, atol=1e-9)


def test_origin_min_gives_a_local_frame_and_restores():
    data = FIXTURE.read_bytes()
    res = load_thesis_xml(data, units="ft", origin="min")
    b = res.building
    lo = np.vstack([s.contour for s in b.spaces().values()]).min(axis=0)
    np.testing.assert_allclose(lo, [0.0, 0.0], atol=1e-9)
    assert float(b.metadata["origin_x"]) == pytest.approx(710440 * FT)
    np.testing.assert_allclose(b.spaces()["32-397"].centroid, [20 * FT, 10 * FT], atol=1e-6)
    assert res.report == ()  # portals are relative to contours: unchanged and consistent
    back = load_thesis_xml(dump_thesis_xml(b, units="ft", origin="restore"), units="ft")
    ref = load_thesis_xml(data, units="ft").building
    for s in ref.spaces().values():
        np.testing.assert_allclose(back.building.spaces()[s.name].contour, s.contour, rtol=1e-12)
    shifted = load_thesis_xml(data, units="ft", origin=(710440, 496420)).building
    np.testing.assert_allclose(shifted.spaces()["32-397"].contour[0], [10 * FT, 0], atol=1e-6)
    with pytest.raises(FloorPlanError):
        load_thesis_xml(data, origin="centre")


def test_extent_mismatch_warned():
    doc = (
        b'<space type="OFF" name="R"><contour><extent minx="0" miny="0" maxx="5" maxy="3"/>'
        b'<point x="0" y="0"/><point x="4" y="0"/><point x="4" y="3"/><point x="0" y="3"/>'
        b"</contour></space>"
    )
    w = load_thesis_xml(doc).issues("warning", "extent-mismatch")
    assert len(w) == 1 and w[0].space == "R" and "1 m" in w[0].message
    ok = load_thesis_xml(doc.replace(b'maxx="5"', b'maxx="4"'))
    assert [i.code for i in ok.report] == ["centroid-recomputed"]


def test_floors_in_a_wrapper_element_are_found():
    doc = (
        b'<building name="B"><floors><floor name="L2" level="2"><space type="OFF" name="r">'
        b'<contour><centroid x="1" y="2"/></contour></space></floor></floors></building>'
    )
    b = load_thesis_xml(doc).building
    assert [f.name for f in b.floors] == ["L2"] and b.spaces()["r"].centroid == (1.0, 2.0)


def test_unusable_floor_level_and_elevation_fall_back_with_warnings():
    doc = (
        b'<building name="B"><floor name="M" level="mezz" elevation="high">'
        b'<space type="OFF" name="r"><contour><centroid x="1" y="2"/></contour></space>'
        b'</floor><floor name="R" level="4" elevation="30"><space type="OFF" name="s">'
        b'<contour><centroid x="1" y="2"/></contour></space></floor></building>'
    )
    res = load_thesis_xml(doc, units="ft")
    assert [(f.name, f.level) for f in res.building.floors] == [("M", 0), ("R", 4)]
    assert res.building.floor("M").elevation == 0.0
    assert res.building.floor("R").elevation == pytest.approx(30 * FT)
    assert {i.code for i in res.report} == {"invalid-level", "invalid-elevation"}
