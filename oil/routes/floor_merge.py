"""Intra-floor graph merge and refinement (§7.2.2).

* Matching horizontal portal nodes of adjacent spaces are merged into one node shared by
  both spaces: explicit portal nodes (doors) of the two directions within
  ``match_tolerance`` of each other become one; an implicit boundary is represented once,
  by the nodes of its canonical side (the side with positions; of two, the smaller space —
  its contour follows the shared boundary most closely — then by name). A portal pair with no
  position on either side gets one node in the middle of the shortest line between the two
  polygons.
* Subgraphs of Inaccessible spaces are removed (with the portal nodes into them).
* Missing straight-line edges between nodes of adjacent spaces are added: for every portal
  node, each pair of interior nodes it links on either side is joined directly when the
  straight segment stays inside the two spaces and the detour through the portal node is
  longer than ``(1 + detour)`` times the straight segment.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from scipy.spatial import cKDTree

from oil.floorplan.model import Portal, Space
from oil.routes.portals import PortalNodes

#: explicit portal nodes of the two directions closer than this (m) are the same door
MATCH_TOLERANCE = 1.0
#: minimum relative detour for adding a straight-line edge (§7.2.2 step 2)
DETOUR = 0.05


def merge_portal_nodes(
    nodes: PortalNodes,
    spaces: Sequence[Space],
    index: dict[str, int],
    positionless: Sequence[Portal],
    match_tolerance: float = MATCH_TOLERANCE,
) -> PortalNodes:
    """Merge the two directions' portal nodes; result: one node per physical portal
    position, ``source``/``target`` = its two spaces (canonical order).

    Parameters
    ----------
    nodes : PortalNodes
        From :func:`~oil.routes.portals.portal_nodes`, with its ``positionless`` portals.
    spaces : sequence of Space
    index : dict of str to int
    positionless : sequence of Portal
    match_tolerance : float, default 1.0
        Explicit nodes of the two directions closer than this (m) are the same door.

    Returns
    -------
    PortalNodes

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> from oil.routes.portals import portal_nodes
    >>> b = Building.example()
    >>> spaces = b.floors[0].spaces
    >>> index = {s.name: i for i, s in enumerate(spaces)}
    >>> nodes, positionless = portal_nodes(spaces, index, b.portals())
    >>> doors = merge_portal_nodes(nodes, spaces, index, positionless)
    >>> len(nodes), len(doors), doors.xy.tolist()
    (8, 4, [[4.0, 5.0], [14.0, 5.0], [6.5, 7.0], [8.0, 2.5]])
    """
    area = np.array([s.polygon.area if s.polygon is not None else 0.0 for s in spaces])
    a, b = nodes.source, nodes.target
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    keep = np.ones(len(nodes), bool)
    xy = nodes.xy.copy()
    pair_ids = np.unique(np.column_stack([lo, hi]), axis=0) if len(nodes) else np.empty((0, 2), int)
    key = lo * (len(spaces) + 1) + hi
    for s, t in pair_ids:
        m = key == s * (len(spaces) + 1) + t
        for kind in ("implicit", "explicit"):
            mk = np.flatnonzero(m & (nodes.kind == kind))
            if len(mk) == 0:
                continue
            side_s = mk[a[mk] == s]
            side_t = mk[a[mk] == t]
            if len(side_s) == 0 or len(side_t) == 0:
                continue
            canon_s = (area[s], spaces[s].name) <= (area[t], spaces[t].name)
            keepers, others = (side_s, side_t) if canon_s else (side_t, side_s)
            if kind == "implicit":
                keep[others] = False
            else:
                tree = cKDTree(xy[keepers])
                d, jq = tree.query(xy[others], distance_upper_bound=match_tolerance)
                j = np.asarray(jq)
                hit = np.isfinite(d)
                keep[others[hit]] = False
                xy[keepers[j[hit]]] = (xy[keepers[j[hit]]] + xy[others[hit]]) / 2
    out = PortalNodes(xy[keep], a[keep], b[keep], nodes.kind[keep])
    return _with_positionless(out, spaces, index, positionless)


def _with_positionless(
    out: PortalNodes, spaces: Sequence[Space], index: dict[str, int], positionless: Sequence[Portal]
) -> PortalNodes:
    """``out`` plus a node for every pair of spaces joined only by portals without a
    position: half-way along the shortest line between the two spaces."""
    have = set(
        zip(
            np.minimum(out.source, out.target).tolist(),
            np.maximum(out.source, out.target).tolist(),
            strict=True,
        )
    )
    extra_xy, extra_s, extra_t, extra_k = [], [], [], []
    for p in sorted(positionless, key=lambda q: (q.source, q.target, q.kind.value)):
        s, t = index.get(p.source), index.get(p.target)
        if s is None or t is None:
            continue
        k = (min(s, t), max(s, t))
        if k in have:
            continue
        have.add(k)
        ps, pt = spaces[s].polygon, spaces[t].polygon
        if ps is None or pt is None:
            c = (np.asarray(spaces[s].centroid) + np.asarray(spaces[t].centroid)) / 2
        else:
            line = shapely.shortest_line(ps, pt)
            c = shapely.get_coordinates(line).mean(axis=0)
        extra_xy.append(c)
        extra_s.append(s)
        extra_t.append(t)
        extra_k.append(p.kind.value)
    if extra_xy:
        out = PortalNodes(
            np.concatenate([out.xy, np.asarray(extra_xy).reshape(-1, 2)]),
            np.r_[out.source, extra_s].astype(int),
            np.r_[out.target, extra_t].astype(int),
            np.r_[out.kind, np.asarray(extra_k, dtype=object)],
        )
    return out


def straight_edges(
    xy: np.ndarray,
    links: np.ndarray,
    link_space: np.ndarray,
    bpolys: np.ndarray,
    detour: float = DETOUR,
    max_offset: float = np.inf,
) -> np.ndarray:
    """§7.2.2 step 2. ``links``: (L, 2) rows (implicit portal node, interior node),
    ``link_space`` the space of the interior node. Returns new (interior, interior) edges
    across adjacent spaces: the segment stays inside the two spaces and passes within
    ``max_offset`` of the portal node (so it crosses the traversable stretch).

    Parameters
    ----------
    xy : ndarray, shape (N, 2)
    links, link_space : ndarray of int, shape (L, 2) and (L,)
    bpolys : ndarray of object
        The spaces' buffered outlines (:func:`~oil.routes.simplify.buffered`).
    detour : float, default 0.05
        Relative detour through the portal node above which an edge is added.
    max_offset : float, default inf

    Returns
    -------
    ndarray of int, shape (E, 2)

    Examples
    --------
    >>> from shapely.geometry import Polygon
    >>> from oil.routes.simplify import buffered
    >>> areas = buffered([Polygon([(0, 0), (5, 0), (5, 3), (0, 3)]),
    ...                   Polygon([(5, 0), (10, 0), (10, 3), (5, 3)])])
    >>> links, link_space = np.array([[0, 1], [0, 2]]), np.array([0, 1])  # 10 % detour:
    >>> straight_edges(np.array([[5, 0.1], [2, 1.5], [8, 1.5]]), links, link_space, areas).tolist()
    [[1, 2]]
    >>> straight_edges(np.array([[5, 1.4], [2, 1.5], [8, 1.5]]), links, link_space, areas).tolist()
    []
    """
    if len(links) == 0:
        return np.empty((0, 2), int)
    order = np.lexsort((links[:, 1], links[:, 0]))
    L, S = links[order], link_space[order]
    starts = np.flatnonzero(np.r_[True, L[1:, 0] != L[:-1, 0]])
    ends = np.r_[starts[1:], len(L)]
    cand = []
    for st, en in zip(starts, ends, strict=True):
        if en - st < 2:
            continue
        i, j = np.triu_indices(en - st, 1)
        i, j = i + st, j + st
        diff = S[i] != S[j]
        if diff.any():
            cand.append(
                np.column_stack(
                    [L[i[diff], 0], L[i[diff], 1], L[j[diff], 1], S[i[diff]], S[j[diff]]]
                )
            )
    if not cand:
        return np.empty((0, 2), int)
    c = np.concatenate(cand)
    p, u, v, su, sv = c.T
    direct = np.linalg.norm(xy[u] - xy[v], axis=1)
    via = np.linalg.norm(xy[u] - xy[p], axis=1) + np.linalg.norm(xy[p] - xy[v], axis=1)
    c = c[via > (1 + detour) * np.maximum(direct, 1e-9)]
    if len(c) == 0:
        return np.empty((0, 2), int)
    p, u, v, su, sv = c.T
    lines = np.asarray(shapely.linestrings(np.stack([xy[u], xy[v]], axis=1)))
    near = shapely.distance(lines, shapely.points(xy[p])) <= max_offset
    c, lines = c[near], lines[near]
    if len(c) == 0:
        return np.empty((0, 2), int)
    p, u, v, su, sv = c.T
    # inside the union of the two spaces: the parts outside one must be inside the other
    out_u = shapely.difference(lines, bpolys[su])
    ok = shapely.covered_by(out_u, bpolys[sv]) | shapely.is_empty(out_u)
    e = np.sort(np.column_stack([u[ok], v[ok]]), axis=1)
    return np.unique(e, axis=0) if len(e) else np.empty((0, 2), int)
