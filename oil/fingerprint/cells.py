"""Fingerprints per route-network *cell*, learned from scans placed along timed paths.

In open halls a room is too coarse a place (a mall corridor covers thousands of m²), so a
floor's route network (thesis ch. 7) is cut into *cells*: pieces of about ``spacing`` metres
along every horizontal edge, each represented by its midpoint. They are the states of the
WiFi + motion matcher (:mod:`oil.matching.wifi`) and the places of these fingerprints.

**Placing scans.** A survey walk (a bind carrying a timed path, e.g. the mall traces'
waypoints) gives the position at any time by linear interpolation between the waypoints;
each scan is placed at the position at the median ``last_seen`` of its fresh readings
(when the APs were really heard, not when the phone reported them).

**Cell fingerprint.** A scan is the vector ``x = max(rssi + 100, 0)`` over the floor's
access points (0 = not heard). A cell's fingerprint is the kernel-weighted mean of the
placed scans (Gaussian kernel of ``bandwidth`` metres, cut at ``3 * bandwidth``), shrunk
towards the floor's mean scan by an m-estimate (in the manner of Eq. 2.5) of weight
``prior_weight``: ``mu_c = (sum_s w_cs x_s + m xbar) / (sum_s w_cs + m)``. A cell far from
every survey keeps the floor's mean, i.e. says little, rather than something wrong.

**Readings at their own time** (an option, off by default). A phone's scan reports
readings heard over the few seconds before it (on the mall traces a reading's heard time
is a median 3.2 s after its scan's earliest, 3-4 m at walking speed), so one position for
all of them blurs the fingerprint along the survey path. Given each reading's heard time
(:func:`place_scans`), a heard entry ``x_sa`` is placed where *it* was heard and weighs
``v_csa``, the kernel there, while the scan's "not heard" zeros (heard at no time) stay at
the scan's median heard time with weight ``w_cs``::

    mu_ca = (sum_{s heard a} v_csa x_sa + m xbar_a)
            / (sum_s w_cs + sum_{s heard a} (v_csa - w_cs) + m)

i.e. the sums above corrected on the heard entries (sparse: one kernel per stored entry).
A cell's ``weight`` stays ``sum_s w_cs``, and a cell no scan reaches (``weight`` 0) keeps
the floor's mean, as without (so both wire forms still carry ``mu``; the compact one is
less exact on cells barely reached, whose local mean is then far from ``mu``). With every
reading at its scan's time the corrections are exactly zero: the same ``mu`` bit for bit.

The result (:class:`CellFingerprints`) is a plain array bundle with a JSON-able wire form
(:meth:`CellFingerprints.to_wire`), versioned like the per-room fingerprints so a device
can cache it; serving it from the server (survey binds) is not part of this module.

**Wire forms.** Form 1 (the default) lists every non-zero ``mu`` entry: with the m-estimate
that is every (cell, AP) pair the floor's mean scan hears, i.e. dense. Form 2
(``to_wire(compact=True)``, ``"wire": 2``) sends the m-estimate's parts instead: the floor's
mean scan ``prior`` (A values), ``prior_weight`` m, each cell's ``weight`` and its *local*
kernel mean ``l_c = sum_s w_cs x_s / sum_s w_cs`` only where it is non-zero (APs heard by
scans near the cell; nothing for a cell far from every survey); the reader recomputes
``mu_c = (w_c l_c + m xbar) / (w_c + m)``. Form 2 goes by AP (columns of cells), cell
indices and values delta-coded down each column. Both quantise to 0.1 dB by default, so
both give ``mu`` within about 0.05 dB; :meth:`CellFingerprints.from_wire` reads either.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from scipy import sparse
from scipy.spatial import cKDTree

from oil.fingerprint.path_loss import PathLossPrior, fit_path_loss
from oil.floorplan.model import Floor
from oil.routes.network import HORIZONTAL_KINDS, RouteNetwork

RSSI_FLOOR = -100.0  # dBm: "not heard"
PRIORS = ("floor_mean", "path_loss")  #: what :func:`fit_cell_fingerprints` shrinks towards
WIRE_COMPACT = 2  #: the ``wire`` field of the compact form (form 1 has none)


@dataclass(frozen=True, eq=False)
class RouteCells:
    """Cells along one floor's route network. ``edge[i]`` is the route edge of cell i,
    ``along[i]`` its position on that edge (0..1); ``adjacency`` links consecutive cells
    of an edge and the end cells of edges meeting at a node (symmetric, boolean).

    Parameters
    ----------
    floor : str
        The floor's name.
    xy : numpy.ndarray
        (N, 2) cell midpoints (m).
    edge : numpy.ndarray
        (N,) the route edge index of each cell.
    along : numpy.ndarray
        (N,) each cell's position on its edge (0..1).
    space : numpy.ndarray
        (N,) the parent space of each cell.
    adjacency : scipy.sparse.csr_matrix
        (N, N) boolean, symmetric: which cells are neighbours.
    spacing : float
        The cell size it was cut with (m).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy import sparse
    >>> adj = sparse.csr_matrix(np.array([[0, 1], [1, 0]], bool))
    >>> c = RouteCells("F1", np.array([[1.0, 0.0], [9.0, 0.0]]), np.array([0, 0]),
    ...                np.array([0.1, 0.9]), np.array(["A", "A"], dtype=object), adj, 8.0)
    >>> c.n, bool(c.adjacency[0, 1])
    (2, True)
    """

    floor: str
    xy: np.ndarray  # (N, 2)
    edge: np.ndarray  # (N,) route edge index
    along: np.ndarray  # (N,)
    space: np.ndarray  # (N,) parent space of the edge's first node
    adjacency: sparse.csr_matrix
    spacing: float

    @property
    def n(self) -> int:
        return len(self.xy)


def route_cells(net: RouteNetwork, floor: str, spacing: float = 1.0) -> RouteCells:
    """Cut the horizontal edges of ``floor`` into cells of at most ``spacing`` metres.

    Parameters
    ----------
    net : RouteNetwork
        The building's route network.
    floor : str
        The floor to cut.
    spacing : float, default=1.0
        The longest cell (m); each edge gets ``ceil(length / spacing)`` equal cells.

    Returns
    -------
    RouteCells
        The cells, with consecutive cells and the end cells meeting at a node adjacent.

    Examples
    --------
    >>> import numpy as np
    >>> from oil.routes.build import build_route_network
    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=1, floors=1, rooms_per_side=1, stairwells=1)
    >>> net = build_route_network(b)
    >>> c = route_cells(net, "F1", spacing=1.0)
    >>> c.n, c.floor, (c.adjacency != c.adjacency.T).nnz  # symmetric
    (125, 'F1', 0)
    """
    if spacing <= 0:
        raise ValueError("spacing must be > 0")
    on = net.floor == floor
    e_ok = on[net.edges[:, 0]] & on[net.edges[:, 1]] & np.isin(net.edge_kind, HORIZONTAL_KINDS)
    eid = np.flatnonzero(e_ok)
    if len(eid) == 0:
        empty = sparse.csr_matrix(np.zeros((0, 0), dtype=bool))
        z = np.empty(0)
        return RouteCells(
            floor, np.empty((0, 2)), z.astype(int), z, z.astype(object), empty, spacing
        )
    a, b = net.xy[net.edges[eid, 0]], net.xy[net.edges[eid, 1]]
    length = np.linalg.norm(b - a, axis=1)
    k = np.maximum(1, np.ceil(length / spacing).astype(int))
    owner = np.repeat(np.arange(len(eid)), k)
    first = np.r_[0, np.cumsum(k)[:-1]]
    rank = np.arange(k.sum()) - np.repeat(first, k)
    along = (rank + 0.5) / k[owner]
    xy = a[owner] + (b - a)[owner] * along[:, None]
    n = len(xy)
    # consecutive cells of one edge
    nxt = np.flatnonzero(rank[1:] > 0) + 1
    rows: list[np.ndarray] = [nxt - 1]
    cols: list[np.ndarray] = [nxt]
    # end cells meet at the route node: link every pair of end cells of one node
    last = first + k - 1
    ends = np.r_[first, last]
    end_node = np.r_[net.edges[eid, 0], net.edges[eid, 1]]
    order = np.argsort(end_node, kind="stable")
    ends, end_node = ends[order], end_node[order]
    node_of = sparse.csr_matrix(
        (np.ones(len(ends)), (end_node, ends)), shape=(net.n_nodes, max(n, 1))
    )
    meet = (node_of.T @ node_of).tocoo()
    rows.append(meet.row)
    cols.append(meet.col)
    r, c = np.concatenate(rows), np.concatenate(cols)
    keep = r != c
    adj = sparse.csr_matrix(
        (np.ones(keep.sum(), bool), (r[keep], c[keep])), shape=(n, n), dtype=bool
    )
    adj = (adj + adj.T).astype(bool).tocsr()
    return RouteCells(
        floor=floor,
        xy=xy,
        edge=eid[owner],
        along=along,
        space=net.space[net.edges[eid[owner], 0]],
        adjacency=adj,
        spacing=float(spacing),
    )


def area_cells(
    net: RouteNetwork,
    floor: Floor,
    spacing: float = 1.5,
    radius: float = 6.0,
) -> RouteCells:
    """Cells on a ``spacing`` m grid over the accessible spaces within ``radius`` m of a
    route edge, with its nearest edge (``edge``, ``along``), space and accessible 8-neighbours.

    Parameters
    ----------
    net, floor : RouteNetwork, Floor
        The route network, and the plan's floor (its accessible polygons bound the grid).
    spacing, radius : float, default=1.5, 6.0
        The grid step, and the farthest distance from a horizontal route edge (m).

    Returns
    -------
    RouteCells

    Examples
    --------
    >>> from oil.routes.build import build_route_network
    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=1, floors=1, rooms_per_side=1, stairwells=1)
    >>> sorted(set(area_cells(build_route_network(b), b.floors[0], radius=3.0).space))[:2]
    ['B1-01', 'B1-02']
    """
    if spacing <= 0 or radius < 0:
        raise ValueError("spacing must be > 0 and radius >= 0")
    polys = [s.polygon for s in floor.spaces if s.polygon is not None and s.category.accessible]
    names = np.array(
        [s.name for s in floor.spaces if s.polygon is not None and s.category.accessible],
        dtype=object,
    )
    on = net.floor == floor.name
    e_ok = on[net.edges[:, 0]] & on[net.edges[:, 1]] & np.isin(net.edge_kind, HORIZONTAL_KINDS)
    eid = np.flatnonzero(e_ok)
    if not polys or len(eid) == 0:
        return route_cells(net, floor.name, spacing) if len(eid) else route_cells(net, "", spacing)
    area = shapely.union_all(polys)
    x0, y0, x1, y1 = area.bounds
    gx = np.arange(x0 + spacing / 2, x1, spacing)
    gy = np.arange(y0 + spacing / 2, y1, spacing)
    ij = np.stack(np.meshgrid(np.arange(len(gx)), np.arange(len(gy)), indexing="ij"), -1).reshape(
        -1, 2
    )
    pts = np.column_stack([gx[ij[:, 0]], gy[ij[:, 1]]])
    shapely.prepare(area)
    inside = shapely.contains_xy(area, pts[:, 0], pts[:, 1])
    lines = np.asarray(
        shapely.linestrings(np.stack([net.xy[net.edges[eid, 0]], net.xy[net.edges[eid, 1]]], 1))
    )
    tree = shapely.STRtree(lines)
    q_pts = shapely.points(pts[inside])
    near_i, near_e = tree.query_nearest(q_pts, max_distance=radius, all_matches=False)
    keep = np.flatnonzero(inside)[near_i]
    pts, ij = pts[keep], ij[keep]
    edge = eid[near_e]
    along = np.asarray(
        shapely.line_locate_point(lines[near_e], shapely.points(pts), normalized=True)
    )
    sidx = shapely.STRtree(polys).query_nearest(shapely.points(pts), all_matches=False)[1]
    # 8-neighbour adjacency through accessible midpoints
    lut = -np.ones((len(gx) + 2, len(gy) + 2), dtype=np.int64)
    lut[ij[:, 0] + 1, ij[:, 1] + 1] = np.arange(len(pts))
    rows, cols = [], []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        nb = lut[ij[:, 0] + 1 + di, ij[:, 1] + 1 + dj]
        ok = nb >= 0
        a, b = np.flatnonzero(ok), nb[ok]
        mid = (pts[a] + pts[b]) / 2
        fine = shapely.contains_xy(area, mid[:, 0], mid[:, 1])
        rows.append(a[fine])
        cols.append(b[fine])
    r, c = np.concatenate(rows), np.concatenate(cols)
    n = len(pts)
    adj = sparse.csr_matrix((np.ones(len(r), bool), (r, c)), shape=(n, n), dtype=bool)
    adj = (adj + adj.T).astype(bool).tocsr()
    return RouteCells(floor.name, pts, edge, along, names[sidx], adj, float(spacing))


def positions_at(t: np.ndarray, way_t: np.ndarray, way_xy: np.ndarray) -> np.ndarray:
    """Positions at times ``t`` interpolated linearly between waypoints (held at the ends).

    Parameters
    ----------
    t : numpy.ndarray
        (T,) the times.
    way_t : numpy.ndarray
        (W,) the waypoints' times, increasing.
    way_xy : numpy.ndarray
        (W, 2) the waypoints' positions (m).

    Returns
    -------
    numpy.ndarray
        (T, 2) the positions.

    Examples
    --------
    >>> import numpy as np
    >>> positions_at(np.array([2.5, 20.0]), np.array([0.0, 10.0]),
    ...              np.array([[0.0, 0.0], [10.0, 4.0]]))
    array([[ 2.5,  1. ],
           [10. ,  4. ]])
    """
    return np.column_stack([np.interp(t, way_t, way_xy[:, 0]), np.interp(t, way_t, way_xy[:, 1])])


def survey_path(
    way_t: np.ndarray, way_xy: np.ndarray, step_t: np.ndarray, step_xy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A survey walk's path through its waypoints from its own dead reckoning: between two
    consecutive waypoints it follows the steps, and the leg's displacement error (the
    waypoints' displacement minus the steps') is spread linearly in time over the leg, so
    the path passes through every waypoint.

    Parameters
    ----------
    way_t : numpy.ndarray
        (W,) the waypoints' times, increasing.
    way_xy : numpy.ndarray
        (W, 2) the waypoints' positions (m).
    step_t : numpy.ndarray
        (n,) the step times (s), increasing.
    step_xy : numpy.ndarray
        (n, 2) each step's displacement (m).

    Returns
    -------
    t : numpy.ndarray
        (T,) the path's times: the waypoints' and the steps' within their span.
    xy : numpy.ndarray
        (T, 2) the positions there (for :func:`positions_at`).

    Examples
    --------
    Two waypoints 4 m apart, four steps of 1 m, the first two to the north-east:

    >>> import numpy as np
    >>> st = np.array([1.0, 2.0, 3.0, 4.0])
    >>> sv = np.array([[0.5, 0.5], [0.5, 0.5], [1.0, 0.0], [1.0, 0.0]])
    >>> t, xy = survey_path(np.array([0.0, 4.0]), np.array([[0.0, 0.0], [4.0, 0.0]]), st, sv)
    >>> t.tolist(), xy.round(2).tolist()  # off the straight line, and back on it at 4 s
    ([0.0, 1.0, 2.0, 3.0, 4.0], [[0.0, 0.0], [0.75, 0.25], [1.5, 0.5], [2.75, 0.25], [4.0, 0.0]])
    """
    inside = (step_t > way_t[0]) & (step_t < way_t[-1])
    t = np.union1d(way_t, step_t[inside])
    if len(step_t) == 0:
        return t, positions_at(t, way_t, way_xy)
    # the cumulative displacement, linear in time within each step (half a second long)
    st = np.r_[step_t[0] - 0.5, step_t]
    cum = np.vstack([np.zeros((1, 2)), np.cumsum(step_xy, axis=0)])
    c = np.column_stack([np.interp(t, st, cum[:, k]) for k in (0, 1)])
    cw = np.column_stack([np.interp(way_t, st, cum[:, k]) for k in (0, 1)])
    return t, positions_at(t, way_t, way_xy) + c - positions_at(t, way_t, cw)


