"""DXF import: files built with ezdxf itself."""

from __future__ import annotations

import ezdxf
import numpy as np
import pytest

from oil.floorplan.dxf import DxfLayerMap, DxfOptions, load_dxf, load_dxf_floors
from oil.floorplan.errors import FloorPlanError
from oil.floorplan.model import PortalKind, SpaceCategory


def _rect(msp, x0, y0, x1, y1, layer="ROOMS"):
    msp.add_lwpolyline(
        [(x0, y0), (x1, y0), (x1, y1), (x0, y1)], close=True, dxfattribs={"layer": layer}
    )


def office_doc(prefix: str = "", insunits: int = 6, scale: float = 1.0, stair: bool = True):
    """Corridor 0-20 x 5-7, two offices south, a lounge split in two open subspaces, a
    stair; doors as a LINE, an ARC swing and a DOOR block INSERT."""
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = insunits
    msp = doc.modelspace()
    s = scale

    def L(n):
        return f"{prefix}{n}"

    _rect(msp, 0, 5 * s, 20 * s, 7 * s, L("ROOMS"))
    _rect(msp, 0, 0, 8 * s, 5 * s, L("ROOMS"))
    _rect(msp, 8 * s, 0, 16 * s, 5 * s, L("ROOMS"))
    _rect(msp, 0, 7 * s, 6 * s, 12 * s, L("ROOMS"))  # lounge a
    _rect(msp, 6 * s, 7 * s, 12 * s, 12 * s, L("ROOMS"))  # lounge b
    if stair:
        _rect(msp, 16 * s, 0, 20 * s, 5 * s, L("ROOMS"))
    msp.add_text("C1 CORR", dxfattribs={"layer": L("ROOM-TEXT"), "insert": (10 * s, 6 * s)})
    msp.add_text("R1", dxfattribs={"layer": L("ROOM-TEXT"), "insert": (4 * s, 2 * s)})
    msp.add_text("OFF", dxfattribs={"layer": L("ROOM-TEXT"), "insert": (4 * s, 3 * s)})
    msp.add_mtext("R2 CONF", dxfattribs={"layer": L("ROOM-TEXT"), "insert": (12 * s, 2 * s)})
    msp.add_text("LA LOUNGE", dxfattribs={"layer": L("ROOMS"), "insert": (3 * s, 9 * s)})
    msp.add_text("LB LOUNGE", dxfattribs={"layer": L("ROOMS"), "insert": (9 * s, 9 * s)})
    if stair:
        blk = doc.blocks.get("ROOMTAG") if "ROOMTAG" in doc.blocks else doc.blocks.new("ROOMTAG")
        if not len(blk):
            blk.add_attdef("NAME", (0, 0))
            blk.add_attdef("TYPE", (0, 1))
        ins = msp.add_blockref("ROOMTAG", (18 * s, 2 * s), dxfattribs={"layer": L("LABELS")})
        ins.add_attrib("NAME", f"{prefix or 'X'}ST", (18 * s, 2 * s))
        ins.add_attrib("TYPE", "STAIR", (18 * s, 3 * s))
    # doors: a line across the R1 wall at x=3..5, an arc swing for R2 hinged at (11,5)
    msp.add_line((3 * s, 5 * s), (5 * s, 5 * s), dxfattribs={"layer": L("DOORS")})
    msp.add_arc((11 * s, 5 * s), 1.0 * s, 0, 90, dxfattribs={"layer": L("DOORS")})
    if stair:
        if "DOOR90" not in doc.blocks:
            b = doc.blocks.new("DOOR90")
            b.add_line((-0.5, 0), (0.5, 0))
        msp.add_blockref("DOOR90", (18 * s, 5 * s), dxfattribs={"layer": L("FURNITURE")})
    msp.add_circle((1, 1), 0.2, dxfattribs={"layer": L("FURNITURE")})
    msp.add_line((0, 0), (1, 1), dxfattribs={"layer": "0"})
    return doc


def test_rooms_names_types_and_doors(tmp_path):
    p = tmp_path / "f1.dxf"
    office_doc().saveas(p)
    res = load_dxf(p)
    f = res.building.floors[0]
    names = set(f.space_names)
    assert {"C1", "R1", "R2", "LA", "LB", "XST"} <= names
    assert f.space("R1").type_code == "OFF" and f.space("R1").category is SpaceCategory.ROOM
    assert f.space("R2").type_code == "CONF"
    assert f.space("XST").category is SpaceCategory.VERTICAL
    assert f.space("C1").category is SpaceCategory.CORRIDOR
    doors = {(p.source, p.target) for p in f.portals if p.kind is PortalKind.EXPLICIT}
    assert {("R1", "C1"), ("C1", "R1"), ("R2", "C1"), ("XST", "C1")} <= doors
    # the LINE door centre at (4, 5); the ARC door half-way between hinge (11,5) and (12,5)
    r1 = next(q for q in f.portals if q.source == "R1" and q.kind is PortalKind.EXPLICIT)
    assert np.allclose(f.space("R1").point_on_edge(r1.edge_index, r1.param), (4, 5))
    r2 = next(q for q in f.portals if q.source == "R2" and q.kind is PortalKind.EXPLICIT)
    assert np.allclose(f.space("R2").point_on_edge(r2.edge_index, r2.param), (11.5, 5))
    # open spaces: implicit portals between the lounges and between lounge and corridor
    imp = {(p.source, p.target) for p in f.portals if p.kind is PortalKind.IMPLICIT}
    assert ("LA", "LB") in imp and ("LB", "LA") in imp and ("LA", "C1") in imp
    assert ("R1", "R2") not in imp  # rooms need doors
    codes = [(i.code, i.message) for i in res.report]
    unknown = [m for c, m in codes if c == "unknown_layer"]
    assert len(unknown) == 1 and "FURNITURE" in unknown[0]  # reported, not guessed at
    assert not any(c == "unknown_layer" and "'0'" in m for c, m in codes)


