"""validate_and_repair: every repair and rejection is reported."""

from __future__ import annotations

import math
import warnings
from dataclasses import replace as _replace

import numpy as np
import pytest
import shapely
from floorplan_strategies import buildings
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from oil.floorplan.errors import FloorPlanError
from oil.floorplan.model import (
    Building,
    Direction,
    Floor,
    Portal,
    PortalKind,
    Space,
    SpaceCategory,
)
from oil.floorplan.validation import (
    ImportResult,
    ValidationIssue,
    locate_on_contour,
    validate_and_repair,
)

E, IMP = PortalKind.EXPLICIT, PortalKind.IMPLICIT


def room(
    name: str, x0: float, x1: float, h: float = 4.0, *, coords=None, tris=(), centroid=None
) -> Space:
    pts = coords if coords is not None else [(x0, 0.0), (x1, 0.0), (x1, h), (x0, h)]
    poly = Polygon(pts)
    c = centroid if centroid is not None else (poly.centroid.x, poly.centroid.y)
    return Space(name, "OFF", SpaceCategory.ROOM, c, poly, tuple(tris))


def door_pair(a="a", b="b", y=2.0, h=4.0):
    # a = [0, 3] x [0, h]: east wall is edge 1 (upwards); b = [3, 6]: west wall edge 3 (down)
    return (
        Portal(a, b, E, edge_index=1, param=y / h),
        Portal(b, a, E, edge_index=3, param=(h - y) / h),
    )


def plan(spaces, portals, floors=None) -> Building:
    if floors is not None:
        return Building("t", tuple(floors))
    return Building("t", (Floor("0", 0, 0.0, tuple(spaces), tuple(portals)),))


def codes(res: ImportResult) -> list[tuple[str, str]]:
    return [(i.severity, i.code) for i in res.report]


def test_clean_plan_is_unchanged_and_silent():
    b = plan([room("a", 0, 3), room("b", 3, 6)], door_pair())
    res = validate_and_repair(b)
    assert res.report == () and res.building == b
    assert res.counts() == {"repaired": 0, "warning": 0, "error": 0}


def test_duplicate_points_removed_and_indices_remapped():
    # a = square with a repeated point 1 and a closing duplicate of point 0 at the end
    pts = [(0, 0), (3, 0), (3, 0), (3, 4), (0, 4), (0, 0)]
    a = Space(
        "a",
        "OFF",
        SpaceCategory.ROOM,
        (1.5, 2.0),
        Polygon(pts + [(0, 0)]),
        ((0, 2, 3), (0, 3, 4), (0, 1, 2)),
    )
    # the door was on the east wall = old edge 2 (from (3,0) to (3,4))
    ps = (
        Portal("a", "b", E, edge_index=2, param=0.5),
        Portal("b", "a", E, edge_index=3, param=0.5),
    )
    res = validate_and_repair(plan([a, room("b", 3, 6)], ps))
    s = res.building.spaces()["a"]
    np.testing.assert_array_equal(s.contour, [[0, 0], [3, 0], [3, 4], [0, 4]])
    assert ("repaired", "duplicate-points") in codes(res)
    assert res.issues(code="duplicate-points")[0].space == "a"
    p = next(p for p in res.building.portals() if p.source == "a")
    assert p.edge_index == 1 and p.param == 0.5
    np.testing.assert_allclose(s.point_on_edge(p.edge_index, p.param), [3, 2])
    # triangles remapped: (0,2,3)->(0,1,2), (0,3,4)->(0,2,3); (0,1,2)->(0,1,1) degenerate
    assert s.triangles == ((0, 1, 2), (0, 2, 3))
    assert ("repaired", "degenerate-triangles") in codes(res)
    assert not res.issues("warning")


