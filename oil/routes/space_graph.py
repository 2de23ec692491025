"""Per-space graph creation (§7.2.1): steps 1-3 for all spaces of a floor at once, and
step 5 (linking portal nodes to at most k interior nodes, links inside the space)."""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
import shapely

from oil.floorplan.model import Space
from oil.routes.medial_axis import medial_axis_graph
from oil.routes.simplify import (
    CONTOUR_THRESHOLD,
    DP_TOLERANCE,
    MERGE_THRESHOLD,
    Graph,
    buffered,
    simplify_graph,
)
from oil.routes.triangulation import triangulate_spaces

#: §7.2.1 step 5: each portal node links to at most k = 2 interior nodes (Stata corpus).
K_LINKS = 2


def interior_graphs(
    spaces: Sequence[Space],
    *,
    contour_threshold: float = CONTOUR_THRESHOLD,
    merge_threshold: float = MERGE_THRESHOLD,
    dp_tolerance: float = DP_TOLERANCE,
    simplify: bool = True,
    bpolys: np.ndarray | None = None,
    densify: float | None = None,
    smooth: float | None = None,
    prune: bool = False,
    return_raw: bool = False,
) -> tuple[Graph, dict[str, int]]:
    """Steps 1-3 of §7.2.1: interior (medial-axis) graphs of ``spaces``, owner = index into
    ``spaces``. Spaces without a polygon get one node at their centroid.

    Parameters
    ----------
    spaces : sequence of Space
    contour_threshold, merge_threshold, dp_tolerance, simplify, prune
        Of step 3 (:func:`~oil.routes.simplify.simplify_graph`).
    bpolys : ndarray of object, optional
        The spaces' buffered outlines, when the caller has them.
    densify, smooth : float, optional
        Of step 1 (:func:`~oil.routes.triangulation.triangulate_spaces`).
    return_raw : bool, default False
        Also return the raw medial-axis graph (for :func:`route_via_raw`).

    Returns
    -------
    graph : (xy, owner, edges)
    stats : dict of str to int
        Counts of triangles, raw and final nodes and edges.

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> spaces = Building.example().floors[0].spaces  # C, R1, R2, X
    >>> (xy, owner, edges), stats = interior_graphs(spaces, densify=2.0)
    >>> stats["raw_nodes"], stats["nodes"], np.bincount(owner).tolist()
    (56, 18, [2, 6, 6, 4])
    >>> xy[owner == 0].tolist()  # the corridor's axis, from end to end
    [[1.0, 6.0], [19.0, 6.0]]
    """
    owner, tri = triangulate_spaces(spaces, densify, smooth)
    xy, own, edges = medial_axis_graph(owner, tri, len(spaces))
    raw = (xy, own, edges)
    polys = [s.polygon for s in spaces]
    stats = {"triangles": len(tri), "raw_nodes": len(xy), "raw_edges": len(edges)}
    if simplify:
        bp = buffered(polys) if bpolys is None else bpolys
        xy, own, edges = simplify_graph(
            (xy, own, edges),
            polys,
            contour_threshold=contour_threshold,
            merge_threshold=merge_threshold,
            dp_tolerance=dp_tolerance,
            prune=prune,
            bpolys=bp,
        )
    have = np.zeros(len(spaces), bool)
    have[own] = True
    missing = np.flatnonzero(~have)
    if len(missing):
        pts = np.array([_inner_point(spaces[int(i)]) for i in missing]).reshape(-1, 2)
        xy = np.concatenate([xy, pts])
        own = np.concatenate([own, missing])
    order = np.argsort(own, kind="stable")
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    xy, own = xy[order], own[order]
    edges = np.sort(inv[edges], axis=1) if len(edges) else edges.reshape(0, 2)
    edges = np.unique(edges, axis=0) if len(edges) else edges
    stats.update(nodes=len(xy), edges=len(edges))
    if return_raw:
        return (xy, own.astype(int), edges.astype(int)), stats, raw  # type: ignore[return-value]
    return (xy, own.astype(int), edges.astype(int)), stats