def test_units_from_insunits_and_parameter(tmp_path):
    p = tmp_path / "mm.dxf"
    office_doc(insunits=4, scale=1000.0).saveas(p)
    f = load_dxf(p).building.floors[0]
    assert np.allclose(f.space("R1").polygon.bounds, (0, 0, 8, 5))
    q = tmp_path / "none.dxf"
    office_doc(insunits=0, scale=1.0).saveas(q)
    res = load_dxf(q)
    assert any(i.code == "units_assumed" for i in res.report)
    f2 = load_dxf(q, units="ft").building.floors[0]
    assert np.isclose(f2.space("R1").polygon.bounds[2], 8 * 0.3048)


def test_layer_map_configurable(tmp_path):
    p = tmp_path / "x.dxf"
    office_doc().saveas(p)
    lm = DxfLayerMap(rooms=("NOPE",))
    with pytest.raises(FloorPlanError):
        load_dxf(p, layers=lm)
    res = load_dxf(p, layers=DxfLayerMap(ignore=("0", "FURN*")))
    assert not any(i.code == "unknown_layer" for i in res.report)
    res = load_dxf(p, options=DxfOptions(implicit_open=False))
    assert not any(q.kind is PortalKind.IMPLICIT for q in res.building.portals())


def test_floors_as_layer_prefixes_with_vertical_portals(tmp_path):
    doc = office_doc(prefix="L1$")
    msp = doc.modelspace()
    # a second floor drawn in the same file under L2$
    _rect(msp, 0, 5, 20, 7, "L2$ROOMS")
    _rect(msp, 16, 0, 20, 5, "L2$ROOMS")
    msp.add_text("C2 CORR", dxfattribs={"layer": "L2$ROOM-TEXT", "insert": (10, 6)})
    msp.add_text("ST2 STAIR", dxfattribs={"layer": "L2$ROOM-TEXT", "insert": (18, 2)})
    msp.add_line((17.5, 5), (18.5, 5), dxfattribs={"layer": "L2$DOORS"})
    p = tmp_path / "two.dxf"
    doc.saveas(p)
    res = load_dxf(p, layers=DxfLayerMap(floor_separator="$", ignore=("0", "*FURNITURE")))
    b = res.building
    assert [f.name for f in b.floors] == ["L1", "L2"]
    vp = [q for q in b.portals() if q.is_vertical]
    assert {(q.source, q.target, q.direction.value) for q in vp} == {
        ("L1$ST", "ST2", "up"),
        ("ST2", "L1$ST", "down"),
    }
    from oil.routes.build import build_route_network

    net = build_route_network(b)
    assert (net.edge_kind == "stair").sum() == 1
    acc = [s.name for f in b.floors for s in f.spaces if s.category.accessible]
    assert net.unreachable_spaces(acc) == []


def test_one_file_per_floor(tmp_path):
    files = []
    for k in (1, 2):
        p = tmp_path / f"f{k}.dxf"
        d = office_doc()
        d.modelspace().add_text(
            f"E{k} ELEV", dxfattribs={"layer": "ROOM-TEXT", "insert": (100, 100)}
        )
        _rect(d.modelspace(), 98, 98, 102, 102)
        for e in d.modelspace().query("TEXT MTEXT INSERT"):
            if e.dxftype() == "INSERT" and e.dxf.name == "ROOMTAG":
                for a in e.attribs:
                    if a.dxf.tag == "NAME":
                        a.dxf.text = f"ST{k}"
        d.saveas(p)
        files.append((p, f"F{k}", k - 1))
    res = load_dxf_floors(files)
    b = res.building
    assert len(b.floors) == 2
    names = [s.name for f in b.floors for s in f.spaces]
    assert len(set(names)) == len(names)  # repeated names renamed building-wide
    kinds = sorted({q.kind.value for q in b.portals() if q.is_vertical})
    assert kinds == ["elevator", "stair"]


def test_bad_dxf(tmp_path):
    with pytest.raises(FloorPlanError):
        load_dxf(b"this is not a dxf")