def test_portal_on_zero_length_edge_dropped():
    pts = [(0, 0), (3, 0), (3, 0), (3, 4), (0, 4)]
    a = room("a", 0, 3, coords=pts)
    res = validate_and_repair(
        plan([a, room("b", 3, 6)], (Portal("a", "b", E, edge_index=1, param=0.5),))
    )
    assert ("error", "portal-on-degenerate-edge") in codes(res)
    assert res.building.portals() == ()


def test_duplicate_portals_and_triangles_removed():
    ab, ba = door_pair()
    a = room("a", 0, 3, tris=((0, 1, 2), (2, 0, 1), (0, 2, 3)))
    res = validate_and_repair(plan([a, room("b", 3, 6)], (ab, ab, ba)))
    assert codes(res).count(("repaired", "duplicate-portal")) == 1
    assert ("repaired", "duplicate-triangles") in codes(res)
    assert res.building.spaces()["a"].triangles == ((0, 1, 2), (0, 2, 3))
    assert len(res.building.portals()) == 2


def test_triangles_with_invalid_indices_dropped():
    a = room("a", 0, 3, tris=((0, 1, 2), (0, 2, 9), (-1, 0, 1)))
    res = validate_and_repair(plan([a], ()))
    assert ("error", "triangle-index-out-of-range") in codes(res)
    assert res.building.spaces()["a"].triangles == ((0, 1, 2),)


def test_params_clamped_and_swapped():
    ps = (
        Portal("a", "b", E, edge_index=1, param=1.25),
        Portal("b", "a", E, edge_index=3, param=-0.5),
        Portal("a", "b", IMP, edge_index=1, min_param=0.75, max_param=0.25),
        Portal("b", "a", IMP, edge_index=3, min_param=0.25, max_param=0.75),
    )
    res = validate_and_repair(plan([room("a", 0, 3), room("b", 3, 6)], ps))
    out = {(p.source, p.kind): p for p in res.building.portals()}
    assert out[("a", E)].param == 1.0 and out[("b", E)].param == 0.0
    assert (out[("a", IMP)].min_param, out[("a", IMP)].max_param) == (0.25, 0.75)
    assert codes(res).count(("repaired", "param-clamped")) == 2
    assert ("repaired", "params-swapped") in codes(res)
    # after clamping, the doors are at (3, 4) and (3, 4): partners agree
    assert not res.issues("warning")


def test_edge_index_out_of_range_drops_the_portal():
    ab, ba = door_pair()
    bad = Portal("a", "b", E, edge_index=7, param=0.5)
    res = validate_and_repair(plan([room("a", 0, 3), room("b", 3, 6)], (ab, ba, bad)))
    err = res.issues("error", "edge-index-out-of-range")
    assert len(err) == 1 and err[0].space == "a" and err[0].field == "portal.edge.index"
    assert set(res.building.portals()) == {ab, ba}


def test_unknown_target_and_self_portals_dropped():
    ps = (
        Portal("a", "zzz", E, edge_index=1, param=0.5),
        Portal("a", "a", E, edge_index=1, param=0.5),
        Portal("ghost", "a", E, edge_index=1, param=0.5),
    )
    res = validate_and_repair(plan([room("a", 0, 3)], ps))
    assert {c for s, c in codes(res) if s == "error"} == {
        "unknown-target",
        "self-portal",
        "unknown-source",
    }
    assert res.building.portals() == ()


def test_missing_partner_warned_or_synthesised():
    ab, _ = door_pair()
    spaces = [room("a", 0, 3), room("b", 3, 6)]
    res = validate_and_repair(plan(spaces, (ab,)))
    w = res.issues("warning", "missing-partner")
    assert len(w) == 1 and w[0].space == "a"
    assert res.building.portals() == (ab,)
    res = validate_and_repair(plan(spaces, (ab,)), synthesize_partners=True)
    assert ("repaired", "partner-synthesised") in codes(res)
    back = next(p for p in res.building.portals() if p.source == "b")
    assert back.kind is E and back.edge_index == 3 and back.param == pytest.approx(0.5)
    # an implicit segment is synthesised as a segment
    imp = Portal("a", "b", IMP, edge_index=1, min_param=0.25, max_param=0.5)
    res = validate_and_repair(plan(spaces, (imp,)), synthesize_partners=True)
    back = next(p for p in res.building.portals() if p.source == "b")
    assert (back.edge_index, back.min_param, back.max_param) == (3, 0.5, 0.75)
    # a portal far from the target cannot be synthesised: still a warning
    far = [room("a", 0, 3), room("b", 10, 13)]
    res = validate_and_repair(plan(far, (ab,)), synthesize_partners=True)
    assert res.issues("warning", "missing-partner")


