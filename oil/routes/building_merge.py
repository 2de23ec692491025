"""Inter-floor graph merge (§7.2.3).

Matching vertical portals are joined by an *edge* (not merged: the two ends are different
places), typed ``stair`` or ``elevator``, with the direction (up/down from the edge's first
node, which is on the lower level) and the floor difference. A lift serves every floor it
stops at: lift spaces linked (transitively) by elevator portals form one shaft, and every
pair of its landings gets an edge. Stairs link only the pairs the portals name.

Each vertical space gets one *vertical node* per portal kind (its landing): at the portal's
position when the portal has one, else at the space's centroid (or an inner point); the
landing is linked into the space graph like a portal node (§7.2.1 step 5).

Half-stairs (a Stair-typed space with no vertical portal, lying within one floor plan) keep
the per-space graph and horizontal merge of ordinary spaces; their internal edges get the
dual kind ``dual`` (horizontal/vertical), §7.2.3.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from oil.floorplan.model import Direction, Portal, PortalKind, Space


def vertical_landings(
    spaces: Sequence[Space], index: dict[str, int], portals: Sequence[Portal]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[int, int, str]]]:
    """Landing nodes of the vertical portals, and the space pairs they join.

    Parameters
    ----------
    spaces : sequence of Space
    index : dict of str to int
        Space name → index into ``spaces``.
    portals : sequence of Portal
        Horizontal ones are ignored.

    Returns
    -------
    xy : ndarray, shape (V, 2)
        Each landing at its portal's position, else inside its space.
    space : ndarray of int, shape (V,)
    kind : ndarray of object, shape (V,)
        ``"stair"`` or ``"elevator"``.
    pairs : list of (int, int, str)
        The (space, space, kind) pairs named by the portals, deduplicated, unordered.

    Examples
    --------
    A lift shaft over three floors:

    >>> from shapely.geometry import Polygon
    >>> from oil.floorplan.model import SpaceCategory
    >>> box = Polygon([(0, 0), (3, 0), (3, 3), (0, 3)])
    >>> lifts = [Space(f"E{k}", "ELEV", SpaceCategory.VERTICAL, (1.5, 1.5), box)
    ...          for k in range(3)]
    >>> up = [Portal(f"E{k}", f"E{k + 1}", PortalKind.ELEVATOR, Direction.UP) for k in range(2)]
    >>> xy, space, kind, pairs = vertical_landings(lifts, {"E0": 0, "E1": 1, "E2": 2}, up)
    >>> xy.tolist(), space.tolist(), pairs
    ([[1.5, 1.5], [1.5, 1.5], [1.5, 1.5]], [0, 1, 2], [(0, 1, 'elevator'), (1, 2, 'elevator')])
    """
    land: dict[tuple[int, str], np.ndarray] = {}
    pairs: set[tuple[int, int, str]] = set()
    for p in portals:
        if not p.is_vertical:
            continue
        s, t = index.get(p.source), index.get(p.target)
        if s is None or t is None or s == t:
            continue
        kind = p.kind.value
        for sp_i, portal in ((s, p), (t, None)):
            key = (sp_i, kind)
            sp = spaces[sp_i]
            if portal is not None and portal.edge_index is not None and len(sp.contour) >= 2:
                par = portal.param
                if par is None:
                    par = 0.5 * ((portal.min_param or 0.0) + (portal.max_param or 1.0))
                pos = sp.point_on_edge(portal.edge_index, float(np.clip(par, 0, 1)))
                # step inside a little so the landing is in the space, not on its wall
                land.setdefault(key, pos)
            elif key not in land:
                land[key] = None  # type: ignore[assignment]
        pairs.add((min(s, t), max(s, t), kind))
    keys = sorted(land)
    xy = []
    for sp_i, _ in keys:
        pos = land[(sp_i, _)]
        if pos is None:
            sp = spaces[sp_i]
            c = shapely.Point(sp.centroid)
            if sp.polygon is not None and not sp.polygon.contains(c):
                c = sp.polygon.representative_point()
            pos = np.array([c.x, c.y])
        xy.append(pos)
    return (
        np.asarray(xy, float).reshape(-1, 2),
        np.array([k[0] for k in keys], int),
        np.array([k[1] for k in keys], dtype=object),
        sorted(pairs),
    )


def vertical_edges(
    landing_space: np.ndarray,
    landing_kind: np.ndarray,
    pairs: list[tuple[int, int, str]],
    level: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Edges between landings (indices into the landing arrays) and their kinds. Stairs:
    the named pairs; elevators: every pair of landings of one shaft.

    Parameters
    ----------
    landing_space, landing_kind : ndarray
        From :func:`vertical_landings`, with its ``pairs``.
    pairs : list of (int, int, str)
    level : ndarray of int
        The floor level of every space.

    Returns
    -------
    edges : ndarray of int, shape (E, 2)
    kinds : ndarray of object, shape (E,)

    Examples
    --------
    A lift stopping at three floors serves every pair of them:

    >>> space, kind = np.array([0, 1, 2]), np.array(["elevator"] * 3, dtype=object)
    >>> pairs = [(0, 1, "elevator"), (1, 2, "elevator")]
    >>> edges, kinds = vertical_edges(space, kind, pairs, level=np.array([0, 1, 2]))
    >>> edges.tolist(), kinds.tolist()
    ([[0, 1], [0, 2], [1, 2]], ['elevator', 'elevator', 'elevator'])
    """
    where = {
        (int(s), str(k)): i
        for i, (s, k) in enumerate(zip(landing_space, landing_kind, strict=True))
    }
    edges, kinds = [], []
    stair = [(a, b) for a, b, k in pairs if k == PortalKind.STAIR.value]
    for a, b in stair:
        edges.append((where[(a, "stair")], where[(b, "stair")]))
        kinds.append("stair")
    lift = [
        (where[(a, "elevator")], where[(b, "elevator")])
        for a, b, k in pairs
        if k == PortalKind.ELEVATOR.value
    ]
    if lift:
        n = len(landing_space)
        e = np.array(lift)
        m = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
        _, lab = connected_components(m, directed=False)
        members = np.unique(e.reshape(-1))
        for c in np.unique(lab[members]):
            ms = members[lab[members] == c]
            ms = ms[np.argsort(level[landing_space[ms]], kind="stable")]
            for i in range(len(ms)):
                for j in range(i + 1, len(ms)):
                    edges.append((int(ms[i]), int(ms[j])))
                    kinds.append("elevator")
    if not edges:
        return np.empty((0, 2), int), np.empty(0, dtype=object)
    E = np.array(edges, int)
    # first node on the lower level
    swap = level[landing_space[E[:, 0]]] > level[landing_space[E[:, 1]]]
    E[swap] = E[swap][:, ::-1]
    return E, np.array(kinds, dtype=object)


def direction_of(floor_diff: np.ndarray) -> np.ndarray:
    """The direction of vertical moves from their floor-level differences.

    Parameters
    ----------
    floor_diff : array (n,)
        Target level minus source level.

    Returns
    -------
    array (n,) of str (object)
        ``"up"``, ``"down"`` or ``""`` (no change of level).

    Examples
    --------
    >>> direction_of(np.array([1, -1, 0])).tolist()
    ['up', 'down', '']
    """
    return np.where(
        floor_diff > 0, Direction.UP.value, np.where(floor_diff < 0, Direction.DOWN.value, "")
    ).astype(object)
