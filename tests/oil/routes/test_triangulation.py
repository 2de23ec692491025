import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from oil.routes.triangulation import triangulate_polygons, triangulate_spaces
from tests.oil.routes.conftest import space


def _cross2(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]


def test_cdt_covers_polygon_with_holes():
    poly = Polygon([(0, 0), (10, 0), (10, 10), (0, 10)], [[(4, 4), (6, 4), (6, 6), (4, 6)]])
    owner, tri = triangulate_polygons([poly])
    assert (owner == 0).all()
    area = 0.5 * np.abs(_cross2(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])).sum()
    assert np.isclose(area, poly.area)
    cents = shapely.points(tri.mean(axis=1))
    assert shapely.within(cents, poly).all()  # no triangle in the hole


def test_densify_adds_points_on_long_walls():
    poly = Polygon([(0, 0), (20, 0), (20, 2), (0, 2)])
    _, plain = triangulate_polygons([poly])
    _, dense = triangulate_polygons([poly], densify=2.0)
    assert len(plain) == 2
    assert len(dense) > 10


def test_stored_triangles_used_when_given():
    s = space("A", "OFF", Polygon([(0, 0), (4, 0), (4, 3), (0, 3)]))
    from dataclasses import replace

    s2 = replace(s, triangles=((0, 1, 2), (0, 2, 3)))
    owner, tri = triangulate_spaces([s2])
    assert len(tri) == 2 and (owner == 0).all()
    assert np.allclose(tri[0], s2.contour[[0, 1, 2]])


def test_round_polygon():
    _owner, tri = triangulate_polygons([Point(0, 0).buffer(5, 16)])
    assert len(tri) == 62  # n - 2 for 64 points