def test_partner_kind_and_position_mismatch():
    ab, _ = door_pair()
    spaces = [room("a", 0, 3), room("b", 3, 6)]
    res = validate_and_repair(
        plan(spaces, (ab, Portal("b", "a", IMP, edge_index=3, min_param=0, max_param=1)))
    )
    assert res.issues("warning", "partner-kind-mismatch")
    far = Portal("b", "a", E, edge_index=3, param=0.9)  # 1.6 m from a's door
    res = validate_and_repair(plan(spaces, (ab, far)))
    w = res.issues("warning", "partner-position-mismatch")
    assert len(w) == 2 and "1.600" in w[0].message
    res = validate_and_repair(plan(spaces, (ab, far)), partner_tolerance=2.0)
    assert not res.issues("warning")


def _two_floors(p_up: Portal, p_down: Portal | None) -> Building:
    s0 = room("s0", 0, 3)
    s1 = room("s1", 0, 3)
    return plan(
        None,
        None,
        floors=[
            Floor("1", 0, 0.0, (s0,), (p_up,)),
            Floor("2", 1, 3.5, (s1,), () if p_down is None else (p_down,)),
        ],
    )


def test_vertical_partners_and_directions():
    st = PortalKind.STAIR
    ok = _two_floors(Portal("s0", "s1", st, Direction.UP), Portal("s1", "s0", st, Direction.DOWN))
    assert validate_and_repair(ok).report == ()
    res = validate_and_repair(
        _two_floors(Portal("s0", "s1", st, Direction.UP), Portal("s1", "s0", st, Direction.UP))
    )
    assert res.issues("warning", "direction-mismatch")
    assert res.issues("warning", "partner-direction-mismatch")
    res = validate_and_repair(
        _two_floors(
            Portal("s0", "s1", st, Direction.UP),
            Portal("s1", "s0", PortalKind.ELEVATOR, Direction.DOWN),
        )
    )
    assert res.issues("warning", "partner-kind-mismatch")
    res = validate_and_repair(_two_floors(Portal("s0", "s1", st), None), synthesize_partners=True)
    assert ("repaired", "direction-inferred") in codes(res)
    down = res.building.floor("2").portals
    assert down == (Portal("s1", "s0", st, Direction.DOWN),)


def test_portal_listed_on_wrong_floor_is_moved():
    st = PortalKind.STAIR
    b = plan(
        None,
        None,
        floors=[
            Floor(
                "1",
                0,
                0.0,
                (room("s0", 0, 3),),
                (Portal("s0", "s1", st, Direction.UP), Portal("s1", "s0", st, Direction.DOWN)),
            ),
            Floor("2", 1, 3.5, (room("s1", 0, 3),)),
        ],
    )
    res = validate_and_repair(b)
    assert res.issues("repaired", "portal-floor")[0].space == "s1"
    assert res.building.floor("2").portals == (Portal("s1", "s0", st, Direction.DOWN),)