@dataclass(frozen=True, eq=False)
class PlacedScans:
    """Scans as vectors over ``ap_ids`` with a position each (the survey's output).

    Parameters
    ----------
    ap_ids : tuple of str
        The access points, the columns of ``x``.
    x : scipy.sparse.csr_matrix
        (S, A) float32, ``rssi + 100`` (0 = not heard).
    xy : numpy.ndarray
        (S, 2) each scan's position (m).
    group : numpy.ndarray
        (S,) each scan's walk index (for splits by walk).
    reading_xy : numpy.ndarray, optional
        (nnz, 2) the position of each stored entry of ``x`` (``x.data``'s order) where
        its reading was heard (:func:`place_scans` with each reading's heard time);
        None: every reading of a scan at the scan's ``xy``.

    Examples
    --------
    >>> import numpy as np
    >>> scans = [(["aa", "bb"], np.array([-50.0, -80.0]), 1.0),
    ...          (["aa", "bb"], np.array([-80.0, -50.0]), 9.0),
    ...          (["aa"], np.array([-60.0]), 5.0)]
    >>> way_t, way_xy = np.array([0.0, 10.0]), np.array([[0.0, 0.0], [10.0, 0.0]])
    >>> p = place_scans([(scans, way_t, way_xy)], min_readings=1)
    >>> p.ap_ids, p.x.shape, p.group.tolist()
    (('aa', 'bb'), (3, 2), [0, 0, 0])
    """

    ap_ids: tuple[str, ...]
    x: sparse.csr_matrix  # (S, A) float32, rssi + 100 (0 = not heard)
    xy: np.ndarray  # (S, 2)
    group: np.ndarray  # (S,) walk index (for splits by walk)
    #: (nnz, 2) where each stored entry of ``x`` (in ``x.data``'s order) was heard, when
    #: the scans carried each reading's heard time (None: every reading at ``xy``)
    reading_xy: np.ndarray | None = None


