import numpy as np
from shapely.geometry import Polygon

from oil.routes.medial_axis import medial_axis_graph
from oil.routes.triangulation import triangulate_polygons


def test_rectangle_single_node_at_centre():
    o, t = triangulate_polygons([Polygon([(0, 0), (4, 0), (4, 2), (0, 2)])])
    xy, _own, e = medial_axis_graph(o, t, 1)
    assert len(xy) == 1 and len(e) == 0
    assert np.allclose(xy[0], (2, 1))


def test_corridor_nodes_on_centreline_and_connected():
    o, t = triangulate_polygons([Polygon([(0, 0), (30, 0), (30, 2), (0, 2)])], densify=1.5)
    xy, _own, e = medial_axis_graph(o, t, 1)
    # midpoints of the cross edges on the centreline, but the corner triangles at the ends
    assert np.isclose(xy[:, 1], 1.0).sum() >= len(xy) - 4
    deg = np.bincount(e.reshape(-1), minlength=len(xy))
    assert (deg == 3).sum() <= 2  # forks to the corners at the two ends only
    assert len(e) == len(xy) - 1  # a tree


def test_lone_triangle_gets_centroid():
    o, t = triangulate_polygons([Polygon([(0, 0), (3, 0), (0, 3)])])
    xy, _own, _e = medial_axis_graph(o, t, 1)
    assert len(xy) == 1 and np.allclose(xy[0], (1, 1))


def test_junction_is_a_star():
    # a T shape: the junction triangle gets a centroid node of degree 3
    poly = Polygon([(0, 0), (10, 0), (10, 2), (6, 2), (6, 8), (4, 8), (4, 2), (0, 2)])
    o, t = triangulate_polygons([poly])
    xy, _own, e = medial_axis_graph(o, t, 1)
    deg = np.bincount(e.reshape(-1), minlength=len(xy))
    assert deg.max() == 3