def test_self_intersecting_polygon_repaired_when_one_similar_polygon():
    # a 10 x 4 room whose contour makes a tiny loop (a self-intersection) at the east wall
    pts = [(0, 0), (10, 0), (10, 2), (10.05, 2.05), (10.05, 1.95), (10, 2.1), (10, 4), (0, 4)]
    a = room("a", 0, 10, coords=pts)
    assert not a.polygon.is_valid
    b = room("b", 10.05, 14)
    # a door on a's west wall stays on the west wall after the repair
    ps = (Portal("a", "b", E, edge_index=7, param=0.5),)
    res = validate_and_repair(plan([a, b], ps))
    fixed = res.building.spaces()["a"]
    assert fixed.polygon.is_valid
    assert fixed.polygon.area == pytest.approx(40.0, rel=0.01)
    assert res.issues("repaired", "polygon-made-valid")[0].space == "a"
    p = res.building.portals()[0]
    np.testing.assert_allclose(fixed.point_on_edge(p.edge_index, p.param), [0, 2], atol=1e-9)


def test_bow_tie_rejected_naming_the_space():
    bow = room("bow", 0, 1, coords=[(0, 0), (2, 2), (2, 0), (0, 2)])
    with pytest.raises(FloorPlanError) as e:
        validate_and_repair(plan([bow], ()))
    assert (e.value.code, e.value.space, e.value.field) == ("invalid-polygon", "bow", "contour")


def test_duplicate_space_names_rejected():
    with pytest.raises(FloorPlanError) as e:
        validate_and_repair(
            plan(
                None,
                None,
                floors=[
                    Floor("1", 0, 0.0, (room("a", 0, 3),)),
                    Floor("2", 1, 3.5, (room("a", 0, 3),)),
                ],
            )
        )
    assert (e.value.code, e.value.space) == ("duplicate-space", "a")


def test_degenerate_polygon_after_dedupe_rejected():
    flat = room("f", 0, 1, coords=[(0, 0), (1, 0), (1, 0), (0, 0), (0, 0)])
    with pytest.raises(FloorPlanError) as e:
        validate_and_repair(plan([flat], ()))
    assert (e.value.code, e.value.space) == ("degenerate-polygon", "f")


def test_missing_centroid_recomputed():
    a = room("a", 0, 3, centroid=(math.nan, math.nan))
    res = validate_and_repair(plan([a], ()))
    assert res.building.spaces()["a"].centroid == (1.5, 2.0)
    assert codes(res) == [("repaired", "centroid-recomputed")]


def test_locate_on_contour():
    c = np.array([[0, 0], [4, 0], [4, 2], [0, 2]], float)
    assert locate_on_contour(c, np.array([1.0, -1.0])) == (0, 0.25, 1.0)
    e, t, d = locate_on_contour(c, np.array([4.0, 1.5]))
    assert (e, t, d) == (1, 0.75, 0.0)


def test_issue_as_dict():
    i = ValidationIssue("warning", "missing-partner", "m", "a", "portal.target")
    assert i.as_dict() == {
        "severity": "warning",
        "code": "missing-partner",
        "message": "m",
        "space": "a",
        "field": "portal.target",
    }


# --- property: repair(inject_faults(clean)) == clean, and every fault is reported -------------


