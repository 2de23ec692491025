"""The sample office building: deterministic, clean, connected, every category present."""

from __future__ import annotations

import json
from collections import deque

import numpy as np
import pytest
import shapely
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from oil.floorplan.geojson import load_geojson
from oil.floorplan.model import Building, Direction, PortalKind, SpaceCategory
from oil.floorplan.thesis_xml import load_thesis_xml
from oil.floorplan.validation import portal_points, validate_and_repair
from oil.sim.building import generate_office_building

CASES = [(0, 3, 6, 1), (1, 1, 2, 1), (7, 5, 4, 2), (42, 2, 10, 1), (9, 3, 1, 2)]


@pytest.fixture(scope="module", params=CASES, ids=lambda c: f"seed{c[0]}-f{c[1]}-r{c[2]}-s{c[3]}")
def office(request) -> Building:
    seed, floors, rooms, stairwells = request.param
    return generate_office_building(
        seed=seed, floors=floors, rooms_per_side=rooms, stairwells=stairwells
    )


def test_deterministic():
    a = generate_office_building(seed=11)
    b = generate_office_building(seed=11)
    assert a == b and a.metadata == b.metadata
    c = generate_office_building(seed=12)
    assert a != c


def test_floors_and_elevations(office):
    levels = [f.level for f in office.floors]
    assert levels == list(range(len(levels)))
    assert [f.elevation for f in office.floors] == [3.5 * k for k in levels]
    # one footprint for every floor
    outlines = [shapely.union_all(f.polygons()) for f in office.floors]
    for o in outlines[1:]:
        assert o.symmetric_difference(outlines[0]).area < 1e-6


def test_geometry_clean(office):
    for f in office.floors:
        polys = f.polygons()
        assert all(p.is_valid for p in polys)
        tree = shapely.STRtree(polys)
        i, j = tree.query(polys, predicate="intersects")
        pairs = i < j
        inter = shapely.area(shapely.intersection(polys[i[pairs]], polys[j[pairs]]))
        assert inter.max(initial=0.0) < 1e-9  # spaces only touch
        for s in f.spaces:
            x0, y0, x1, y1 = s.polygon.bounds
            w, h = sorted((x1 - x0, y1 - y0))
            if s.category is SpaceCategory.CORRIDOR:
                assert w == pytest.approx(2.0)
            elif s.category in (SpaceCategory.ROOM, SpaceCategory.OTHER):
                assert 3.0 <= w <= 6.0 and 5.0 <= h <= 7.0, (s.name, w, h)


def test_validation_has_nothing_to_report(office):
    res = validate_and_repair(office)
    assert res.report == ()
    assert res.building == office


def test_portal_positions_agree_on_both_contours(office):
    spaces = office.spaces()
    by_pair = {}
    for p in office.portals():
        by_pair.setdefault((p.source, p.target, p.kind), []).append(p)
    for (a, b, kind), ps in by_pair.items():
        back = by_pair[(b, a, kind)]  # every portal has a partner of the same kind
        if kind.portal_class.value == "vertical":
            for p in ps:
                assert {q.direction for q in back} == {
                    Direction.DOWN if p.direction is Direction.UP else Direction.UP
                }
            continue
        for p in ps:
            mine = portal_points(spaces[a], p)
            d = min(
                np.abs(mine - portal_points(spaces[b], q)).max()
                if len(mine) == 1
                else min(
                    np.abs(mine - portal_points(spaces[b], q)).max(),
                    np.abs(mine - portal_points(spaces[b], q)[::-1]).max(),
                )
                for q in back
            )
            assert d < 1e-9


def _reachable(b: Building, start: str) -> set[str]:
    adj: dict[str, set[str]] = {}
    for p in b.portals():
        adj.setdefault(p.source, set()).add(p.target)
    seen, todo = {start}, deque([start])
    while todo:
        for n in adj.get(todo.popleft(), ()):
            if n not in seen:
                seen.add(n)
                todo.append(n)
    return seen


def test_every_accessible_space_reachable_from_every_other(office):
    accessible = {n for n, s in office.spaces().items() if s.category.accessible}
    start = office.floors[-1].spaces[0].name  # a corridor on the top floor
    assert accessible <= _reachable(office, start)
    # portals are symmetric, so reachability from one space is reachability from all
    pairs = {(p.source, p.target) for p in office.portals()}
    assert all((t, s) in pairs for s, t in pairs)


def test_every_category_and_key_types_present(office):
    cats = {s.category for s in office.spaces().values()}
    assert cats == set(SpaceCategory)
    types = {s.type_code for s in office.spaces().values()}
    assert {
        "CORR",
        "STAIR",
        "ELEV",
        "M LAV",
        "F LAV",
        "ELEC",
        "JAN CL",
        "SHAFT",
        "LOBBY",
        "STOR",
    } <= types
    # inaccessible spaces with and without doors
    doors = {p.source for p in office.portals()}
    inacc = [s.name for s in office.spaces().values() if s.category is SpaceCategory.INACCESSIBLE]
    assert any(n in doors for n in inacc) and any(n not in doors for n in inacc)