def scan_matrix(
    scans: Sequence[tuple[Sequence[str], np.ndarray]], ap_index: dict[str, int]
) -> sparse.csr_matrix:
    """Rows ``max(rssi + 100, 0)`` over ``ap_index`` (unknown APs dropped).

    Parameters
    ----------
    scans : sequence of (sequence of str, numpy.ndarray)
        Per scan, its BSSIDs and their RSSI (dBm).
    ap_index : dict of str to int
        The column of each known access point.

    Returns
    -------
    scipy.sparse.csr_matrix
        (len(scans), len(ap_index)) float32.

    Examples
    --------
    >>> import numpy as np
    >>> m = scan_matrix([(["aa", "bb"], np.array([-60.0, -80.0])), (["cc"], np.array([-50.0]))],
    ...                 {"aa": 0, "bb": 1})
    >>> m.toarray().tolist()  # "cc" is unknown: dropped
    [[40.0, 20.0], [0.0, 0.0]]
    """
    rows, cols, vals = [], [], []
    for i, (bssids, rssi) in enumerate(scans):
        idx = np.array([ap_index.get(b, -1) for b in bssids], dtype=np.int64)
        ok = idx >= 0
        rows.append(np.full(int(ok.sum()), i))
        cols.append(idx[ok])
        vals.append(np.maximum(np.asarray(rssi, float)[ok] - RSSI_FLOOR, 0.0))
    if not rows:
        return sparse.csr_matrix(np.zeros((0, len(ap_index)), dtype=np.float32))
    m = sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(len(scans), len(ap_index)),
        dtype=np.float32,
    )
    m.sum_duplicates()  # a BSSID twice in one scan: keep one (the max is taken below)
    return m


