"""A tiny hand-checkable route network for the matcher tests.

Floor F1: an L of corridor nodes 0 (0,0) -5 m- 1 (5,0) -5 m- 2 (10,0) -4 m- 3 (10,4), node 3
a door. Stairs from node 0 up to node 4 (0,0) on F2, and F2's corridor 4 -6 m- 5 (6,0).
"""

from __future__ import annotations

import numpy as np
import pytest

from oil.matching.states import build_state_graph
from oil.routes.network import RouteNetwork


def tiny_network() -> RouteNetwork:
    xy = np.array([[0, 0], [5, 0], [10, 0], [10, 4], [0, 0], [6, 0]], float)
    n = len(xy)
    edges = np.array([[0, 1], [1, 2], [2, 3], [0, 4], [4, 5]])
    obj = lambda vals: np.array(vals, dtype=object)  # noqa: E731
    return RouteNetwork(
        xy=xy,
        floor=obj(["F1"] * 4 + ["F2"] * 2),
        level=np.array([0, 0, 0, 0, 1, 1]),
        space=obj(["C1", "C1", "C1", "R1", "C2", "C2"]),
        space_type=obj(["CORR"] * n),
        category=obj(["corridor"] * n),
        kind=obj(["vertical", "interior", "interior", "portal", "vertical", "interior"]),
        portal_class=obj([""] * n),
        portal_kind=obj([""] * n),
        door=np.array([False, False, False, True, False, False]),
        other_space=obj([""] * n),
        edges=edges,
        length=np.array([5.0, 5.0, 4.0, 3.5, 6.0]),
        edge_kind=obj(["horizontal", "horizontal", "horizontal", "stair", "horizontal"]),
        role=obj(["intra", "intra", "intra", "vertical", "intra"]),
        direction=obj(["", "", "", "up", ""]),
        floor_diff=np.array([0, 0, 0, 1, 0]),
    )


@pytest.fixture(scope="session")
def tiny_net() -> RouteNetwork:
    return tiny_network()


@pytest.fixture(scope="session")
def tiny_graph(tiny_net):
    return build_state_graph(tiny_net)
