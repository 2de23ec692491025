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

The result (:class:`CellFingerprints`) is a plain array bundle with a JSON-able wire form
(:meth:`CellFingerprints.to_wire`), versioned like the per-room fingerprints so a device
can cache it; serving it from the server (survey binds) is not part of this module.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from scipy import sparse
from scipy.spatial import cKDTree

from oil.floorplan.model import Floor
from oil.routes.network import HORIZONTAL_KINDS, RouteNetwork

RSSI_FLOOR = -100.0  # dBm: "not heard"


@dataclass(frozen=True, eq=False)
class RouteCells:
    """Cells along one floor's route network. ``edge[i]`` is the route edge of cell i,
    ``along[i]`` its position on that edge (0..1); ``adjacency`` links consecutive cells
    of an edge and the end cells of edges meeting at a node (symmetric, boolean)."""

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
    """Cut the horizontal edges of ``floor`` into cells of at most ``spacing`` metres."""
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
    """Cells on a square grid of ``spacing`` m over the floor's accessible spaces, within
    ``radius`` m of one of its horizontal route edges: the walkable area discretised around
    the route network (wide halls are walked across, not only along their medial axis).
    Neighbours (8-connected) are adjacent when the midpoint between them is accessible too;
    each cell records its nearest route edge (``edge``, ``along``) and its space."""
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
    """Positions at times ``t`` interpolated linearly between waypoints (held at the ends)."""
    return np.column_stack([np.interp(t, way_t, way_xy[:, 0]), np.interp(t, way_t, way_xy[:, 1])])


@dataclass(frozen=True, eq=False)
class PlacedScans:
    """Scans as vectors over ``ap_ids`` with a position each (the survey's output)."""

    ap_ids: tuple[str, ...]
    x: sparse.csr_matrix  # (S, A) float32, rssi + 100 (0 = not heard)
    xy: np.ndarray  # (S, 2)
    group: np.ndarray  # (S,) walk index (for splits by walk)


def scan_matrix(
    scans: Sequence[tuple[Sequence[str], np.ndarray]], ap_index: dict[str, int]
) -> sparse.csr_matrix:
    """Rows ``max(rssi + 100, 0)`` over ``ap_index`` (unknown APs dropped)."""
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
) -> PlacedScans:
    """Place the scans of survey walks. Each walk is ``(scans, way_t, way_xy)`` with scans
    ``(bssids, rssi, heard_time)``; each scan goes to the waypoint-interpolated position at
    its ``heard_time``. APs heard fewer than ``min_readings`` times are dropped."""
    counts: dict[str, int] = {}
    for scans, _, _ in walks:
        for bssids, _, _ in scans:
            for b in bssids:
                counts[b] = counts.get(b, 0) + 1
    ap_ids = tuple(sorted(b for b, c in counts.items() if c >= min_readings))
    index = {b: j for j, b in enumerate(ap_ids)}
    flat: list[tuple[Sequence[str], np.ndarray]] = []
    xy: list[np.ndarray] = []
    group: list[np.ndarray] = []
    for g, (scans, wt, wxy) in enumerate(walks):
        if not scans:
            continue
        t = np.array([s[2] for s in scans], float)
        inside = (t >= wt[0]) & (t <= wt[-1])  # only where the path is known
        xy.append(positions_at(t[inside], wt, wxy))
        flat.extend((s[0], s[1]) for s, ok in zip(scans, inside, strict=True) if ok)
        group.append(np.full(int(inside.sum()), g))
    return PlacedScans(
        ap_ids=ap_ids,
        x=scan_matrix(flat, index),
        xy=np.concatenate(xy) if xy else np.empty((0, 2)),
        group=np.concatenate(group) if group else np.empty(0, int),
    )