def _dirty_space(s: Space, i: int, closing: bool, use_dup: bool):
    """Insert a copy of contour point i after it (and optionally a closing duplicate);
    return the dirty space and the clean→dirty edge and vertex maps."""
    pts = [tuple(p) for p in s.contour.tolist()]
    n = len(pts)
    dirty = pts[: i + 1] + [pts[i]] + pts[i + 1 :] + ([pts[0]] if closing else [])
    edge = [j if j < i else j + 1 for j in range(n)]
    vert = [j if j < i else (j + 1 if j > i else (i + 1 if use_dup else i)) for j in range(n)]
    holes = [list(h.coords) for h in s.polygon.interiors]
    tris = tuple(tuple(vert[v] for v in t) for t in s.triangles)
    return _replace(s, polygon=Polygon(dirty, holes), triangles=tris), edge


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(buildings(holes=True), st.data())
def test_injected_faults_are_repaired_exactly_and_reported(clean, data):
    floors = []
    expected: set[str] = set()
    for f in clean.floors:
        spaces, edge_maps = [], {}
        for s in f.spaces:
            if s.polygon is not None and data.draw(st.booleans()):
                i = data.draw(st.integers(0, len(s.contour) - 1))
                closing = data.draw(st.booleans())
                dirty, emap = _dirty_space(s, i, closing, data.draw(st.booleans()))
                spaces.append(dirty)
                edge_maps[s.name] = emap
                expected.add("duplicate-points")
                if dirty.triangles and data.draw(st.booleans()):
                    t = dirty.triangles[0]
                    spaces[-1] = _replace(dirty, triangles=dirty.triangles + ((t[1], t[2], t[0]),))
                    expected.add("duplicate-triangles")
            else:
                spaces.append(s)
        portals = []
        for p in f.portals:
            if p.edge_index is not None and p.source in edge_maps:
                p = _replace(p, edge_index=edge_maps[p.source][p.edge_index])
            if p.min_param is not None and p.min_param < p.max_param and data.draw(st.booleans()):
                p = _replace(p, min_param=p.max_param, max_param=p.min_param)
                expected.add("params-swapped")
            portals.append(p)
        if portals and data.draw(st.booleans()):
            portals.append(portals[data.draw(st.integers(0, len(portals) - 1))])
            expected.add("duplicate-portal")
        floors.append(_replace(f, spaces=tuple(spaces), portals=tuple(portals)))
    dirty_b = _replace(clean, floors=tuple(floors))
    res = validate_and_repair(dirty_b)
    # the dirty portals were appended after the originals and swapped ones compare equal
    # after the swap, so the repaired building is exactly the clean one
    assert res.building == clean
    assert {i.code for i in res.report} == expected
    assert {i.severity for i in res.report} <= {"repaired"}
    # and repairing again is a no-op
    assert validate_and_repair(res.building).report == ()


def test_overlapping_spaces_warned():
    a, b = room("a", 0, 3), room("b", 2, 6)  # 1 x 4 m overlap: 1/3 of a
    res = validate_and_repair(plan([a, b, room("c", 6, 9)], ()))
    w = res.issues("warning", "spaces-overlap")
    assert len(w) == 1 and w[0].space == "a" and "'b'" in w[0].message and "33.3 %" in w[0].message
    assert not validate_and_repair(plan([a, b], ()), overlap_tolerance=0.5).report


def test_portal_off_its_targets_boundary_warned():
    _, ba = door_pair()
    wrong_wall = Portal("a", "b", E, edge_index=3, param=0.5)  # a's west wall, 3 m from b
    res = validate_and_repair(plan([room("a", 0, 3), room("b", 3, 6)], (wrong_wall, ba)))
    w = res.issues("warning", "portal-off-target")
    assert len(w) == 1 and w[0].space == "a" and "3.000 m" in w[0].message


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(1, 3), min_size=3, max_size=12), st.integers(0, 3))
def test_dedupe_ring_maps_every_edge_and_point(repeats, closing):
    from oil.floorplan.validation import _dedupe_ring

    ring = np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 6, len(repeats))])
    pts = np.repeat(ring, repeats, axis=0)
    pts = np.vstack([pts] + [ring[:1]] * closing)  # trailing copies of the first point
    out, new_idx, edge_map = _dedupe_ring(pts, 1e-9)
    np.testing.assert_array_equal(out, ring)
    np.testing.assert_array_equal(out[new_idx], pts)  # every point maps onto its copy
    nxt = np.roll(pts, -1, axis=0)
    for j, e in enumerate(edge_map.tolist()):
        if e < 0:
            assert np.array_equal(pts[j], nxt[j])  # only zero-length edges are dropped
        else:
            np.testing.assert_array_equal(out[e], pts[j])
            np.testing.assert_array_equal(out[(e + 1) % len(out)], nxt[j])


# -- the vectorised repair (repair_spaces / clean_spaces) against the per-space oracle ----

