import numpy as np
from shapely.geometry import Polygon

from oil.floorplan.model import Portal, PortalKind
from oil.routes.portals import IMPLICIT_SPACING, portal_nodes
from tests.oil.routes.conftest import space


def test_implicit_nodes_every_15_ft_and_joined_across_edges():
    # a 20 m boundary drawn as 4 edges of 5 m: one stretch, round(20 / 4.57) = 4 nodes
    pts = [(0, 0), (5, 0), (10, 0), (15, 0), (20, 0), (20, 5), (0, 5)]
    a = space("A", "LOBBY", Polygon(pts))
    b = space("B", "LOBBY", Polygon([(0, -5), (20, -5), (20, 0), (0, 0)]))
    ps = [
        Portal("A", "B", PortalKind.IMPLICIT, edge_index=i, min_param=0.0, max_param=1.0)
        for i in range(4)
    ]
    nodes, rest = portal_nodes([a, b], {"A": 0, "B": 1}, ps)
    assert not rest
    assert len(nodes) == round(20 / IMPLICIT_SPACING) == 4
    assert np.allclose(nodes.xy[:, 1], 0)
    assert np.allclose(np.sort(nodes.xy[:, 0]), [2.5, 7.5, 12.5, 17.5])


def test_explicit_node_at_door_centre_and_positionless_kept_aside():
    a = space("A", "OFF", Polygon([(0, 0), (4, 0), (4, 3), (0, 3)]))
    b = space("B", "CORR", Polygon([(0, 3), (4, 3), (4, 5), (0, 5)]))
    ps = [
        Portal("A", "B", PortalKind.EXPLICIT, edge_index=2, param=0.25),
        Portal("B", "A", PortalKind.EXPLICIT),
    ]
    nodes, rest = portal_nodes([a, b], {"A": 0, "B": 1}, ps)
    assert len(nodes) == 1 and np.allclose(nodes.xy[0], (3, 3))
    assert rest == [ps[1]]