def place_scans(
    walks: Sequence[
        tuple[Sequence[tuple[Sequence[str], np.ndarray, float]], np.ndarray, np.ndarray]
    ],
    *,
    min_readings: int = 5,
    paths: Sequence[tuple[np.ndarray, np.ndarray] | None] | None = None,
) -> PlacedScans:
    """Place the scans of survey walks. Each walk is ``(scans, way_t, way_xy)`` with scans
    ``(bssids, rssi, heard_time)``; each scan goes to the waypoint-interpolated position at
    its ``heard_time``. APs heard fewer than ``min_readings`` times are dropped.

    A scan may carry a fourth element, each reading's heard time (aligned with its
    BSSIDs): if every scan does, each reading is also placed where it was heard
    (``PlacedScans.reading_xy``; module doc, "Readings at their own time").

    Parameters
    ----------
    walks : sequence of (scans, numpy.ndarray, numpy.ndarray)
        Per walk, its scans ``(bssids, rssi, heard_time)``, waypoint times ``way_t`` and
        positions ``way_xy``; scans outside the waypoints' time span are left out.
    min_readings : int, default=5
        Fewest readings an access point needs to be kept.
    paths : sequence of (numpy.ndarray, numpy.ndarray) or None, optional
        Per walk, a denser timed path ``(t, (n, 2) xy)`` through its waypoints (e.g. its
        dead reckoning fitted to them, :func:`survey_path`) to place its scans by instead
        of the straight lines between waypoints (``None`` for a walk: the straight lines).
        Scans are still kept only within the waypoints' time span.

    Returns
    -------
    PlacedScans
        The placed scans over the kept access points.

    Examples
    --------
    >>> import numpy as np
    >>> scans = [(["aa", "bb"], np.array([-50.0, -80.0]), 1.0),
    ...          (["aa", "bb"], np.array([-80.0, -50.0]), 9.0),
    ...          (["aa"], np.array([-60.0]), 5.0)]
    >>> way_t, way_xy = np.array([0.0, 10.0]), np.array([[0.0, 0.0], [10.0, 0.0]])
    >>> p = place_scans([(scans, way_t, way_xy)], min_readings=2)  # "bb" heard twice: kept
    >>> p.ap_ids, p.xy[:, 0].tolist(), p.x.toarray()[2].tolist()
    (('aa', 'bb'), [1.0, 9.0, 5.0], [40.0, 0.0])

    With each reading's heard time, "aa" of the first scan was heard at 0.2 s, "bb" at 1.8 s:

    >>> timed = [(b, r, t, np.array([t - 0.8, t + 0.8])[: len(b)]) for b, r, t in scans]
    >>> place_scans([(timed, way_t, way_xy)], min_readings=2).reading_xy[:, 0].round(1).tolist()
    [0.2, 1.8, 8.2, 9.8, 4.2]
    """
    ap_ids = _kept_aps(walks, min_readings)
    index = {b: j for j, b in enumerate(ap_ids)}
    timed = all(len(s) > 3 for sc, _, _ in walks for s in sc) and any(sc for sc, _, _ in walks)
    flat: list[tuple[Sequence[str], np.ndarray]] = []
    xy: list[np.ndarray] = []
    group: list[np.ndarray] = []
    r_xy: list[np.ndarray] = []  # each kept scan's readings' positions (timed)
    for g, (scans, wt, wxy) in enumerate(walks):
        if not scans:
            continue
        t = np.array([s[2] for s in scans], float)
        inside = (t >= wt[0]) & (t <= wt[-1])  # only where the path is known
        path = paths[g] if paths is not None else None
        where = path if path is not None else (wt, wxy)
        xy.append(positions_at(t[inside], *where))
        kept = [s for s, ok in zip(scans, inside, strict=True) if ok]
        flat.extend((s[0], s[1]) for s in kept)
        group.append(np.full(len(kept), g))
        if timed and kept:
            rt = [s[3] for s in kept]  # type: ignore[misc]  # each reading's heard time
            r_xy.append(positions_at(np.concatenate(rt).astype(float), *where))
    x = scan_matrix(flat, index)
    return PlacedScans(
        ap_ids=ap_ids,
        x=x,
        xy=np.concatenate(xy) if xy else np.empty((0, 2)),
        group=np.concatenate(group) if group else np.empty(0, int),
        reading_xy=_entry_positions(flat, index, np.concatenate(r_xy), x) if r_xy else None,
    )