# Polygons with what floor-plan sources get wrong, as rings of small integer points (so
# that coincidences happen): bow ties, duplicate and closing points, zero-area spikes,
# holes touching or crossing the shell, non-finite points, random (often self-crossing)
# rings; and clean rectangles, so that clean and dirty spaces interleave.
_BOW_TIE = [(0, 0), (2, 2), (2, 0), (0, 2)]
_SPIKE = [(0, 0), (4, 0), (4, 2), (6, 2), (4, 2), (4, 4), (0, 4)]
_SQUARE = [(0, 0), (4, 0), (4, 4), (0, 4)]
_HOLES = {
    "inside": [(1, 1), (2, 1), (2, 2), (1, 2)],
    "touching": [(0, 1), (2, 1), (2, 2)],  # a hole vertex on the shell (valid)
    "on-edge": [(0, 1), (2, 1), (2, 2), (0, 2)],  # a hole edge along the shell (invalid)
    "crossing": [(3, 1), (5, 1), (5, 2), (3, 2)],  # out through the shell (invalid)
}
_grid = st.integers(0, 5).map(float)


@st.composite
def _ring(draw: st.DrawFn) -> tuple[list[tuple[float, float]], list[list[tuple[float, float]]]]:
    kind = draw(st.sampled_from(["square", "bow-tie", "spike", "random", "hole", "tiny"]))
    holes: list[list[tuple[float, float]]] = []
    if kind == "bow-tie":
        ring = list(_BOW_TIE)
    elif kind == "spike":
        ring = list(_SPIKE)
    elif kind == "random":
        ring = draw(st.lists(st.tuples(_grid, _grid), min_size=3, max_size=8))
    elif kind == "tiny":  # collapses to fewer than 3 distinct points, or a line
        ring = [(0.0, 0.0), (1.0, 1.0), (2.0, 2.0), (1.0, 1.0)]
    else:
        ring = list(_SQUARE)
        if kind == "hole":
            holes = [_HOLES[draw(st.sampled_from(sorted(_HOLES)))]]
    ring = [(float(x), float(y)) for x, y in ring]
    for _ in range(draw(st.integers(0, 2))):  # duplicate points, the closing one included
        k = draw(st.integers(0, len(ring) - 1))
        ring.insert(k, ring[k])
    if draw(st.booleans()):
        ring.append(ring[0])
    if draw(st.integers(0, 20)) == 0:
        ring[draw(st.integers(0, len(ring) - 1))] = (math.nan, 0.0)
    return ring, holes


@st.composite
def _faulty_space(draw: st.DrawFn, name: str, dx: float) -> Space:
    centroid = (math.nan, math.nan) if draw(st.integers(0, 5)) == 0 else (dx + 2.0, 2.0)
    n_tris = draw(st.sampled_from([0, 0, 0, 1, 3]))
    tris = tuple(draw(st.tuples(*[st.integers(-1, 8)] * 3)) for _ in range(n_tris))
    if draw(st.integers(0, 12)) == 0:  # point-only space
        return Space(name, "OFF", SpaceCategory.ROOM, centroid, None, tris)
    ring, holes = draw(_ring())
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # NaN points: intended
            poly = Polygon(
                [(x + dx, y) for x, y in ring], [[(x + dx, y) for x, y in h] for h in holes]
            )
    except (ValueError, shapely.errors.GEOSException):  # shapely refuses it outright
        poly = Polygon([(x + dx, y) for x, y in _SQUARE])
    return Space(name, "OFF", SpaceCategory.ROOM, centroid, poly, tris)


@st.composite
def _dirty_plans(draw: st.DrawFn) -> Building:
    floors = []
    for f in range(draw(st.integers(1, 2))):
        n = draw(st.integers(1, 6))
        spaces = [draw(_faulty_space(f"s{f}-{i}", 10.0 * i)) for i in range(n)]
        portals = []
        for _ in range(draw(st.integers(0, 4))):
            a, b = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
            portals.append(
                Portal(
                    spaces[a].name,
                    spaces[b].name,
                    E,
                    edge_index=draw(st.integers(0, 7)),
                    param=draw(st.floats(0, 1)),
                )
            )
        floors.append(Floor(f"F{f}", f, 3.0 * f, tuple(spaces), tuple(portals)))
    return Building("t", tuple(floors))