def test_vertical_links(office):
    n = len(office.floors)
    stairs = [p for p in office.portals() if p.kind is PortalKind.STAIR]
    lifts = [p for p in office.portals() if p.kind is PortalKind.ELEVATOR]
    wells = int(office.metadata["stairwells"])
    assert len({p.source for p in stairs}) == (wells * n if n > 1 else 0)
    assert len(stairs) == 2 * (n - 1) * wells  # consecutive floors, both ways
    assert len(lifts) == n * (n - 1)  # every floor to every other floor
    level = {s.name: f.level for f in office.floors for s in f.spaces}
    for p in stairs:
        assert abs(level[p.target] - level[p.source]) == 1
    for p in stairs + lifts:
        up = level[p.target] > level[p.source]
        assert p.direction is (Direction.UP if up else Direction.DOWN)
        # aligned across floors: the same footprint
        a, b = office.spaces()[p.source].polygon, office.spaces()[p.target].polygon
        assert a.equals(b)


def test_open_area_subspaces_and_corridor_segments(office):
    for f in office.floors:
        imp = [p for p in f.portals if p.kind is PortalKind.IMPLICIT]
        opens = {s.name for s in f.spaces if s.name.endswith(("A.a", "A.b", "A.c", "A.d"))}
        assert len(opens) == 4
        linked = {p.source for p in imp}
        assert opens <= linked
        corr = [s for s in f.spaces if s.category is SpaceCategory.CORRIDOR]
        assert all(s.name in linked for s in corr)


def test_exports_round_trip(office):
    from oil.floorplan.geojson import dumps_geojson
    from oil.floorplan.thesis_xml import dump_thesis_xml

    g = load_geojson(dumps_geojson(office))
    assert g.report == () and g.building == office
    x = load_thesis_xml(dump_thesis_xml(office), building_name=office.name)
    assert x.report == () and x.building == office


def test_cli_writes_files_and_summary(tmp_path):
    from cli.sim import building

    out = tmp_path / "plan"
    res = CliRunner().invoke(
        building,
        ["--seed", "3", "--floors", "2", "--out", str(out), "--json", str(tmp_path / "s.json")],
    )
    assert res.exit_code == 0, res.output
    assert "2 floors" in res.output
    ref = generate_office_building(seed=3, floors=2)
    assert load_geojson((out / "building.geojson").read_bytes()).building == ref
    assert (
        load_thesis_xml((out / "building.xml").read_bytes(), building_name=ref.name).building == ref
    )
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["spaces"] == len(ref.spaces()) and summary["seed"] == 3
    res = CliRunner().invoke(
        building,
        [
            "--out",
            str(tmp_path / "x"),
            "--format",
            "xml",
            "--units",
            "ft",
            "--floors",
            "1",
            "--png",
            str(tmp_path / "x.png"),
        ],
    )
    assert res.exit_code == 0 and (tmp_path / "x" / "building.xml").exists()
    assert (tmp_path / "x.png").read_bytes()[:4] == b"\x89PNG"
    assert not (tmp_path / "x" / "building.geojson").exists()
    res = CliRunner().invoke(building, ["--out", str(tmp_path), "--floors", "0"])
    assert res.exit_code == 2 and "Traceback" not in res.output


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.integers(1, 12), st.sampled_from([1, 2]))
def test_any_seed_gives_a_clean_connected_building(seed, floors, rooms, stairwells):
    b = generate_office_building(
        seed=seed, floors=floors, rooms_per_side=rooms, stairwells=stairwells
    )
    assert validate_and_repair(b).report == ()
    accessible = {n for n, s in b.spaces().items() if s.category.accessible}
    assert accessible <= _reachable(b, b.floors[0].spaces[0].name)
    for f in b.floors:
        polys = f.polygons()
        i, _j = shapely.STRtree(polys).query(polys, predicate="overlaps")
        assert len(i) == 0
        widths = [
            s.polygon.bounds[2] - s.polygon.bounds[0]
            for s in f.spaces
            if s.name.split("-")[1].isdigit()
        ]  # the rooms along the corridor
        assert len(widths) == 2 * rooms
        assert min(widths) >= 3.0 and max(widths) <= 6.0


def test_cli_unwritable_output_is_a_clear_error(tmp_path):
    from cli.sim import building

    blocker = tmp_path / "file"
    blocker.write_text("x")
    res = CliRunner().invoke(building, ["--out", str(blocker)])
    assert res.exit_code == 2 and "is a file" in res.output  # click rejects it up front
    res = CliRunner().invoke(
        building,
        [
            "--out",
            str(tmp_path / "ok"),
            "--format",
            "geojson",
            "--json",
            str(blocker / "s.json"),  # under a file: no directory can be made there
        ],
    )
    assert res.exit_code == 1 and "cannot write" in res.output
    assert not isinstance(res.exception, OSError)