def _kept_aps(
    walks: Sequence[tuple[Sequence[Any], Any, Any]], min_readings: int
) -> tuple[str, ...]:
    """The access points heard at least ``min_readings`` times over the walks, sorted."""
    counts: dict[str, int] = {}
    for scans, _, _ in walks:
        for sc in scans:
            for b in sc[0]:
                counts[b] = counts.get(b, 0) + 1
    return tuple(sorted(b for b, c in counts.items() if c >= min_readings))


def _entry_positions(
    scans: Sequence[tuple[Sequence[str], np.ndarray]],
    ap_index: dict[str, int],
    reading_xy: np.ndarray,
    x: sparse.csr_matrix,
) -> np.ndarray:
    """(nnz, 2) the position of each stored entry of ``x = scan_matrix(scans, ap_index)``,
    in ``x.data``'s order, from ``reading_xy`` (one row per reading of ``scans``, in
    order); a BSSID twice in one scan (one entry) at its readings' mean position."""
    n_ap = max(len(ap_index), 1)
    rows = np.repeat(np.arange(len(scans)), [len(b) for b, _ in scans])
    cols = np.array([ap_index.get(b, -1) for bs, _ in scans for b in bs], dtype=np.int64)
    ok = cols >= 0
    # x.data is in row-major order, columns sorted, duplicates summed: the unique keys
    key, inv = np.unique(rows[ok] * n_ap + cols[ok], return_inverse=True)
    if len(key) != x.nnz:
        raise ValueError("the readings' positions do not match the scans' entries")
    cnt = np.bincount(inv, minlength=len(key)).astype(float)
    xy = reading_xy[ok]
    return np.column_stack([np.bincount(inv, xy[:, k], len(key)) / cnt for k in (0, 1)])


