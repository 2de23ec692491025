"""Step 5's fallback: a portal in a dead-end alley that sees no simplified node walks the
raw medial axis to the nearest raw node with a visible hop to one (space_graph)."""

from __future__ import annotations

import numpy as np
import shapely

from oil.routes.space_graph import route_via_raw


def test_route_via_raw_walks_the_alley_to_a_visible_node():
    # space 0: a 10 x 10 m room, an alley east along y 4-6 to x = 20, then north along
    # x 18-20 to y = 16; the portal at (19, 16), the simplified graph's one node at (5, 8)
    room = shapely.union_all(
        [shapely.box(0, 0, 10, 10), shapely.box(10, 4, 20, 6), shapely.box(18, 6, 20, 16)]
    )
    other = shapely.box(30, 0, 35, 5)  # space 1: no nodes at all
    bpolys = np.array([room, other], dtype=object)
    graph = (np.array([[5.0, 8.0]]), np.array([0]), np.zeros((0, 2), int))
    raw_xy = np.array([[8.0, 5.0], [15.0, 5.0], [19.0, 5.0], [19.0, 10.0], [19.0, 15.0]])
    raw = (raw_xy, np.zeros(5, int), np.array([[0, 1], [1, 2], [2, 3], [3, 4]]))
    points = np.array([[19.0, 16.0], [32.0, 2.0]])
    (xy, owner, edges), links, left = route_via_raw(points, np.array([0, 1]), graph, raw, bpolys)
    # The portal sees (19, 15), (19, 10), (19, 5) and takes the nearest, (19, 15). Of the raw
    # nodes only (8, 5) sees (5, 8): the path runs back along the alley to it, then hops.
    np.testing.assert_array_equal(xy, [[5, 8], [19, 15], [19, 10], [19, 5], [15, 5], [8, 5]])
    assert owner.tolist() == [0] * 6
    assert edges.tolist() == [[1, 2], [2, 3], [3, 4], [4, 5], [5, 0]]
    assert links.tolist() == [[0, 1]]
    assert left.tolist() == [1]  # the point of the space without nodes stays unresolved


def test_route_via_raw_leaves_a_point_that_sees_no_raw_node():
    room = shapely.union_all([shapely.box(0, 0, 10, 2), shapely.box(8, 2, 10, 10)])
    bpolys = np.array([room], dtype=object)
    graph = (np.array([[1.0, 1.0]]), np.array([0]), np.zeros((0, 2), int))
    raw = (np.array([[2.0, 1.0], [5.0, 1.0]]), np.zeros(2, int), np.array([[0, 1]]))
    # (9, 9) at the top of the leg sees neither raw node (both behind the corner)
    out, links, left = route_via_raw(np.array([[9.0, 9.0]]), np.array([0]), graph, raw, bpolys)
    assert left.tolist() == [0] and links.shape == (0, 2)
    np.testing.assert_array_equal(out[0], graph[0])
    assert out[2].shape == (0, 2)
