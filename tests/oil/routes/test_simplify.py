import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

from oil.routes.medial_axis import medial_axis_graph
from oil.routes.simplify import (
    buffered,
    components_per_owner,
    douglas_peucker_chains,
    merge_close,
    remove_near_contour,
    simplify_graph,
)
from oil.routes.triangulation import triangulate_polygons


def raw(polys, densify=None):
    o, t = triangulate_polygons(polys, densify=densify)
    return medial_axis_graph(o, t, len(polys))


def test_round_room_64_points_small_graph():
    room = Point(0, 0).buffer(5, 16)  # 64 contour points
    assert len(room.exterior.coords) - 1 == 64
    g0 = raw([room])
    g = simplify_graph(g0, [room])
    assert len(g0[0]) > 50
    assert 1 <= len(g[0]) <= 8
    assert components_per_owner(g[1], g[2], 1)[0] == 1


def test_long_corridor_is_a_chain_not_a_ladder():
    rng = np.random.default_rng(1)
    xs = np.r_[0, np.sort(rng.uniform(0, 60, 40)), 60]  # many wall points (doors)
    ys = np.r_[0, np.sort(rng.uniform(0, 60, 40)), 60]
    corr = Polygon([(x, 0) for x in xs] + [(x, 2.5) for x in ys[::-1]])
    g = simplify_graph(raw([corr], densify=2.0), [corr])
    deg = np.bincount(g[2].reshape(-1), minlength=len(g[0]))
    assert deg.max() <= 2
    assert len(g[0]) <= 4
    assert components_per_owner(g[1], g[2], 1)[0] == 1


def test_narrow_corridor_not_emptied_or_split():
    # 1 m wide: every node is within 0.61 m of the contour; step 3a must not proceed
    corr = Polygon([(0, 0), (30, 0), (30, 1), (0, 1)])
    g0 = raw([corr], densify=1.0)
    polys = [corr]
    g = remove_near_contour(g0, polys, buffered(polys))
    assert len(g[0]) == len(g0[0])
    g = simplify_graph(g0, polys)
    assert len(g[0]) >= 2
    assert components_per_owner(g[1], g[2], 1)[0] == 1


def test_merge_close_contracts_pairs():
    xy = np.array([[0, 0], [0.3, 0], [5, 0]], float)
    g = (xy, np.zeros(3, int), np.array([[0, 1], [1, 2]]))
    poly = [Polygon([(-1, -1), (6, -1), (6, 1), (-1, 1)])]
    out = merge_close(g, buffered(poly), 0.9)
    assert len(out[0]) == 2 and len(out[2]) == 1
    assert np.allclose(out[0][0], (0.15, 0))


def test_dp_keeps_corners():
    xy = np.array([[0, 0], [1, 0.01], [2, 0], [2, 1], [2, 2]], float)
    g = (xy, np.zeros(5, int), np.array([[0, 1], [1, 2], [2, 3], [3, 4]]))
    poly = [Polygon([(-1, -1), (3, -1), (3, 3), (-1, 3)])]
    out = douglas_peucker_chains(g, buffered(poly), 0.3)
    assert len(out[0]) == 3  # the two ends and the corner


@settings(max_examples=25, deadline=None)
@given(w=st.floats(1.0, 8.0), h=st.floats(2.0, 40.0), n=st.integers(2, 40), amp=st.floats(0.0, 0.4))
def test_simplification_never_disconnects_or_empties(w, h, n, amp):
    # an L-shaped room whose long wall is jagged
    jag = [(x, h + (amp if i % 2 else 0.0)) for i, x in enumerate(np.linspace(w, 0, n))]
    poly = Polygon([(0, 0), (w + 6, 0), (w + 6, 1.5), (w, 1.5), *jag])
    assert poly.is_valid
    g0 = raw([poly], densify=1.5)
    g = simplify_graph(g0, [poly])
    assert len(g[0]) >= 1
    assert components_per_owner(g[1], g[2], 1)[0] == components_per_owner(g0[1], g0[2], 1)[0]
