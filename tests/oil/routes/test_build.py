import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import connected_components

from oil.floorplan.model import SpaceCategory
from oil.routes.build import RouteParams, build_route_network
from oil.sim.building import generate_office_building
from tests.oil.routes.conftest import check_geometry, tower

THESIS = RouteParams(densify=None, smooth=None, prune=False, link="nearest")


@pytest.fixture(scope="module")
def office():
    return generate_office_building(seed=3, floors=3)


@pytest.fixture(scope="module", params=["default", "thesis"])
def office_net(request, office):
    return build_route_network(office, RouteParams() if request.param == "default" else THESIS)


def test_office_every_accessible_space_reachable(office, office_net):
    net = office_net
    acc = sorted(s.name for f in office.floors for s in f.spaces if s.category.accessible)
    assert set(net.space.tolist()) == set(acc)  # inaccessible subgraphs removed
    _, lab = connected_components(net.adjacency(), directed=False)
    comps = {lab[np.flatnonzero(net.space == n)[0]] for n in acc}
    assert len(comps) == 1
    assert net.unreachable_spaces(acc) == []
    # without vertical edges, each floor is one component
    assert set(net.components_per_floor().values()) == {1}


def test_office_geometry(office, office_net):
    check_geometry(office_net, office)


def test_office_attributes(office, office_net):
    net = office_net
    spaces = office.spaces()
    for i in range(net.n_nodes):
        s = spaces[net.space[i]]
        assert net.space_type[i] == s.type_code
        assert net.category[i] == s.category.value
    assert net.door.sum() > 0
    assert (net.portal_kind[net.door] == "explicit").all()
    assert set(net.portal_class[net.kind == "portal"]) == {"horizontal"}
    assert set(net.portal_class[net.kind == "vertical"]) == {"vertical"}
    assert set(net.portal_kind[net.kind == "vertical"]) <= {"stair", "elevator"}
    assert (net.length > 0).all()
    assert set(net.role) <= {"intra", "portal_link", "merge", "vertical"}
    v = net.role == "vertical"
    assert v.any()
    assert (net.floor_diff[v] > 0).all() and (net.direction[v] == "up").all()
    assert (net.floor_diff[~v] == 0).all()


def test_lift_serves_every_floor_and_stairs_are_consecutive():
    b = tower(4, half_stair=False)
    net = build_route_network(b)
    lift = net.edge_kind == "elevator"
    stair = net.edge_kind == "stair"
    assert lift.sum() == 6  # every pair of 4 stops
    assert sorted(net.floor_diff[lift].tolist()) == [1, 1, 1, 2, 2, 3]
    assert stair.sum() == 3 and (net.floor_diff[stair] == 1).all()
    # vertical length includes the 4 m floor height
    assert np.allclose(net.length[stair], 4.0)


def test_half_stair_dual_representation():
    b = tower(2, half_stair=True)
    net = build_route_network(b)
    hs = net.space == "L0-HS"
    assert hs.any()
    e = net.edges
    touching = hs[e[:, 0]] & hs[e[:, 1]]
    assert touching.any()
    assert set(net.edge_kind[touching]) == {"dual"}
    # merged horizontally with its neighbours: the landing is reachable on floor L0
    assert net.components_per_floor()["L0"] == 1
    check_geometry(net, b)


def test_nodes_per_space_nonempty_for_every_accessible_space(three_rooms):
    net = build_route_network(three_rooms)
    assert set(net.space.tolist()) == {"C", "R1", "R2"}  # closet (JAN CL) removed
    assert not (net.other_space == "X").any()
    assert net.door.sum() == 3  # R1-C, R2-C, R1-R2 merged pairs
    check_geometry(net, three_rooms)


def test_determinism(office):
    a = build_route_network(office)
    b = build_route_network(office)
    assert a.equals(b)


def test_thesis_xml_roundtrip_uses_triangles(office):
    from oil.floorplan.thesis_xml import dump_thesis_xml, load_thesis_xml

    res = load_thesis_xml(dump_thesis_xml(office))
    net = build_route_network(res.building, THESIS)
    acc = [s.name for f in res.building.floors for s in f.spaces if s.category.accessible]
    assert net.unreachable_spaces(acc) == []


def test_params_validated():
    with pytest.raises(ValueError):
        RouteParams(link="bogus")
    with pytest.raises(ValueError):
        RouteParams(implicit_spacing=0)


def test_inaccessible_category_enum_used():
    assert not SpaceCategory.INACCESSIBLE.accessible


