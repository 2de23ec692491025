"""Step 2 of §7.2.1: medial-axis approximation from a triangulation.

Nodes are the midpoints of *interior* triangle edges (edges shared by two triangles of the
same space, i.e. not on the contour); the midpoints of the interior edges of each triangle
are connected (Whiting et al. [73], §7.1.3). A triangle with three interior edges (a
junction) gets its centroid as an extra node joined to the three midpoints, so junctions are
stars rather than small triangles. A space whose triangulation has no interior edge (a lone
triangle) gets one node at its centroid.
"""

from __future__ import annotations

import numpy as np


def _cross2(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]


def _lone_nodes(
    owner: np.ndarray, tri: np.ndarray, n_spaces: int, with_nodes: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(space, node position) for the spaces with triangles but no node among
    ``with_nodes``: the centroid of their largest triangle."""
    have = np.zeros(n_spaces, bool)
    have[with_nodes] = True
    present = np.zeros(n_spaces, bool)
    present[owner] = True
    lone = np.flatnonzero(present & ~have)
    if not len(lone):
        return lone, np.empty((0, 2))
    area = 0.5 * np.abs(_cross2(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    order = np.lexsort((-area, owner))
    first = order[np.searchsorted(owner[order], lone)]
    return lone, tri[first].mean(axis=1)


def medial_axis_graph(
    owner: np.ndarray, tri: np.ndarray, n_spaces: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raw per-space graphs for triangles ``tri`` (T, 3, 2) owned by spaces ``owner`` (T,).

    Parameters
    ----------
    owner, tri : ndarray
        The spaces (T,) of triangles (T, 3, 2), from ``triangulate_spaces``.
    n_spaces : int

    Returns
    -------
    xy : ndarray, shape (N, 2)
    node_owner : ndarray of int, shape (N,)
        The space of each node.
    edges : ndarray of int, shape (M, 2)
        Undirected edges as node-index pairs (i < j), all spaces at once.

    Examples
    --------
    >>> from shapely.geometry import Polygon
    >>> from oil.routes.triangulation import triangulate_polygons
    >>> hall = Polygon([(0, 0), (10, 0), (10, 2), (0, 2)])  # walls split every 2 m
    >>> xy, node_owner, edges = medial_axis_graph(*triangulate_polygons([hall], 2.0), 1)
    >>> xy.tolist()[:3], set(xy[:, 1].tolist()), len(edges)
    ([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0]], {1.0}, 8)
    """
    T = len(tri)
    if T == 0:
        return np.empty((0, 2)), np.empty(0, int), np.empty((0, 2), int)
    # vertex ids per space: round to 1 µm so shared corners coincide
    pts = tri.reshape(-1, 2)
    key = np.column_stack([np.repeat(owner, 3), np.round(pts * 1e6).astype(np.int64)])
    _, vid = np.unique(key, axis=0, return_inverse=True)
    vid = vid.reshape(T, 3)
    # the three edges of each triangle, as sorted vertex pairs (opposite to corner k)
    a = vid[:, [1, 2, 0]]
    b = vid[:, [2, 0, 1]]
    e = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=-1).reshape(-1, 2)
    uniq, einv, ecount = np.unique(e, axis=0, return_inverse=True, return_counts=True)
    einv = einv.reshape(T, 3)
    interior = ecount[einv] == 2  # (T, 3)
    # node per interior edge: midpoint of its two vertices
    v_xy = np.zeros((vid.max() + 1, 2))
    v_xy[vid.reshape(-1)] = pts
    int_edges = np.flatnonzero(ecount == 2)
    node_of_edge = np.full(len(uniq), -1)
    node_of_edge[int_edges] = np.arange(len(int_edges))
    mid = (v_xy[uniq[int_edges, 0]] + v_xy[uniq[int_edges, 1]]) / 2
    # owner of an edge node = owner of a triangle using it
    edge_owner = np.zeros(len(uniq), int)
    edge_owner[einv.reshape(-1)] = np.repeat(owner, 3)
    node_owner = edge_owner[int_edges]
    n_int = interior.sum(1)
    nodes = np.where(interior, node_of_edge[einv], -1)
    edges = []
    # two interior edges: connect the two midpoints
    two = n_int == 2
    if two.any():
        sel = np.sort(nodes[two], axis=1)[:, 1:]  # the -1 sorts first
        edges.append(sel)
    # three: centroid star
    three = np.flatnonzero(n_int == 3)
    xy = [mid]
    owners = [node_owner]
    if len(three):
        cid = len(mid) + np.arange(len(three))
        xy.append(tri[three].mean(axis=1))
        owners.append(owner[three])
        for k in range(3):
            edges.append(np.column_stack([nodes[three, k], cid]))
    lone, lone_xy = _lone_nodes(owner, tri, n_spaces, np.r_[node_owner, owner[three]])
    xy.append(lone_xy)
    owners.append(lone)
    xy_all = np.concatenate(xy)
    owner_all = np.concatenate(owners).astype(int)
    E = np.concatenate(edges) if edges else np.empty((0, 2), int)
    E = np.unique(np.sort(E, axis=1), axis=0) if len(E) else E.reshape(0, 2)
    return xy_all, owner_all, E.astype(int)