@dataclass(frozen=True, eq=False)
class CellFingerprints:
    """Per-cell mean scan vectors ``mu`` (N, A) over ``ap_ids``, with the support
    ``weight`` (sum of kernel weights) of each cell and the cells' positions."""

    floor: str
    ap_ids: tuple[str, ...]
    xy: np.ndarray  # (N, 2)
    mu: np.ndarray  # (N, A) float32
    weight: np.ndarray  # (N,)
    bandwidth: float
    version: int = 0

    def to_wire(self) -> dict[str, Any]:
        """A JSON-able form (RSSI means rounded to 0.1 dB, sparse rows)."""
        q = np.rint(self.mu * 10).astype(np.int32)
        m = sparse.csr_matrix(q)
        return {
            "kind": "cell_fingerprints",
            "floor": self.floor,
            "version": self.version,
            "bandwidth": self.bandwidth,
            "ap_ids": list(self.ap_ids),
            "xy": np.round(self.xy, 3).tolist(),
            "weight": np.round(self.weight, 4).tolist(),
            "indptr": m.indptr.tolist(),
            "indices": m.indices.tolist(),
            "mu_dB10": m.data.tolist(),
        }

    @classmethod
    def from_wire(cls, doc: dict[str, Any]) -> CellFingerprints:
        if doc.get("kind") != "cell_fingerprints":
            raise ValueError("not a cell_fingerprints document")
        n, a = len(doc["xy"]), len(doc["ap_ids"])
        m = sparse.csr_matrix(
            (np.asarray(doc["mu_dB10"], np.float32) / 10, doc["indices"], doc["indptr"]),
            shape=(n, a),
        )
        return cls(
            floor=doc["floor"],
            ap_ids=tuple(doc["ap_ids"]),
            xy=np.asarray(doc["xy"], float).reshape(n, 2),
            mu=m.toarray().astype(np.float32),
            weight=np.asarray(doc["weight"], float),
            bandwidth=float(doc["bandwidth"]),
            version=int(doc["version"]),
        )


def fit_cell_fingerprints(
    cells: RouteCells,
    placed: PlacedScans,
    *,
    bandwidth: float = 2.0,
    prior_weight: float = 0.05,
    version: int = 0,
) -> CellFingerprints:
    """Kernel-weighted mean scan per cell, shrunk towards the floor mean (m-estimate)."""
    if bandwidth <= 0 or prior_weight < 0:
        raise ValueError("bandwidth must be > 0 and prior_weight >= 0")
    n, a = cells.n, len(placed.ap_ids)
    if len(placed.xy) == 0:
        return CellFingerprints(
            cells.floor, placed.ap_ids, cells.xy, np.zeros((n, a), np.float32), np.zeros(n),
            bandwidth, version,
        )  # fmt: skip
    tree = cKDTree(placed.xy)
    w = tree.sparse_distance_matrix(cKDTree(cells.xy), 3 * bandwidth, output_type="coo_matrix")
    # (S, N) distances; zero distances are not stored by scipy: add them back
    d = np.asarray(w.data)
    kern = sparse.csr_matrix(
        (np.exp(-0.5 * (d / bandwidth) ** 2), (w.col, w.row)), shape=(n, len(placed.xy))
    )
    exact_d, exact_i = tree.query(cells.xy, distance_upper_bound=1e-9)
    hit = np.isfinite(exact_d)
    if hit.any():
        kern = kern + sparse.csr_matrix(
            (np.ones(hit.sum()), (np.flatnonzero(hit), np.asarray(exact_i)[hit])), shape=kern.shape
        )
    wsum = np.asarray(kern.sum(axis=1)).ravel()
    mean = np.asarray(placed.x.mean(axis=0)).ravel()
    mu = (kern @ placed.x).toarray() + prior_weight * mean[None, :]
    mu /= (wsum + prior_weight)[:, None] if prior_weight > 0 else np.maximum(wsum, 1e-12)[:, None]
    return CellFingerprints(
        cells.floor, placed.ap_ids, cells.xy, mu.astype(np.float32), wsum, bandwidth, version
    )