def _inner_point(space: Space) -> tuple[float, float]:
    if space.polygon is None:
        return space.centroid
    c = shapely.Point(space.centroid)
    if space.polygon.contains(c):
        return space.centroid
    p = space.polygon.representative_point()
    return float(p.x), float(p.y)


def link_nodes(
    points: np.ndarray,
    space_of_point: np.ndarray,
    xy: np.ndarray,
    owner: np.ndarray,
    bpolys: np.ndarray,
    k: int = K_LINKS,
    candidates: int = 8,
) -> tuple[np.ndarray, np.ndarray]:
    """Step 5 of §7.2.1: link each of ``points`` (P, 2) to at most ``k`` nearest interior
    nodes (``xy``/``owner``) of space ``space_of_point[p]`` such that the link lies inside
    the (buffered) space polygon ``bpolys[space]``. When no candidate is visible, the
    nearest node is linked anyway (reported as ``outside`` by the caller's checks).

    Parameters
    ----------
    points : ndarray, shape (P, 2)
    space_of_point : ndarray of int, shape (P,)
    xy, owner : ndarray
        The interior graph's nodes and their spaces.
    bpolys : ndarray of object
        The spaces' buffered outlines (:func:`~oil.routes.simplify.buffered`).
    k : int, default 2
    candidates : int, default 8
        Nearest nodes tried per point before trying them all.

    Returns
    -------
    pairs : ndarray of int, shape (L, 2)
        (point index, node index) rows.
    visible : ndarray of bool, shape (L,)

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> from oil.routes.simplify import buffered
    >>> spaces = Building.example().floors[0].spaces  # C, R1, R2, X
    >>> (xy, owner, edges), stats = interior_graphs(spaces, densify=2.0)
    >>> door = np.array([[4.0, 5.0]])  # R1's door on the corridor's south wall
    >>> outlines = buffered([s.polygon for s in spaces])
    >>> pairs, visible = link_nodes(door, np.array([0]), xy, owner, outlines)
    >>> xy[pairs[:, 1]].tolist(), visible.tolist()
    ([[1.0, 6.0], [19.0, 6.0]], [True, True])
    """
    P = len(points)
    if P == 0:
        return np.empty((0, 2), int), np.empty(0, bool)
    cand = _nearest_nodes(points, space_of_point, xy, owner, len(bpolys), candidates)
    if cand is None:
        return np.empty((0, 2), int), np.empty(0, bool)
    rp, rn, rr, full = cand
    lines = shapely.linestrings(np.stack([points[rp], xy[rn]], axis=1))
    vis = shapely.covered_by(lines, bpolys[space_of_point[rp]])
    # first k visible per point (rows are grouped by point, ranked by distance)
    sel = np.lexsort((rr, ~vis, rp))
    rp, rn, vis = rp[sel], rn[sel], vis[sel]
    first = np.r_[True, rp[1:] != rp[:-1]]
    grp_start = np.maximum.accumulate(np.where(first, np.arange(len(rp)), 0))
    rank = np.arange(len(rp)) - grp_start
    take = (rank < k) & (vis | (rank == 0))
    # a point whose nearest visible node is beyond the candidates: try all nodes
    has_vis = np.zeros(P, bool)
    has_vis[rp[vis]] = True
    pairs = np.column_stack([rp[take & vis], rn[take & vis]])
    out_vis = [np.ones(len(pairs), bool)]
    out_pairs = [pairs]
    missing = np.setdiff1d(np.unique(rp), np.flatnonzero(has_vis))
    if len(missing):
        more_pairs, more_vis = _link_beyond_candidates(
            points, space_of_point, xy, bpolys, full, missing
        )
        out_pairs += more_pairs
        out_vis += more_vis
    return np.concatenate(out_pairs).astype(int), np.concatenate(out_vis)