def test_half_stair_between_floor_plans_merged_horizontally():
    """A half-stair drawn only in L0's plan whose upper end opens (implicit portal) onto a
    space of L1's plan: merged horizontally, not linked by a vertical edge (§7.2.3)."""
    from dataclasses import replace

    from shapely.geometry import Polygon

    from oil.floorplan.model import Floor, Portal, PortalKind
    from tests.oil.routes.conftest import space

    b = tower(2, half_stair=False)
    hs = space("L0-HS", "STAIR", Polygon([(30, 0), (36, 0), (36, 3), (30, 3)]))
    up = space("L1-M", "LOBBY", Polygon([(36, 0), (44, 0), (44, 6), (36, 6)]))
    f0, f1 = b.floors
    ps0 = [
        Portal("L0-C", "L0-HS", PortalKind.IMPLICIT, edge_index=1, min_param=0, max_param=1),
        Portal("L0-HS", "L0-C", PortalKind.IMPLICIT, edge_index=3, min_param=0, max_param=1),
        Portal("L0-HS", "L1-M", PortalKind.IMPLICIT, edge_index=1, min_param=0, max_param=1),
    ]
    ps1 = [Portal("L1-M", "L0-HS", PortalKind.IMPLICIT, edge_index=3, min_param=0, max_param=0.5)]
    b = replace(
        b,
        floors=(
            Floor(f0.name, f0.level, f0.elevation, (*f0.spaces, hs), (*f0.portals, *ps0)),
            Floor(f1.name, f1.level, f1.elevation, (*f1.spaces, up), (*f1.portals, *ps1)),
        ),
    )
    net = build_route_network(b)
    cross = (net.kind == "portal") & (
        ((net.space == "L0-HS") & (net.other_space == "L1-M"))
        | ((net.space == "L1-M") & (net.other_space == "L0-HS"))
    )
    assert cross.any()
    # L0 and L1 connected over horizontal/dual edges alone
    lab = net.component_labels(("horizontal", "dual"))
    assert (
        lab[np.flatnonzero(net.space == "L0-C")[0]] == lab[np.flatnonzero(net.space == "L1-M")[0]]
    )
    hs_edges = (net.space[net.edges[:, 0]] == "L0-HS") & (net.space[net.edges[:, 1]] == "L0-HS")
    assert set(net.edge_kind[hs_edges]) == {"dual"}


def _random_floor(widths, door_fracs, depth):
    from shapely.geometry import Polygon

    from oil.floorplan.model import Building, Floor
    from tests.oil.routes.conftest import door, space

    xs = np.r_[0, np.cumsum(widths)]
    corr = space(
        "C", "CORR", Polygon([(0, depth), (xs[-1], depth), (xs[-1], depth + 2), (0, depth + 2)])
    )
    spaces, portals = [corr], []
    for k, (x0, x1, f) in enumerate(zip(xs[:-1], xs[1:], door_fracs, strict=True)):
        r = space(f"R{k}", "OFF", Polygon([(x0, 0), (x1, 0), (x1, depth), (x0, depth)]))
        spaces.append(r)
        portals += door(r, corr, (x0 + 0.5 + f * (x1 - x0 - 1.0), depth))
    return Building("rand", (Floor("F", 0, 0.0, tuple(spaces), tuple(portals)),))


@settings(max_examples=15, deadline=None)
@given(data=st.data())
def test_random_corridor_floors_connected_and_inside(data):
    n = data.draw(st.integers(1, 8))
    widths = data.draw(st.lists(st.floats(2.0, 9.0), min_size=n, max_size=n))
    fracs = data.draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n))
    depth = data.draw(st.floats(2.5, 9.0))
    b = _random_floor(widths, fracs, depth)
    net = build_route_network(b)
    assert len(np.unique(net.component_labels())) == 1
    assert net.door.sum() == n
    check_geometry(net, b)
    assert build_route_network(b).equals(net)


def test_medial_axis_runs_along_each_space(three_rooms):
    """§7.2.1 steps 1-3 on hand-checkable rectangles: the corridor (20 x 2 m at y 5-7) is a
    chain of interior nodes on its centre line y = 6 from x = 1 to 19, the 12 x 5 m room R2
    one on y = 2.5 from x = 11 to 17 (ends 1 m and 2.5 m from the walls, contour simplified
    at 2 ft); door to door along the corridor is 1 + 10 + 1 m."""
    from scipy.sparse.csgraph import shortest_path

    net = build_route_network(three_rooms)
    e = net.edges
    for name, n, y, x0, x1 in (("C", 5, 6.0, 1.0, 19.0), ("R2", 3, 2.5, 11.0, 17.0)):
        inner = (net.space == name) & (net.kind == "interior")
        xy = net.xy[inner]
        assert inner.sum() == n, name
        np.testing.assert_allclose(xy[:, 1], y, atol=1e-6)
        assert (xy[:, 0].min(), xy[:, 0].max()) == pytest.approx((x0, x1), abs=1e-6)
        intra = (net.role == "intra") & (net.space[e[:, 0]] == name)
        assert intra.sum() == n - 1  # a chain
        assert net.length[intra].sum() == pytest.approx(x1 - x0, abs=1e-6)
    doors = np.flatnonzero(net.door & (net.space == "C"))
    np.testing.assert_allclose(net.xy[doors], [[4.0, 5.0], [14.0, 5.0]], atol=1e-6)
    d = shortest_path(net.adjacency(), directed=False, indices=doors)[:, doors]
    assert d[0, 1] == pytest.approx(12.0, abs=1e-6)