def _outcome(repairer: type, b: Building) -> tuple:
    from oil.floorplan.validation import RepairOptions

    r = repairer(b, RepairOptions())
    try:
        out = r.run()
    except FloorPlanError as exc:
        return ("raised", exc.code, exc.space, exc.field, str(exc))
    wkb = [None if s.polygon is None else s.polygon.wkb_hex for f in out.floors for s in f.spaces]
    return ("ok", out, wkb, tuple(r.report))


def _per_space_repairer() -> type:
    """Today's loop, one ``repair_space`` call per space: the oracle."""
    from oil.floorplan.validation import _Repairer

    class PerSpace(_Repairer):
        def repair_spaces(self, spaces):
            return tuple(self.repair_space(s) for s in spaces)

    return PerSpace


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_dirty_plans())
def test_vectorised_repair_equals_the_per_space_repair(b):
    from oil.floorplan.validation import _Repairer

    assert _outcome(_Repairer, b) == _outcome(_per_space_repairer(), b)


@settings(max_examples=50, deadline=None)
@given(buildings(holes=True))
def test_clean_spaces_finds_every_space_of_a_clean_building_clean(b):
    from oil.floorplan.validation import clean_spaces

    for f in b.floors:
        want = [s.polygon is not None for s in f.spaces]
        assert clean_spaces(f.spaces, 1e-9).tolist() == want


@pytest.mark.parametrize(
    ("coords", "holes", "centroid", "tris"),
    [
        (_BOW_TIE, [], (1.0, 1.0), ()),  # invalid
        (_SPIKE, [], (2.0, 2.0), ()),  # zero-area spike: invalid
        ([(0, 0), (4, 0), (4, 0), (4, 4), (0, 4)], [], (2.0, 2.0), ()),  # duplicate point
        ([(0, 0), (4, 0), (4, 4), (0, 4), (0, 1e-10)], [], (2.0, 2.0), ()),  # closing dup
        (_SQUARE, [_HOLES["on-edge"]], (2.0, 2.0), ()),  # hole along the shell
        (_SQUARE, [], (math.nan, math.nan), ()),  # centroid to recompute
        (_SQUARE, [], (2.0, 2.0), ((0, 1, 1),)),  # degenerate triangle
        (_SQUARE, [], (2.0, 2.0), ((0, 1, 4),)),  # index beyond the 4 points
        (_SQUARE, [], (2.0, 2.0), ((0, 1, 2), (2, 0, 1))),  # duplicate triangle
        (_SQUARE, [], (2.0, 2.0), ([0, 1, 2],)),  # a list: rebuilt as a tuple
        (_SQUARE, [], (2.0, 2.0), ((0, 1, np.int64(2)),)),  # rebuilt as Python ints
        ([(0, 0), (4, 0), (math.inf, 4), (0, 4)], [], (2.0, 2.0), ()),  # non-finite
    ],
)
def test_clean_spaces_leaves_each_repair_to_repair_space(coords, holes, centroid, tris):
    from oil.floorplan.validation import clean_spaces

    s = Space("a", "OFF", SpaceCategory.ROOM, centroid, Polygon(coords, holes), tris)
    ok = Space("b", "OFF", SpaceCategory.ROOM, (2.0, 2.0), Polygon(_SQUARE))
    with_tris = Space("c", "OFF", SpaceCategory.ROOM, (2.0, 2.0), Polygon(_SQUARE), ((0, 1, 2),))
    got = clean_spaces((ok, s, with_tris), 1e-9).tolist()
    # odd triangle types anywhere send every space with triangles to repair_space
    odd = any(type(t) is not tuple or any(type(v) is not int for v in t) for t in tris)
    assert got == [True, False, not odd]