_Candidates = list[tuple[np.ndarray, np.ndarray, np.ndarray]]


def _nearest_nodes(
    points: np.ndarray,
    space_of_point: np.ndarray,
    xy: np.ndarray,
    owner: np.ndarray,
    n_spaces: int,
    candidates: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, _Candidates] | None:
    """Per point, its ``candidates`` nearest nodes of its own space: (point, node, rank)
    rows, and per space (points, nodes, distances) for the fallback; None if no point's
    space has a node."""
    order = np.argsort(owner, kind="stable")
    so = owner[order]
    starts = np.searchsorted(so, np.arange(n_spaces))
    ends = np.searchsorted(so, np.arange(n_spaces), side="right")
    req_p, req_n, req_rank = [], [], []
    full: _Candidates = []
    for s in np.unique(space_of_point):
        ps = np.flatnonzero(space_of_point == s)
        nodes = order[starts[s] : ends[s]]
        if len(nodes) == 0:
            continue
        d = np.linalg.norm(points[ps, None, :] - xy[None, nodes, :], axis=2)
        c = min(candidates, len(nodes))
        idx = (
            np.argsort(d, axis=1, kind="stable")[:, :c]
            if c < len(nodes)
            else np.argsort(d, axis=1, kind="stable")
        )
        req_p.append(np.repeat(ps, idx.shape[1]))
        req_n.append(nodes[idx].reshape(-1))
        req_rank.append(np.tile(np.arange(idx.shape[1]), len(ps)))
        full.append((ps, nodes, d))
    if not req_p:
        return None
    return np.concatenate(req_p), np.concatenate(req_n), np.concatenate(req_rank), full


def _link_beyond_candidates(
    points: np.ndarray,
    space_of_point: np.ndarray,
    xy: np.ndarray,
    bpolys: np.ndarray,
    full: _Candidates,
    missing: np.ndarray,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """For the ``missing`` points (no visible node among their candidates), the nearest
    visible node of their space, else the nearest node (not visible): pairs and flags."""
    out_pairs, out_vis = [], []
    for ps, nodes, d in full:
        m = np.isin(ps, missing)
        if not m.any():
            continue
        for pi, row in zip(ps[m], d[m], strict=True):
            o = np.argsort(row, kind="stable")
            ln = shapely.linestrings(
                np.stack([np.repeat(points[pi][None], len(o), 0), xy[nodes[o]]], axis=1)
            )
            v = shapely.covered_by(ln, bpolys[space_of_point[pi]])
            if v.any():
                out_pairs.append(np.array([[pi, nodes[o][np.argmax(v)]]]))
                out_vis.append(np.ones(1, bool))
            else:
                out_pairs.append(np.array([[pi, nodes[o[0]]]]))
                out_vis.append(np.zeros(1, bool))
    return out_pairs, out_vis


def project_links(
    points: np.ndarray,
    space_of_point: np.ndarray,
    xy: np.ndarray,
    owner: np.ndarray,
    edges: np.ndarray,
    bpolys: np.ndarray,
    *,
    snap: float = 0.9,
    candidates: int = 4,
) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray, np.ndarray]:
    """Beyond the thesis (step 5 variant ``link="project"``): link each portal node to the
    foot of its perpendicular on the nearest visible edge of the space graph, splitting that
    edge there (a T junction, as people walk out of a door into a corridor). Feet within
    ``snap`` of an edge end or of another foot on the same edge are shared. Points with no
    visible edge (spaces whose graph is a single node) fall back to the thesis's k-nearest
    links (done by the caller): they are returned in ``unresolved``.

    Parameters
    ----------
    points, space_of_point : ndarray
        As :func:`link_nodes`.
    xy, owner, edges : ndarray
        The interior graph.
    bpolys : ndarray of object
    snap : float, default 0.9
    candidates : int, default 4
        Nearest edges tried per point.

    Returns
    -------
    graph : (xy, owner, edges)
        The grown interior graph.
    links : ndarray of int, shape (L, 2)
        (point index, node index) rows.
    unresolved : ndarray of int
        Points without a visible edge.

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> from oil.routes.simplify import buffered
    >>> spaces = Building.example().floors[0].spaces  # C, R1, R2, X
    >>> (xy, owner, edges), stats = interior_graphs(spaces, densify=2.0)
    >>> door = np.array([[4.0, 5.0]])  # R1's door on the corridor's south wall
    >>> outlines = buffered([s.polygon for s in spaces])
    >>> graph, links, unresolved = project_links(door, np.array([0]), xy, owner, edges, outlines)
    >>> graph[0][links[:, 1]].tolist(), len(graph[0]) - len(xy), unresolved.tolist()
    ([[4.0, 6.0]], 1, [])
    """
    P = len(points)
    if P == 0 or len(edges) == 0:
        return (xy, owner, edges), np.empty((0, 2), int), np.arange(P)
    cand = _candidate_feet(points, space_of_point, xy, owner, edges, candidates)
    if cand is None:
        return (xy, owner, edges), np.empty((0, 2), int), np.arange(P)
    rp, re, rt = _nearest_visible(points, space_of_point, xy, edges, bpolys, *cand)
    unresolved = np.setdiff1d(np.arange(P), rp)
    graph, node = _split_at_feet(xy, owner, edges, re, rt, snap)
    return graph, np.column_stack([rp, node]), unresolved


