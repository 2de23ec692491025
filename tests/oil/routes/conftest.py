"""Small hand-checkable floor plans for the route-network tests."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from oil.floorplan.categories import categorize
from oil.floorplan.model import Building, Direction, Floor, Portal, PortalKind, Space
from oil.floorplan.validation import locate_on_contour


def space(name: str, code: str, poly: Polygon) -> Space:
    c = poly.centroid
    return Space(name, code, categorize(code), (c.x, c.y), poly)


def door(
    a: Space, b: Space, pt: tuple[float, float], kind: PortalKind = PortalKind.EXPLICIT
) -> list[Portal]:
    """A portal pair at world point ``pt`` (explicit) or along the shared boundary (implicit)."""
    out = []
    for s, t in ((a, b), (b, a)):
        if kind is PortalKind.EXPLICIT:
            e, par = locate_on_contour(s.contour, np.asarray(pt))[:2]
            out.append(Portal(s.name, t.name, kind, edge_index=int(e), param=float(par)))
        else:
            shared = s.polygon.exterior.intersection(t.polygon.buffer(1e-6))
            c = s.contour
            for i in range(len(c)):  # every edge lying on the shared boundary
                p0, p1 = c[i], c[(i + 1) % len(c)]
                m = (p0 + p1) / 2
                if shared.distance(Point(m)) < 1e-6 and shared.distance(Point(p0)) < 1e-6:
                    out.append(
                        Portal(s.name, t.name, kind, edge_index=i, min_param=0.0, max_param=1.0)
                    )
    return out


def three_room_building() -> Building:
    """A corridor (20 x 2 m) with two offices south and a closet north; doors."""
    corr = space("C", "CORR", Polygon([(0, 5), (20, 5), (20, 7), (0, 7)]))
    r1 = space("R1", "OFF", Polygon([(0, 0), (8, 0), (8, 5), (0, 5)]))
    r2 = space("R2", "CONF", Polygon([(8, 0), (20, 0), (20, 5), (8, 5)]))
    cl = space("X", "JAN CL", Polygon([(5, 7), (8, 7), (8, 10), (5, 10)]))
    portals = (
        door(r1, corr, (4, 5))
        + door(r2, corr, (14, 5))
        + door(cl, corr, (6.5, 7))
        + door(r1, r2, (8, 2.5))
    )
    return Building("three", (Floor("F1", 0, 0.0, (corr, r1, r2, cl), tuple(portals)),))


@pytest.fixture
def three_rooms() -> Building:
    return three_room_building()


def tower(floors: int = 3, half_stair: bool = True) -> Building:
    """Floors with a corridor, a stair and a lift (lift stops at every floor, stairs link
    consecutive floors) and, on floor 0, a half-stair between the corridor and a landing."""
    fl = []
    for k in range(floors):
        p = f"L{k}-"
        corr = space(p + "C", "CORR", Polygon([(0, 0), (30, 0), (30, 3), (0, 3)]))
        st = space(p + "S", "STAIR", Polygon([(0, 3), (4, 3), (4, 8), (0, 8)]))
        lift = space(p + "E", "ELEV", Polygon([(4, 3), (6.5, 3), (6.5, 5.5), (4, 5.5)]))
        spaces = [corr, st, lift]
        portals = door(st, corr, (2, 3)) + door(lift, corr, (5.25, 3))
        if k + 1 < floors:
            portals.append(Portal(st.name, f"L{k + 1}-S", PortalKind.STAIR, Direction.UP))
        if k > 0:
            portals.append(Portal(st.name, f"L{k - 1}-S", PortalKind.STAIR, Direction.DOWN))
        for j in range(floors):
            if j != k:
                portals.append(
                    Portal(
                        lift.name,
                        f"L{j}-E",
                        PortalKind.ELEVATOR,
                        Direction.UP if j > k else Direction.DOWN,
                    )
                )
        if half_stair and k == 0:
            hs = space(p + "HS", "STAIR", Polygon([(30, 0), (36, 0), (36, 3), (30, 3)]))
            land = space(p + "M", "LOBBY", Polygon([(36, 0), (44, 0), (44, 6), (36, 6)]))
            spaces += [hs, land]
            portals += door(corr, hs, (30, 1.5), PortalKind.IMPLICIT)
            portals += door(hs, land, (36, 1.5), PortalKind.IMPLICIT)
        fl.append(Floor(f"L{k}", k, 4.0 * k, tuple(spaces), tuple(portals)))
    return Building("tower", tuple(fl))


def check_geometry(net, building, eps: float = 0.05) -> None:
    """Quality checks: no node outside its space; every horizontal edge inside its
    space(s) (intra/links: the space; merge edges: the union of the two); every horizontal
    edge inside the union of the floor's accessible spaces."""
    import shapely

    spaces = building.spaces()
    polys = np.array([spaces[n].polygon.buffer(eps) for n in net.space], dtype=object)
    assert shapely.covered_by(shapely.points(net.xy), polys).all(), "node outside its space"
    e = net.edges
    horiz = np.isin(net.edge_kind, ("horizontal", "dual"))
    lines = shapely.linestrings(np.stack([net.xy[e[:, 0]], net.xy[e[:, 1]]], axis=1))
    for f in building.floors:
        acc = shapely.union_all([s.polygon for s in f.spaces if s.category.accessible]).buffer(eps)
        m = horiz & (net.floor[e[:, 0]] == f.name)
        assert shapely.covered_by(lines[m], acc).all(), "edge outside the walkable area"
    # stronger, by role: an intra-space edge joins two nodes of one space and stays inside it;
    # a portal link stays inside the space of its interior end; a merge edge (across an
    # implicit portal) inside the union of its two spaces. So no edge crosses the wall between
    # two rooms, even rooms that share a door elsewhere.
    buf = {n: spaces[n].polygon.buffer(eps) for n in set(net.space.tolist())}
    intra = np.flatnonzero(net.role == "intra")
    assert (net.space[e[intra, 0]] == net.space[e[intra, 1]]).all(), "intra edge across spaces"
    link = np.flatnonzero(net.role == "portal_link")
    inner = np.where(net.kind[e[link, 0]] == "interior", e[link, 0], e[link, 1])
    for idx, owners in ((intra, net.space[e[intra, 0]]), (link, net.space[inner])):
        polys = np.array([buf[n] for n in owners], dtype=object)
        ok = shapely.covered_by(lines[idx], polys)
        assert ok.all(), f"edges crossing a wall: {idx[~ok][:5]} ({net.role[idx[~ok]][:5]})"
    merge = np.flatnonzero(net.role == "merge")
    rest = lines[merge]
    for c in (net.space[e[merge, 0]], net.space[e[merge, 1]]):
        rest = shapely.difference(rest, np.array([buf[n] for n in c], dtype=object))
    ok = shapely.is_empty(rest) | (shapely.length(rest) < 1e-6)
    assert ok.all(), f"merge edges crossing a wall: {merge[~ok][:5]}"