@dataclass(frozen=True, eq=False)
class CellFingerprints:
    """Per-cell mean scan vectors ``mu`` (N, A) over ``ap_ids``, with the support
    ``weight`` (sum of kernel weights) of each cell and the cells' positions.

    Parameters
    ----------
    floor : str
        The floor's name.
    ap_ids : tuple of str
        The access points, the columns of ``mu``.
    xy : numpy.ndarray
        (N, 2) the cells' positions (m).
    mu : numpy.ndarray
        (N, A) float32 mean scan vectors (``rssi + 100``, 0 = not heard).
    weight : numpy.ndarray
        (N,) each cell's support: the sum of its kernel weights.
    bandwidth : float
        The kernel's bandwidth (m).
    version : int, default=0
        The fingerprints' version (for a device's cache).
    prior : numpy.ndarray, optional
        (A,) the floor's mean scan ``mu`` is shrunk towards (None: not kept; the compact
        wire form then takes ``mu`` as the local means).
    prior_weight : float, default=0.0
        The m-estimate's weight of ``prior``.
    path_loss : PathLossPrior, optional
        With ``fit_cell_fingerprints(prior="path_loss")``: the per-AP model ``mu`` was
        shrunk towards instead of ``prior`` (which stays for the APs it did not fit).

    Examples
    --------
    >>> import numpy as np
    >>> fp = CellFingerprints("F1", ("aa",), np.zeros((1, 2)), np.array([[40.04]], np.float32),
    ...                       np.ones(1), 2.0, version=3)
    >>> back = CellFingerprints.from_wire(fp.to_wire())  # 0.1 dB on the wire
    >>> back.mu.round(1).tolist(), back.version
    ([[40.0]], 3)
    >>> CellFingerprints.from_wire(fp.to_wire(compact=True)).mu.round(1).tolist()
    [[40.0]]
    """

    floor: str
    ap_ids: tuple[str, ...]
    xy: np.ndarray  # (N, 2)
    mu: np.ndarray  # (N, A) float32
    weight: np.ndarray  # (N,)
    bandwidth: float
    version: int = 0
    prior: np.ndarray | None = None  # (A,)
    prior_weight: float = 0.0
    path_loss: PathLossPrior | None = None

    def to_wire(
        self, compact: bool = False, step: float = 0.1, arrays: bool = False
    ) -> dict[str, Any]:
        """A JSON-able form: form 1 (RSSI means rounded to 0.1 dB, sparse rows), or with
        ``compact`` form 2 (the m-estimate's parts, see the module doc).

        Parameters
        ----------
        compact : bool, default=False
            Form 2: the floor's mean scan, ``prior_weight`` and each cell's local mean
            where it is non-zero, per AP (columns), cells and values delta-coded down
            each column (neighbouring cells are alike: small numbers, which gzip well).
        step : float, default=0.1
            Form 2: the local means' quantum (dB); the means are within ``step / 2``.
        arrays : bool, default=False
            The integer lists (``indptr``, ``indices``, ``mu_dB10``; ``prior_dB10``,
            ``colptr``, ``cell_deltas``, ``local_deltas``) as 1-D numpy integer arrays,
            for an encoder that writes them without a Python loop; ``.tolist()`` of each
            gives the default's lists.

        Returns
        -------
        dict

        Examples
        --------
        >>> import numpy as np
        >>> fp = CellFingerprints("F1", ("aa",), np.zeros((2, 2)),
        ...                       np.array([[30.0], [10.0]], np.float32), np.array([1.0, 0.0]),
        ...                       2.0, prior=np.array([10.0]), prior_weight=1.0)
        >>> doc = fp.to_wire(compact=True)
        >>> doc["wire"], doc["colptr"], doc["cell_deltas"], doc["local_deltas"]
        (2, [0, 1], [0], [500])
        >>> fp.to_wire(arrays=True)["mu_dB10"]
        array([300, 100], dtype=int32)
        """
        head = {
            "kind": "cell_fingerprints",
            "floor": self.floor,
            "version": self.version,
            "bandwidth": self.bandwidth,
            "ap_ids": list(self.ap_ids),
            "xy": np.round(self.xy, 3).tolist(),
            "weight": np.round(self.weight, 4).tolist(),
        }
        if self.path_loss is not None:
            head["path_loss"] = self.path_loss.to_wire()
        if not compact:
            ptr, cols, vals = _sparse_rows(np.rint(self.mu * 10).astype(np.int32))
            return {
                **head,
                "indptr": _as_list(ptr, arrays),
                "indices": _as_list(cols, arrays),
                "mu_dB10": _as_list(vals, arrays),
            }
        if not step > 0:
            raise ValueError("step must be > 0")
        # by AP: the rows of the transpose are the columns (CSC)
        ptr, rows, vals = _sparse_rows(np.rint(self.local_means().T / step).astype(np.int32))
        return {
            **head,
            "wire": WIRE_COMPACT,
            "prior_weight": self.prior_weight,
            "prior_dB10": _as_list(np.rint(self._prior() * 10).astype(np.int32), arrays),
            "step_dB": step,
            "colptr": _as_list(ptr, arrays),
            "cell_deltas": _as_list(_column_deltas(rows, ptr), arrays),
            "local_deltas": _as_list(_column_deltas(vals, ptr), arrays),
        }

    def _prior(self) -> np.ndarray:
        return np.zeros(len(self.ap_ids)) if self.prior is None else np.asarray(self.prior, float)

    def prior_at(self) -> np.ndarray:
        """What each cell was shrunk towards: (1, A) the floor's mean scan, or (N, A) the
        path-loss prediction at every cell."""
        return _prior_at(self.xy, self._prior(), self.path_loss)

    def local_means(self) -> np.ndarray:
        """(N, A) each cell's kernel mean of the scans near it (0 where none is): ``mu``
        with the m-estimate undone, ``l_c = ((w_c + m) mu_c - m xbar) / w_c``.

        Returns
        -------
        numpy.ndarray

        Examples
        --------
        >>> import numpy as np
        >>> fp = CellFingerprints("F1", ("aa",), np.zeros((2, 2)),
        ...                       np.array([[30.0], [10.0]], np.float32), np.array([1.0, 0.0]),
        ...                       2.0, prior=np.array([10.0]), prior_weight=1.0)
        >>> fp.local_means().ravel().tolist()  # (1 * 50 + 1 * 10) / 2 = 30; no support: 0
        [50.0, 0.0]
        """
        m, w = self.prior_weight, np.asarray(self.weight, float)[:, None]
        if m == 0:
            return np.where(w > 0, self.mu, 0.0)
        num = (w + m) * self.mu - m * self.prior_at()
        return np.where(w > 0, num / np.where(w > 0, w, 1.0), 0.0)

    @classmethod
    def from_wire(cls, doc: dict[str, Any]) -> CellFingerprints:
        """Either wire form (see :meth:`to_wire`) back into arrays.

        Parameters
        ----------
        doc : dict
            A ``cell_fingerprints`` document, form 1 or 2.

        Returns
        -------
        CellFingerprints

        Examples
        --------
        >>> doc = {"kind": "cell_fingerprints", "wire": 2, "floor": "F1", "version": 1,
        ...        "bandwidth": 2.0, "ap_ids": ["aa"], "xy": [[0, 0], [5, 0]],
        ...        "weight": [1.0, 0.0], "prior_weight": 1.0, "prior_dB10": [100],
        ...        "step_dB": 0.1, "colptr": [0, 1], "cell_deltas": [0], "local_deltas": [500]}
        >>> CellFingerprints.from_wire(doc).mu.ravel().tolist()
        [30.0, 10.0]
        """
        if doc.get("kind") != "cell_fingerprints":
            raise ValueError("not a cell_fingerprints document")
        form = int(doc.get("wire", 1))
        if form not in (1, WIRE_COMPACT):
            raise ValueError(f"unknown cell_fingerprints wire form {form}")
        n, a = len(doc["xy"]), len(doc["ap_ids"])
        weight = np.asarray(doc["weight"], float)
        prior, pw = None, 0.0
        pl = doc.get("path_loss")
        path_loss = None if pl is None else PathLossPrior.from_wire(pl, a)
        if form == 1:
            m = sparse.csr_matrix(
                (np.asarray(doc["mu_dB10"], np.float32) / 10, doc["indices"], doc["indptr"]),
                shape=(n, a),
            ).toarray()
        else:
            ptr = np.asarray(doc["colptr"], np.int64)
            rows = _column_sums(np.asarray(doc["cell_deltas"], np.int64), ptr)
            vals = _column_sums(np.asarray(doc["local_deltas"], np.int64), ptr)
            loc = sparse.csc_matrix((vals * float(doc["step_dB"]), rows, ptr), shape=(n, a))
            prior = np.asarray(doc["prior_dB10"], float) / 10
            pw, w = float(doc["prior_weight"]), weight[:, None]
            m = loc.toarray()
            p_c = _prior_at(np.asarray(doc["xy"], float).reshape(n, 2), prior, path_loss)
            m = (w * m + pw * p_c) / (w + pw) if pw > 0 else np.where(w > 0, m, 0.0)
        return cls(
            floor=doc["floor"],
            ap_ids=tuple(doc["ap_ids"]),
            xy=np.asarray(doc["xy"], float).reshape(n, 2),
            mu=m.astype(np.float32),
            weight=weight,
            bandwidth=float(doc["bandwidth"]),
            version=int(doc["version"]),
            prior=prior,
            prior_weight=pw,
            path_loss=path_loss,
        )


def _prior_at(xy: np.ndarray, prior: np.ndarray, path_loss: PathLossPrior | None) -> np.ndarray:
    """(1, A) the floor's mean scan, or (N, A) the path-loss prediction at ``xy``."""
    return prior[None, :] if path_loss is None else path_loss.predict(xy, prior)