def _candidate_feet(
    points: np.ndarray,
    space_of_point: np.ndarray,
    xy: np.ndarray,
    owner: np.ndarray,
    edges: np.ndarray,
    candidates: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """For each point, its ``candidates`` nearest edges of its own space's graph: (point,
    edge, distance to the foot, foot's parameter on the edge) rows, or None when no point's
    space has an edge."""
    eo = owner[edges[:, 0]]
    order = np.argsort(eo, kind="stable")
    so = eo[order]
    rp, re, rd, rt = [], [], [], []
    for s in np.unique(space_of_point):
        ps = np.flatnonzero(space_of_point == s)
        lo, hi = np.searchsorted(so, s), np.searchsorted(so, s, side="right")
        es = order[lo:hi]
        if len(es) == 0:
            continue
        a, b = xy[edges[es, 0]], xy[edges[es, 1]]
        d = b - a
        L2 = np.maximum((d * d).sum(1), 1e-18)
        q = points[ps]
        t = np.clip((((q[:, None, :] - a[None]) * d[None]).sum(2)) / L2[None], 0, 1)
        foot = a[None] + t[..., None] * d[None]
        dist = np.linalg.norm(q[:, None, :] - foot, axis=2)
        c = min(candidates, len(es))
        idx = np.argsort(dist, axis=1, kind="stable")[:, :c]
        rp.append(np.repeat(ps, c))
        re.append(es[idx].reshape(-1))
        rd.append(np.take_along_axis(dist, idx, 1).reshape(-1))
        rt.append(np.take_along_axis(t, idx, 1).reshape(-1))
    if not rp:
        return None
    return (np.concatenate(rp), np.concatenate(re), np.concatenate(rd), np.concatenate(rt))


def _nearest_visible(
    points: np.ndarray,
    space_of_point: np.ndarray,
    xy: np.ndarray,
    edges: np.ndarray,
    bpolys: np.ndarray,
    rp: np.ndarray,
    re: np.ndarray,
    rd: np.ndarray,
    rt: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per point, the nearest candidate whose straight link to the foot stays inside the
    space's buffered polygon: (point, edge, foot parameter); points without one are left out."""
    a, b = xy[edges[re, 0]], xy[edges[re, 1]]
    foot = a + rt[:, None] * (b - a)
    vis = shapely.covered_by(
        shapely.linestrings(np.stack([points[rp], foot], axis=1)), bpolys[space_of_point[rp]]
    )
    sel = np.lexsort((rd, ~vis, rp))
    rp, re, rt, vis = rp[sel], re[sel], rt[sel], vis[sel]
    first = np.r_[True, rp[1:] != rp[:-1]] & vis
    return rp[first], re[first], rt[first]


def _split_at_feet(
    xy: np.ndarray,
    owner: np.ndarray,
    edges: np.ndarray,
    re: np.ndarray,
    rt: np.ndarray,
    snap: float,
) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """Feet within ``snap`` of an edge end snapped to it; the other feet split their edge
    (feet within ``snap`` of the previous foot on the same edge share its node). Returns the
    grown graph ``(xy, owner, edges)`` and the node of each foot."""
    elen = np.linalg.norm(xy[edges[re, 1]] - xy[edges[re, 0]], axis=1)
    s_along = rt * elen
    node = np.full(len(re), -1)
    at_a = s_along <= snap
    at_b = ~at_a & (elen - s_along <= snap)
    node[at_a] = edges[re[at_a], 0]
    node[at_b] = edges[re[at_b], 1]
    split = node < 0
    new_xy: list[np.ndarray] = []
    new_owner: list[int] = []
    drop_edge: list[int] = []
    add_edges: list[tuple[int, int]] = []
    n0 = len(xy)
    if split.any():
        si = np.flatnonzero(split)
        si = si[np.lexsort((s_along[si], re[si]))]
        starts = np.flatnonzero(np.r_[True, re[si][1:] != re[si][:-1]])
        ends = np.r_[starts[1:], len(si)]
        for st, en in zip(starts, ends, strict=True):
            grp = si[st:en]
            e = re[grp[0]]
            u, v = edges[e]
            chain = [u]
            last_s = -np.inf
            for g in grp:
                if s_along[g] - last_s < snap and len(chain) > 1:
                    node[g] = chain[-1]
                    continue
                fid = n0 + len(new_xy)
                new_xy.append(xy[u] + rt[g] * (xy[v] - xy[u]))
                new_owner.append(owner[u])
                chain.append(fid)
                node[g] = fid
                last_s = s_along[g]
            chain.append(v)
            drop_edge.append(e)
            add_edges.extend(itertools.pairwise(chain))
    keep = np.ones(len(edges), bool)
    keep[np.asarray(drop_edge, int)] = False
    xy2 = np.concatenate([xy, np.asarray(new_xy, float).reshape(-1, 2)])
    own2 = np.concatenate([owner, np.asarray(new_owner, int)])
    e2 = np.concatenate([edges[keep], np.asarray(add_edges, int).reshape(-1, 2)])
    return (xy2, own2, e2), node


def route_via_raw(
    points: np.ndarray, space_of_point: np.ndarray, graph: Graph, raw: Graph, bpolys: np.ndarray
) -> tuple[Graph, np.ndarray, np.ndarray]:
    """Fallback of step 5 for portal nodes that see no node of the simplified graph (e.g. in
    a narrow dead-end alley whose nodes step 3a removed): walk the *raw* medial axis of the
    space from the nearest raw node the portal sees to the raw node closest (along the raw
    graph plus a visible last hop) to a simplified node, and add that path to the graph.

    Parameters
    ----------
    points, space_of_point : ndarray
        As :func:`link_nodes`.
    graph : (xy, owner, edges)
        The simplified interior graph.
    raw : (xy, owner, edges)
        The raw medial-axis graph (``interior_graphs(..., return_raw=True)``).
    bpolys : ndarray of object

    Returns
    -------
    graph : (xy, owner, edges)
        The grown graph.
    links : ndarray of int, shape (L, 2)
    unresolved : ndarray of int
        Points still without a visible raw node.

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> from oil.routes.simplify import buffered
    >>> spaces = Building.example().floors[0].spaces
    >>> graph, stats, raw = interior_graphs(spaces, densify=2.0, return_raw=True)
    >>> door = np.array([[4.0, 5.0]])
    >>> grown, links, unresolved = route_via_raw(
    ...     door, np.array([0]), graph, raw, buffered([s.polygon for s in spaces]))
    >>> links.tolist(), len(grown[0]) - len(graph[0]), unresolved.tolist()
    ([[0, 18]], 4, [])
    """
    xy, owner, edges = graph
    new_xy: list[np.ndarray] = []
    new_own: list[int] = []
    new_e: list[tuple[int, int]] = []
    links: list[tuple[int, int]] = []
    left: list[int] = []
    for pi in range(len(points)):
        s = int(space_of_point[pi])
        found = _raw_path(points[pi], s, graph, raw, bpolys[s])
        if found is None:
            left.append(pi)
            continue
        path_xy, node = found
        ids = list(range(len(xy) + len(new_xy), len(xy) + len(new_xy) + len(path_xy)))
        new_xy.extend(path_xy)
        new_own.extend([s] * len(path_xy))
        new_e.extend(itertools.pairwise(ids))
        new_e.append((ids[-1], node))
        links.append((pi, ids[0]))
    if new_xy:
        xy = np.concatenate([xy, np.asarray(new_xy)])
        owner = np.concatenate([owner, np.asarray(new_own, int)])
        edges = np.concatenate([edges, np.asarray(new_e, int).reshape(-1, 2)])
    return (xy, owner, edges), np.asarray(links, int).reshape(-1, 2), np.asarray(left, int)


def _raw_path(
    p: np.ndarray, s: int, graph: Graph, raw: Graph, bpoly: shapely.Geometry
) -> tuple[list[np.ndarray], int] | None:
    """The raw medial-axis path of space ``s`` from the raw node nearest ``p`` that ``p``
    sees to the raw node with the cheapest visible hop to a simplified node: the path's
    positions and that simplified node; None without such a path."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra
    from scipy.spatial import cKDTree

    xy, owner, _ = graph
    rxy, rown, redges = raw
    R = np.flatnonzero(rown == s)
    S = np.flatnonzero(owner == s)
    if len(R) == 0 or len(S) == 0:
        return None
    seg = shapely.linestrings(np.stack([np.repeat(p[None], len(R), 0), rxy[R]], axis=1))
    vis = shapely.covered_by(seg, bpoly)
    if not vis.any():
        return None
    d0 = np.linalg.norm(rxy[R] - p, axis=1)
    r0 = int(np.flatnonzero(vis)[np.argmin(np.where(vis, d0, np.inf)[vis])])
    local = {int(g): k for k, g in enumerate(R)}
    m = np.isin(redges, R).all(1)
    le = np.array([[local[int(a)], local[int(b)]] for a, b in redges[m]], int).reshape(-1, 2)
    w = np.linalg.norm(rxy[R[le[:, 0]]] - rxy[R[le[:, 1]]], axis=1) if len(le) else []
    A = coo_matrix(
        (np.r_[w, w], (np.r_[le[:, 0], le[:, 1]], np.r_[le[:, 1], le[:, 0]])),
        shape=(len(R), len(R)),
    ).tocsr()
    dists, preds = dijkstra(A, indices=[r0], return_predecessors=True)
    dist, pred = dists[0], preds[0]
    dn, jq = cKDTree(xy[S]).query(rxy[R])
    jn = np.asarray(jq)
    hop = shapely.linestrings(np.stack([rxy[R], xy[S[jn]]], axis=1))
    ok = shapely.covered_by(hop, bpoly) & np.isfinite(dist)
    if not ok.any():
        return None
    rk = int(np.argmin(np.where(ok, dist + dn, np.inf)))
    path = [rk]
    while path[-1] != r0:
        path.append(int(pred[path[-1]]))
    return [rxy[R[k]] for k in path[::-1]], int(S[jn[rk]])
