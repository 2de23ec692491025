"""Step 3 of §7.2.1: simplification of the raw medial-axis graphs, all spaces at once.

(a) remove nodes closer than ``contour_threshold`` to the space contour (thesis: 2 ft);
(b) recursively merge nodes closer than ``merge_threshold`` to each other;
(c) simplify chains of degree-2 nodes with Douglas-Peucker (``dp_tolerance``).

The thesis requires that simplification never disconnects or empties a space's graph
(§7.2.1, "the simplification steps must not proceed in such cases"). Here: in (a) each
blob of removed nodes is bridged by joining the kept nodes around it (when the straight
segment stays inside the space), and the step is undone for any space whose graph would
become empty or split into more components; (b) merges (contractions) and (c) chain
shortcuts never disconnect; a merge or shortcut whose new segments would leave the space is
skipped.

The graph is ``(xy, owner, edges)``: node positions (N, 2), owning space index (N,), and
undirected intra-space edges (M, 2).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from shapely.geometry import Polygon

FT = 0.3048
#: §7.2.1 step 3a: 2 ft for the Stata map.
CONTOUR_THRESHOLD = 2 * FT
#: §7.2.1 step 3b (the thesis gives no figure): 3 ft.
MERGE_THRESHOLD = 3 * FT
#: §7.2.1 step 3c, Douglas-Peucker tolerance (no figure in the thesis): 1 ft.
DP_TOLERANCE = 1 * FT

Graph = tuple[np.ndarray, np.ndarray, np.ndarray]


def components(n: int, edges: np.ndarray) -> np.ndarray:
    """Connected-component label of each of ``n`` nodes.

    Parameters
    ----------
    n : int
        Number of nodes.
    edges : array (E, 2) of int
        Undirected edges as node pairs.

    Returns
    -------
    array (n,) of int
        Labels 0, 1, ... in order of each component's lowest node.

    Examples
    --------
    >>> components(5, np.array([[0, 1], [1, 2], [3, 4]])).tolist()
    [0, 0, 0, 1, 1]
    """
    if n == 0:
        return np.empty(0, int)
    m = (
        coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
        if len(edges)
        else coo_matrix((n, n))
    )
    return connected_components(m, directed=False)[1]


def components_per_owner(owner: np.ndarray, edges: np.ndarray, n_spaces: int) -> np.ndarray:
    """Number of connected components of each space's graph (0 if it has no node).

    Parameters
    ----------
    owner : array (n,) of int
        The space of each node.
    edges : array (E, 2) of int
        Undirected edges as node pairs.
    n_spaces : int
        Number of spaces.

    Returns
    -------
    array (n_spaces,) of int

    Examples
    --------
    Space 0 has nodes 0-2 with one edge (two parts), space 1 nodes 3-4 joined, space 2 none:

    >>> owner = np.array([0, 0, 0, 1, 1])
    >>> components_per_owner(owner, np.array([[0, 1], [3, 4]]), 3).tolist()
    [2, 1, 0]
    """
    lab = components(len(owner), edges)
    if len(owner) == 0:
        return np.zeros(n_spaces, int)
    pairs = np.unique(np.column_stack([owner, lab]), axis=0)
    return np.bincount(pairs[:, 0], minlength=n_spaces)


def _clean_edges(edges: np.ndarray) -> np.ndarray:
    if len(edges) == 0:
        return np.empty((0, 2), int)
    e = np.sort(edges, axis=1)
    e = e[e[:, 0] != e[:, 1]]
    return np.unique(e, axis=0).astype(int) if len(e) else np.empty((0, 2), int)


def _compact(xy: np.ndarray, owner: np.ndarray, edges: np.ndarray, keep: np.ndarray) -> Graph:
    new = np.full(len(xy), -1)
    new[keep] = np.arange(keep.sum())
    e = new[edges] if len(edges) else edges
    e = e[(e >= 0).all(1)] if len(e) else e
    return xy[keep], owner[keep], _clean_edges(e)


def _inside(a: np.ndarray, b: np.ndarray, polys: np.ndarray) -> np.ndarray:
    """Segments a→b covered by the (slightly buffered) polygons ``polys`` (element-wise)."""
    if len(a) == 0:
        return np.zeros(0, bool)
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    return shapely.covered_by(lines, polys)


def buffered(polygons: Sequence[Polygon | None], eps: float = 1e-6) -> np.ndarray:
    """Polygons grown by ``eps`` (for robust 'segment inside the space' tests), prepared.

    Parameters
    ----------
    polygons : sequence of shapely.Polygon or None
        None becomes an empty polygon.
    eps : float, default 1e-6
        Metres.

    Returns
    -------
    ndarray of object
        The grown polygons, prepared for repeated predicates.

    Examples
    --------
    >>> room = Polygon([(0, 0), (4, 0), (4, 2), (0, 2)])
    >>> grown = buffered([room, None])
    >>> grown[0].covers(room.exterior), grown[1].is_empty
    (True, True)
    """
    arr = np.array([p if p is not None else Polygon() for p in polygons], dtype=object)
    out = shapely.buffer(arr, eps, quad_segs=1, join_style="mitre")
    shapely.prepare(out)
    return out


def remove_near_contour(
    graph: Graph,
    polygons: Sequence[Polygon | None],
    bpolys: np.ndarray,
    threshold: float = CONTOUR_THRESHOLD,
) -> Graph:
    """§7.2.1 step 3a: drop nodes nearer than ``threshold`` to their space's contour,
    guarded so no space's graph empties or splits.

    Parameters
    ----------
    graph : (xy, owner, edges)
        Node positions (N, 2), owning space index (N,), undirected edges (M, 2).
    polygons : sequence of shapely.Polygon or None
        The spaces' outlines; ``bpolys`` the same, :func:`buffered`.
    threshold : float, default 2 ft

    Returns
    -------
    (xy, owner, edges)

    Examples
    --------
    >>> room = [Polygon([(0, 0), (4, 0), (4, 2), (0, 2)])]
    >>> xy = np.array([(0.2, 1), (1, 1), (2, 1), (3, 1), (3.8, 1)])
    >>> graph = (xy, np.zeros(5, int), np.array([[0, 1], [1, 2], [2, 3], [3, 4]]))
    >>> remove_near_contour(graph, room, buffered(room), 0.5)[0].tolist()
    [[1.0, 1.0], [2.0, 1.0], [3.0, 1.0]]
    >>> len(remove_near_contour(graph, room, buffered(room), 1.5)[0])  # would empty: undone
    5
    """
    xy, owner, edges = graph
    if len(xy) == 0 or threshold <= 0:
        return graph
    n_spaces = len(polygons)
    rings = np.array(
        [shapely.boundary(p) if p is not None else None for p in polygons], dtype=object
    )
    dist = shapely.distance(shapely.points(xy), rings[owner])
    drop = np.nan_to_num(dist, nan=np.inf) < threshold
    if not drop.any():
        return graph
    before = components_per_owner(owner, edges, n_spaces)
    all_edges = _bridge_blobs(xy, owner, edges, drop, bpolys)
    return _undo_where_broken(xy, owner, edges, all_edges, ~drop, before)


def _bridge_blobs(
    xy: np.ndarray, owner: np.ndarray, edges: np.ndarray, drop: np.ndarray, bpolys: np.ndarray
) -> np.ndarray:
    """``edges`` plus, for every blob of dropped nodes, edges joining the kept nodes around
    it (those whose segment stays inside the space)."""
    n = len(xy)
    dd = drop[edges]
    inner = edges[dd.all(1)]
    blob = components(n, inner)
    cross = edges[dd[:, 0] ^ dd[:, 1]]
    kept_end = np.where(drop[cross[:, 0]], cross[:, 1], cross[:, 0])
    drop_end = np.where(drop[cross[:, 0]], cross[:, 0], cross[:, 1])
    pairs = np.unique(np.column_stack([blob[drop_end], kept_end]), axis=0)
    new_edges = []
    if len(pairs):
        starts = np.flatnonzero(np.r_[True, pairs[1:, 0] != pairs[:-1, 0]])
        ends = np.r_[starts[1:], len(pairs)]
        for s, e in zip(starts, ends, strict=True):
            if e - s < 2:
                continue
            ks = pairs[s:e, 1]
            i, j = np.triu_indices(len(ks), 1)
            new_edges.append(np.column_stack([ks[i], ks[j]]))
    if not new_edges:
        return edges
    ne = np.concatenate(new_edges)
    ok = _inside(xy[ne[:, 0]], xy[ne[:, 1]], bpolys[owner[ne[:, 0]]])
    return np.concatenate([edges, ne[ok]])


def _undo_where_broken(
    xy: np.ndarray,
    owner: np.ndarray,
    edges: np.ndarray,
    all_edges: np.ndarray,
    keep: np.ndarray,
    before: np.ndarray,
) -> Graph:
    """The graph with the dropped nodes removed, except in spaces whose graph would empty or
    split into more components than ``before``: there the step is undone."""
    n_spaces = len(before)
    cand = _compact(xy, owner, all_edges, keep)
    after = components_per_owner(cand[1], cand[2], n_spaces)
    bad = (after == 0) | (after > before)
    bad &= before > 0
    if bad.any():
        keep = keep | bad[owner]
        cand = _compact(
            xy,
            owner,
            _clean_edges(
                np.concatenate(
                    [edges, all_edges[len(edges) :][~bad[owner[all_edges[len(edges) :, 0]]]]]
                )
                if len(all_edges) > len(edges)
                else edges
            ),
            keep,
        )
    return cand


def merge_close(
    graph: Graph, bpolys: np.ndarray, threshold: float = MERGE_THRESHOLD, max_rounds: int = 20
) -> Graph:
    """§7.2.1 step 3b: repeatedly merge the closest pairs of nodes of a space within
    ``threshold`` (a greedy matching per round) into their midpoint, until none is left.
    A merge whose node or re-routed edges would leave the space is skipped.

    Parameters
    ----------
    graph : (xy, owner, edges)
        Node positions (N, 2), owning space index (N,), undirected edges (M, 2).
    bpolys : ndarray of object
        The spaces' outlines, :func:`buffered`.
    threshold : float, default 3 ft
    max_rounds : int, default 20

    Returns
    -------
    (xy, owner, edges)

    Examples
    --------
    >>> room = buffered([Polygon([(0, 0), (4, 0), (4, 2), (0, 2)])])
    >>> xy = np.array([(1, 1), (1.5, 1), (3, 1)])
    >>> merged = merge_close((xy, np.zeros(3, int), np.array([[0, 1], [1, 2]])), room, 0.9)
    >>> merged[0].tolist(), merged[2].tolist()
    ([[1.25, 1.0], [3.0, 1.0]], [[0, 1]])
    """
    xy, owner, edges = graph
    if threshold <= 0:
        return graph
    for _ in range(max_rounds):
        if len(xy) < 2:
            break
        tree = cKDTree(xy)
        pairs = tree.query_pairs(threshold, output_type="ndarray")
        if len(pairs) == 0:
            break
        pairs = pairs[owner[pairs[:, 0]] == owner[pairs[:, 1]]]
        if len(pairs) == 0:
            break
        d = np.linalg.norm(xy[pairs[:, 0]] - xy[pairs[:, 1]], axis=1)
        order = np.lexsort((pairs[:, 1], pairs[:, 0], d))
        pairs = pairs[order]
        used = np.zeros(len(xy), bool)
        chosen = []
        for i, j in pairs:
            if used[i] or used[j]:
                continue
            used[i] = used[j] = True
            chosen.append((i, j))
        ch = np.asarray(chosen, dtype=int)
        mid = (xy[ch[:, 0]] + xy[ch[:, 1]]) / 2
        # check: every edge of i or j re-routed to the midpoint stays inside the space
        target = np.arange(len(xy))
        target[ch[:, 1]] = ch[:, 0]
        new_xy = xy.copy()
        new_xy[ch[:, 0]] = mid
        e2 = target[edges]
        moved = np.zeros(len(xy), bool)
        moved[ch[:, 0]] = True
        test = moved[e2].any(1) & (e2[:, 0] != e2[:, 1])
        ok_pair = np.ones(len(xy), bool)
        if test.any():
            te = e2[test]
            ins = _inside(new_xy[te[:, 0]], new_xy[te[:, 1]], bpolys[owner[te[:, 0]]])
            bad_nodes = np.unique(te[~ins].reshape(-1))
            ok_pair[bad_nodes] = False
        good = ok_pair[ch[:, 0]]
        if not good.any():
            break
        ch = ch[good]
        target = np.arange(len(xy))
        target[ch[:, 1]] = ch[:, 0]
        xy = xy.copy()
        xy[ch[:, 0]] = (xy[ch[:, 0]] + xy[ch[:, 1]]) / 2
        keep = np.ones(len(xy), bool)
        keep[ch[:, 1]] = False
        xy, owner, edges = _compact(xy, owner, target[edges], keep)
    return xy, owner, edges


def _dp(points: np.ndarray, tol: float) -> np.ndarray:
    """Douglas-Peucker [133]: indices of the points kept (first and last always)."""
    n = len(points)
    keep = np.zeros(n, bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        s, e = stack.pop()
        if e - s < 2:
            continue
        a, b = points[s], points[e]
        seg = points[s + 1 : e] - a
        d = b - a
        L = np.hypot(*d)
        if L < 1e-12:
            dist = np.hypot(seg[:, 0], seg[:, 1])
        else:
            dist = np.abs(seg[:, 0] * d[1] - seg[:, 1] * d[0]) / L
        k = int(np.argmax(dist))
        if dist[k] > tol:
            m = s + 1 + k
            keep[m] = True
            stack.append((s, m))
            stack.append((m, e))
    return np.flatnonzero(keep)


def chains(n: int, edges: np.ndarray) -> list[list[int]]:
    """Maximal chains through degree-2 nodes, as node sequences whose ends have degree != 2
    (or, for a pure cycle, start and end at the same node).

    Parameters
    ----------
    n : int
        Number of nodes.
    edges : ndarray of int, shape (M, 2)

    Returns
    -------
    list of list of int

    Examples
    --------
    >>> chains(5, np.array([[0, 1], [1, 2], [2, 3], [2, 4]]))  # a T: three chains
    [[0, 1, 2], [2, 3], [2, 4]]
    >>> chains(3, np.array([[0, 1], [1, 2], [2, 0]]))
    [[0, 1, 2, 0]]
    """
    adj: list[list[int]] = [[] for _ in range(n)]
    for i, j in edges:
        adj[i].append(int(j))
        adj[j].append(int(i))
    deg = np.array([len(a) for a in adj])
    seen_edge: set[tuple[int, int]] = set()
    out: list[list[int]] = []
    starts = [i for i in range(n) if deg[i] != 2 and deg[i] > 0]
    for s in starts:
        for nb in sorted(adj[s]):
            if (min(s, nb), max(s, nb)) in seen_edge:
                continue
            path = [s, nb]
            seen_edge.add((min(s, nb), max(s, nb)))
            prev, cur = s, nb
            while deg[cur] == 2:
                nxt = adj[cur][0] if adj[cur][0] != prev else adj[cur][1]
                key = (min(cur, nxt), max(cur, nxt))
                if key in seen_edge:
                    break
                seen_edge.add(key)
                path.append(nxt)
                prev, cur = cur, nxt
            out.append(path)
    # pure cycles (every node degree 2)
    for s in range(n):
        if deg[s] != 2:
            continue
        nb = min(adj[s])
        if (min(s, nb), max(s, nb)) in seen_edge:
            continue
        path = [s, nb]
        seen_edge.add((min(s, nb), max(s, nb)))
        prev, cur = s, nb
        while cur != s:
            nxt = adj[cur][0] if adj[cur][0] != prev else adj[cur][1]
            key = (min(cur, nxt), max(cur, nxt))
            if key in seen_edge:
                break
            seen_edge.add(key)
            path.append(nxt)
            prev, cur = cur, nxt
        out.append(path)
    return out


def douglas_peucker_chains(
    graph: Graph, bpolys: np.ndarray, tolerance: float = DP_TOLERANCE
) -> Graph:
    """§7.2.1 step 3c: replace every chain of degree-2 nodes by its Douglas-Peucker
    simplification; a shortcut leaving the space keeps the chain's original nodes there.

    Parameters
    ----------
    graph : (xy, owner, edges)
        Node positions (N, 2), owning space index (N,), undirected edges (M, 2).
    bpolys : ndarray of object
        The spaces' outlines, :func:`buffered`.
    tolerance : float, default 1 ft

    Returns
    -------
    (xy, owner, edges)

    Examples
    --------
    >>> room = buffered([Polygon([(0, 0), (4, 0), (4, 2), (0, 2)])])
    >>> xy = np.array([(0.2, 1), (1, 1), (2, 1.05), (3, 1), (3.8, 1)])
    >>> graph = (xy, np.zeros(5, int), np.array([[0, 1], [1, 2], [2, 3], [3, 4]]))
    >>> simple = douglas_peucker_chains(graph, room, 0.1)
    >>> simple[0].tolist(), simple[2].tolist()
    ([[0.2, 1.0], [3.8, 1.0]], [[0, 1]])
    """
    xy, owner, edges = graph
    if tolerance <= 0 or len(edges) == 0:
        return graph
    keep = np.ones(len(xy), bool)
    removed_edges: list[tuple[int, int]] = []
    added: list[tuple[int, int]] = []
    cand_a, cand_b, cand_chain = [], [], []
    ch_list = chains(len(xy), edges)
    simplified = []
    for ci, path in enumerate(ch_list):
        if len(path) < 3:
            continue
        cyc = path[0] == path[-1]
        pts = xy[path]
        kept = _dp(pts, tolerance)
        if cyc and len(kept) < 4:  # keep a cycle a cycle (at least a triangle)
            extra = np.linspace(0, len(path) - 1, 4).round().astype(int)
            kept = np.unique(np.r_[kept, extra])
        if len(kept) == len(path):
            continue
        simplified.append((ci, kept))
        for u, v in itertools.pairwise(kept):
            cand_a.append(path[u])
            cand_b.append(path[v])
            cand_chain.append(ci)
    if not simplified:
        return graph
    ca, cb, cc = np.array(cand_a), np.array(cand_b), np.array(cand_chain)
    ok = _inside(xy[ca], xy[cb], bpolys[owner[ca]])
    bad_chain = set(cc[~ok].tolist())
    for ci, kept in simplified:
        if ci in bad_chain:
            continue
        path = ch_list[ci]
        inner = set(range(len(path))) - set(kept.tolist())
        for k in inner:
            keep[path[k]] = False
        for u, v in itertools.pairwise(kept):
            added.append((path[u], path[v]))
        removed_edges.extend((path[k], path[k + 1]) for k in range(len(path) - 1))
    e = np.concatenate([edges, np.array(added, dtype=int).reshape(-1, 2)])
    return _compact(xy, owner, e, keep)


def prune_spurs(
    graph: Graph, polygons: Sequence[Polygon | None], tolerance: float = 0.05, max_rounds: int = 50
) -> Graph:
    """Beyond the thesis: repeatedly remove leaves that are closer to the contour than their
    neighbour (by more than ``tolerance``): the medial-axis branches running into convex
    corners, which no one walks. A leaf of a two-node graph is removed only if it is the one
    nearer the contour, so no space's graph empties; removing a leaf never disconnects.

    Parameters
    ----------
    graph : (xy, owner, edges)
        Node positions (N, 2), owning space index (N,), undirected edges (M, 2).
    polygons : sequence of shapely.Polygon or None
    tolerance : float, default 0.05
        Metres by which the neighbour must be clearer.
    max_rounds : int, default 50

    Returns
    -------
    (xy, owner, edges)

    Examples
    --------
    A hall's axis with a spur into its south wall:

    >>> hall = [Polygon([(0, 0), (10, 0), (10, 2), (0, 2)])]
    >>> xy = np.array([(1, 1), (5, 1), (9, 1), (5, 0.2)])
    >>> graph = (xy, np.zeros(4, int), np.array([[0, 1], [1, 2], [1, 3]]))
    >>> prune_spurs(graph, hall)[0].tolist()
    [[1.0, 1.0], [5.0, 1.0], [9.0, 1.0]]
    """
    xy, owner, edges = graph
    if len(edges) == 0:
        return graph
    rings = np.array(
        [shapely.boundary(p) if p is not None else None for p in polygons], dtype=object
    )
    clear = np.nan_to_num(shapely.distance(shapely.points(xy), rings[owner]), nan=np.inf)
    alive = np.ones(len(xy), bool)
    e = edges.copy()
    for _ in range(max_rounds):
        if len(e) == 0:
            break
        deg = np.bincount(e.reshape(-1), minlength=len(xy))
        leaf_a = deg[e[:, 0]] == 1
        leaf_b = deg[e[:, 1]] == 1
        rm = np.zeros(len(xy), bool)
        # leaf at end 0 whose neighbour (end 1) is clearer
        ca = leaf_a & (clear[e[:, 0]] < clear[e[:, 1]] - tolerance)
        cb = leaf_b & (clear[e[:, 1]] < clear[e[:, 0]] - tolerance)
        rm[e[ca, 0]] = True
        rm[e[cb, 1]] = True
        if not rm.any():
            break
        alive &= ~rm
        e = e[~rm[e].any(1)]
    return _compact(xy, owner, e, alive)


def smooth_chains(
    graph: Graph, bpolys: np.ndarray, iterations: int = 10, weight: float = 0.5
) -> Graph:
    """Beyond the thesis: Laplacian smoothing of degree-2 nodes (each moves towards the
    mean of its two neighbours, ``iterations`` times), which removes the zigzag that fan
    triangulations at reflex corners leave in the medial axis; Douglas-Peucker then keeps
    few nodes. A node whose move would take it or its edges out of the space stays put.

    Parameters
    ----------
    graph : (xy, owner, edges)
        Node positions (N, 2), owning space index (N,), undirected edges (M, 2).
    bpolys : ndarray of object
        The spaces' outlines, :func:`buffered`.
    iterations : int, default 10
    weight : float, default 0.5
        How far a node moves towards its neighbours' mean in one iteration.

    Returns
    -------
    (xy, owner, edges)

    Examples
    --------
    >>> hall = buffered([Polygon([(0, 0), (10, 0), (10, 2), (0, 2)])])
    >>> xy = np.array([(1, 1), (2, 1.4), (3, 0.6), (4, 1.4), (5, 1)])  # a zigzag
    >>> graph = (xy, np.zeros(5, int), np.array([[0, 1], [1, 2], [2, 3], [3, 4]]))
    >>> float(np.abs(smooth_chains(graph, hall)[0][:, 1] - 1).max().round(2))
    0.02
    """
    xy, owner, edges = graph
    if len(edges) == 0 or iterations <= 0:
        return graph
    n = len(xy)
    deg = np.bincount(edges.reshape(-1), minlength=n)
    mob = deg == 2
    if not mob.any():
        return graph
    # the two neighbours of each degree-2 node
    both = np.concatenate([edges, edges[:, ::-1]])
    both = both[mob[both[:, 0]]]
    both = both[np.argsort(both[:, 0], kind="stable")]
    nodes = both[0::2, 0]
    nb = np.column_stack([both[0::2, 1], both[1::2, 1]])
    new = xy.copy()
    for _ in range(iterations):
        target = new[nb].mean(axis=1)
        new[nodes] = (1 - weight) * new[nodes] + weight * target
    # validate: moved nodes and all edges touching them must stay inside
    for _ in range(3):
        moved = np.flatnonzero(np.any(new != xy, axis=1))
        if len(moved) == 0:
            break
        touch = np.isin(edges, moved).any(1)
        te = edges[touch]
        ok = _inside(new[te[:, 0]], new[te[:, 1]], bpolys[owner[te[:, 0]]])
        bad = np.unique(te[~ok].reshape(-1))
        if len(bad) == 0:
            break
        new[bad] = xy[bad]
    return new, owner, edges


def simplify_graph(
    graph: Graph,
    polygons: Sequence[Polygon | None],
    *,
    contour_threshold: float = CONTOUR_THRESHOLD,
    merge_threshold: float = MERGE_THRESHOLD,
    dp_tolerance: float = DP_TOLERANCE,
    prune: bool = True,
    bpolys: np.ndarray | None = None,
) -> Graph:
    """Steps 3a-3c of §7.2.1 in order (with ``prune``, beyond the thesis, spur pruning and
    chain smoothing before 3c).

    Parameters
    ----------
    graph : (xy, owner, edges)
        Node positions (N, 2), owning space index (N,), undirected edges (M, 2).
    polygons : sequence of shapely.Polygon or None
    contour_threshold, merge_threshold, dp_tolerance : float
        Of steps 3a, 3b and 3c (2, 3 and 1 ft by default).
    prune : bool, default True
    bpolys : ndarray of object, optional
        ``buffered(polygons)``, when the caller has it.

    Returns
    -------
    (xy, owner, edges)

    Examples
    --------
    >>> from oil.routes.medial_axis import medial_axis_graph
    >>> from oil.routes.triangulation import triangulate_polygons
    >>> hall = [Polygon([(0, 0), (10, 0), (10, 2), (0, 2)])]
    >>> raw = medial_axis_graph(*triangulate_polygons(hall, 2.0), 1)
    >>> xy, owner, edges = simplify_graph(raw, hall)
    >>> len(raw[0]), xy.tolist(), edges.tolist()
    (9, [[1.0, 1.0], [9.0, 1.0]], [[0, 1]])
    """
    bp = buffered(polygons) if bpolys is None else bpolys
    g = remove_near_contour(graph, polygons, bp, contour_threshold)
    g = merge_close(g, bp, merge_threshold)
    if prune:
        g = prune_spurs(g, polygons)
        g = smooth_chains(g, bp)
    g = douglas_peucker_chains(g, bp, dp_tolerance)
    return g