def _as_list(a: np.ndarray, arrays: bool) -> Any:
    return a if arrays else a.tolist()


def _sparse_rows(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A dense (R, C) matrix's non-zeros by rows, as CSR stores them: the row pointers
    (R + 1,), each non-zero's column and value, in row-major order."""
    flat = np.flatnonzero(q)  # row-major: sorted by row, then column
    ptr = np.searchsorted(flat, np.arange(q.shape[0] + 1) * q.shape[1])
    return ptr, flat % max(q.shape[1], 1), q.ravel()[flat]


def _column_deltas(x: np.ndarray, ptr: np.ndarray) -> np.ndarray:
    """Each value less the one before it in its column (a column's first: as it is)."""
    d = np.diff(np.asarray(x, np.int64), prepend=0)
    starts = ptr[:-1][np.diff(ptr) > 0]
    d[starts] = np.asarray(x)[starts]
    return d


def _column_sums(d: np.ndarray, ptr: np.ndarray) -> np.ndarray:
    """The inverse of :func:`_column_deltas`: running sums restarted at each column."""
    c = np.cumsum(d)
    before = np.concatenate([[0], c])[ptr[:-1]]  # the running sum before each column
    return c - np.repeat(before, np.diff(ptr))


def fit_cell_fingerprints(
    cells: RouteCells,
    placed: PlacedScans,
    *,
    bandwidth: float = 2.0,
    prior_weight: float = 0.05,
    version: int = 0,
    adaptive_k: int | None = None,
    prior: str = "floor_mean",
) -> CellFingerprints:
    """Kernel-weighted mean scan per cell, shrunk towards a prior (m-estimate).

    Parameters
    ----------
    cells : RouteCells
        The cells to fit.
    placed : PlacedScans
        The survey's placed scans.
    bandwidth : float, default=2.0
        The Gaussian kernel's bandwidth (m); scans beyond ``3 * bandwidth`` do not count.
    prior_weight : float, default=0.05
        The m-estimate's weight ``m`` of the floor's mean scan.
    version : int, default=0
        The version to stamp on the result.
    adaptive_k : int, optional
        Widen the kernel where the survey is sparse: a cell whose ``adaptive_k``-th
        nearest scan is farther than ``bandwidth`` takes that distance (weights over its
        64 nearest scans). None (default): one bandwidth everywhere.
    prior : {"floor_mean", "path_loss"}, default="floor_mean"
        What a cell is shrunk towards: the floor's mean scan ``xbar``, or ``p_c``, each AP's
        log-distance model (:mod:`oil.fingerprint.path_loss`) at the cell.

    Returns
    -------
    CellFingerprints
        ``mu_c = (sum_s w_cs x_s + m p_c) / (sum_s w_cs + m)`` per cell (``p_c = xbar``).

    With ``placed.reading_xy``, each heard entry weighs the kernel at its own position
    (module doc, "Readings at their own time"); not with ``adaptive_k``.

    Examples
    --------
    >>> import numpy as np
    >>> scans = [(["aa", "bb"], np.array([-50.0, -80.0]), 1.0),
    ...          (["aa", "bb"], np.array([-80.0, -50.0]), 9.0),
    ...          (["aa"], np.array([-60.0]), 5.0)]
    >>> way_t, way_xy = np.array([0.0, 10.0]), np.array([[0.0, 0.0], [10.0, 0.0]])
    >>> placed = place_scans([(scans, way_t, way_xy)], min_readings=1)
    >>> from scipy import sparse
    >>> cells = RouteCells("F1", np.array([[2.5, 0.0], [7.5, 0.0]]), np.array([0, 0]),
    ...                    np.array([0.25, 0.75]), np.array(["A", "A"], dtype=object),
    ...                    sparse.csr_matrix(np.array([[0, 1], [1, 0]], bool)), 5.0)
    >>> fp = fit_cell_fingerprints(cells, placed, bandwidth=2.0)
    >>> bool(fp.mu[0, 0] > fp.mu[1, 0]), bool(fp.mu[1, 1] > fp.mu[0, 1])  # "aa" west, "bb" east
    (True, True)
    """
    if bandwidth <= 0 or prior_weight < 0 or prior not in PRIORS:
        raise ValueError(f"bandwidth must be > 0, prior_weight >= 0 and prior one of {PRIORS}")
    n, a = cells.n, len(placed.ap_ids)
    if len(placed.xy) == 0:
        return CellFingerprints(
            cells.floor, placed.ap_ids, cells.xy, np.zeros((n, a), np.float32), np.zeros(n),
            bandwidth, version, np.zeros(a), prior_weight,
        )  # fmt: skip
    if placed.reading_xy is not None and adaptive_k is not None:
        raise ValueError("adaptive_k does not go with readings placed at their own times")
    kern = _kernel(cells.xy, placed.xy, bandwidth, adaptive_k)
    wsum = np.asarray(kern.sum(axis=1)).ravel()
    mean = np.asarray(placed.x.mean(axis=0)).ravel()
    mu = (kern @ placed.x).toarray()
    den = wsum[:, None]
    if placed.reading_xy is not None:
        num_c, den_c = _reading_corrections(cells.xy, placed, kern, bandwidth, wsum > 0)
        mu += num_c
        den = den + den_c
    path_loss, mu = _shrink(cells.xy, mu, den, wsum, mean, prior, prior_weight)
    return CellFingerprints(
        cells.floor, placed.ap_ids, cells.xy, mu.astype(np.float32), wsum, bandwidth, version,
        mean, prior_weight, path_loss,
    )  # fmt: skip


def _shrink(
    xy: np.ndarray,
    num: np.ndarray,
    den: np.ndarray,
    wsum: np.ndarray,
    mean: np.ndarray,
    prior: str,
    m: float,
) -> tuple[PathLossPrior | None, np.ndarray]:
    """The m-estimate ``(num + m p_c) / (den + m)`` of :func:`fit_cell_fingerprints`, ``p_c``
    the floor's mean or the path-loss model fitted to the local means ``num / den``
    (``num`` is overwritten)."""
    path_loss, p_c = None, mean[None, :]
    if prior == "path_loss":
        local = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
        path_loss = fit_path_loss(xy, local, wsum)
        p_c = path_loss.predict(xy, mean)
    num += m * p_c
    num /= (den + m) if m > 0 else np.maximum(den, 1e-12)
    return path_loss, num


def _reading_corrections(
    cell_xy: np.ndarray,
    placed: PlacedScans,
    kern: sparse.csr_matrix,
    bandwidth: float,
    reached: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(N, A) the numerator's and the denominator's corrections of
    :func:`fit_cell_fingerprints` for readings placed at their own positions: over the
    heard entries e = (s, a), ``sum_e (v_ce - w_cs) x_e`` and ``sum_e (v_ce - w_cs)``,
    ``v`` the kernel at the reading, ``w = kern`` at its scan; zero on the cells not
    ``reached`` by any scan."""
    x = placed.x
    n_e = x.nnz
    scan_of = np.repeat(np.arange(x.shape[0]), np.diff(x.indptr))
    pick = sparse.csr_matrix((np.ones(n_e), (scan_of, np.arange(n_e))), shape=(x.shape[0], n_e))
    v = _kernel(cell_xy, placed.reading_xy, bandwidth, None)  # type: ignore[arg-type]
    delta = (v - kern @ pick).tocsr()  # (N, E)
    delta = sparse.diags(reached.astype(float)) @ delta
    e = np.arange(n_e)
    heard = sparse.csr_matrix((x.data.astype(float), (e, x.indices)), shape=(n_e, x.shape[1]))
    ones = sparse.csr_matrix((np.ones(n_e), (e, x.indices)), shape=(n_e, x.shape[1]))
    return (delta @ heard).toarray(), (delta @ ones).toarray()


def kernel_weights(cell_xy: np.ndarray, scan_xy: np.ndarray, bandwidth: float) -> sparse.csr_matrix:
    """(N cells, S scans) the Gaussian position kernel of :func:`fit_cell_fingerprints`:
    ``exp(-|c - s|^2 / 2 bandwidth^2)`` within ``3 * bandwidth``, 0 beyond.

    Parameters
    ----------
    cell_xy, scan_xy : numpy.ndarray
        (N, 2) the cells' and (S, 2) the scans' positions (m).
    bandwidth : float
        The kernel's bandwidth (m).

    Returns
    -------
    scipy.sparse.csr_matrix
        (N, S) the weights.

    Examples
    --------
    >>> import numpy as np
    >>> cells, scans = np.array([[0.0, 0.0], [10.0, 0.0]]), np.array([[0.0, 0.0], [1.5, 0.0]])
    >>> w = kernel_weights(cells, scans, 1.5)
    >>> w.toarray().round(3).tolist()  # the far cell is beyond 4.5 m of both scans
    [[1.0, 0.607], [0.0, 0.0]]
    """
    if bandwidth <= 0:
        raise ValueError("bandwidth must be > 0")
    if len(scan_xy) == 0:
        return sparse.csr_matrix((len(cell_xy), 0))
    return _kernel(cell_xy, scan_xy, bandwidth, None)


def _kernel(
    cell_xy: np.ndarray, scan_xy: np.ndarray, bandwidth: float, adaptive_k: int | None
) -> sparse.csr_matrix:
    """(N cells, S scans) Gaussian weights within ``3 * bandwidth`` (a scan exactly on a
    cell weighs 1), widened where the survey is sparse with ``adaptive_k``."""
    tree = cKDTree(scan_xy)
    w = tree.sparse_distance_matrix(cKDTree(cell_xy), 3 * bandwidth, output_type="coo_matrix")
    # (S, N) distances; older scipy leaves zero distances out: added back below
    d = np.asarray(w.data)
    kern = sparse.csr_matrix(
        (np.exp(-0.5 * (d / bandwidth) ** 2), (w.col, w.row)), shape=(len(cell_xy), len(scan_xy))
    )
    exact_d, exact_i = tree.query(cell_xy, distance_upper_bound=1e-9)
    hit = np.flatnonzero(np.isfinite(exact_d))
    if len(hit):  # add back only the pairs left out (newer scipy keeps them: weight 1 once)
        col = np.asarray(exact_i)[hit]
        lost = np.asarray(kern[hit, col]).ravel() == 0
        hit, col = hit[lost], col[lost]
        kern = kern + sparse.csr_matrix((np.ones(len(hit)), (hit, col)), shape=kern.shape)
    if adaptive_k is not None:
        kern = _widen_sparse(kern, tree, cell_xy, bandwidth, adaptive_k)
    return kern


def _widen_sparse(
    kern: sparse.csr_matrix, tree: cKDTree, xy: np.ndarray, bandwidth: float, k: int
) -> sparse.csr_matrix:
    """``kern`` (N, S) with the rows of the cells whose ``k``-th nearest scan lies beyond
    ``bandwidth`` replaced by a Gaussian kernel of that distance over their 64 nearest
    scans (the ``adaptive_k`` option of :func:`fit_cell_fingerprints`)."""
    n_s = tree.n
    kk = min(max(k, 1), n_s)
    d_k = np.asarray(tree.query(xy, k=[kk])[0])[:, 0]
    wide = np.flatnonzero(d_k > bandwidth)
    if len(wide) == 0:
        return kern
    m = min(64, n_s)
    d_i = tree.query(xy[wide], k=m)
    d = np.asarray(d_i[0]).reshape(len(wide), m)
    i = np.asarray(d_i[1]).reshape(len(wide), m)
    h = d_k[wide][:, None]
    w = np.exp(-0.5 * (d / h) ** 2)
    rows = np.repeat(wide, m)
    new = sparse.csr_matrix((w.ravel(), (rows, i.ravel())), shape=kern.shape)
    keep = np.ones(kern.shape[0])
    keep[wide] = 0.0
    return sparse.diags(keep) @ kern + new
