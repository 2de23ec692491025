"""Step 4 of §7.2.1: portal nodes.

One node per explicit portal, at the door centre (``param`` on the source edge); several per
implicit portal, one per ``spacing`` metres of traversable boundary (thesis: 15 ft), evenly
placed. Consecutive implicit stretches towards the same target along the source contour
(e.g. a shop front drawn with many short edges) are joined first, so a curved boundary gets
nodes by its length, not by its number of edges.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import shapely

from oil.floorplan.model import Portal, PortalKind, Space

FT = 0.3048
#: §7.2.1 step 4: one implicit-portal node per 15 ft of traversable boundary.
IMPLICIT_SPACING = 15 * FT
#: gap (m) below which consecutive implicit stretches are joined
JOIN_GAP = 0.5


@dataclass(frozen=True)
class PortalNodes:
    """Portal nodes on their source contours.

    Parameters
    ----------
    xy : ndarray, shape (P, 2)
        Positions.
    source, target : ndarray of int, shape (P,)
        Space indices.
    kind : ndarray of object, shape (P,)
        ``"explicit"`` or ``"implicit"``.

    Examples
    --------
    >>> len(PortalNodes.empty())
    0
    """

    xy: np.ndarray
    source: np.ndarray
    target: np.ndarray
    kind: np.ndarray

    @classmethod
    def empty(cls) -> PortalNodes:
        """No portal node."""
        return cls(np.empty((0, 2)), np.empty(0, int), np.empty(0, int), np.empty(0, object))

    def __len__(self) -> int:
        return len(self.xy)


def _ring_lengths(space: Space) -> tuple[np.ndarray, float]:
    c = space.contour
    seg = np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1)
    return np.r_[0.0, np.cumsum(seg)][:-1], float(seg.sum()) if len(seg) else 0.0


def _merge_intervals(iv: np.ndarray, perimeter: float, gap: float) -> list[tuple[float, float]]:
    iv = iv[np.argsort(iv[:, 0], kind="stable")]
    out: list[list[float]] = []
    for a, b in iv:
        if out and a <= out[-1][1] + gap:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    # wrap-around: last stretch runs into the first through contour point 0
    if len(out) > 1 and out[0][0] <= gap and out[-1][1] >= perimeter - gap:
        first = out.pop(0)
        out[-1][1] = perimeter + first[1]
    return [(a, b) for a, b in out]


def portal_nodes(
    spaces: Sequence[Space],
    index: Mapping[str, int],
    portals: Sequence[Portal],
    spacing: float = IMPLICIT_SPACING,
    join_gap: float = JOIN_GAP,
) -> tuple[PortalNodes, list[Portal]]:
    """Nodes of the horizontal ``portals`` that carry a position on their source contour.

    Parameters
    ----------
    spaces : sequence of Space
    index : mapping of str to int
        Space name → index into ``spaces``.
    portals : sequence of Portal
        Vertical ones are ignored.
    spacing : float, default 15 ft
        §7.2.1 step 4: one node per this length of an implicit portal's stretch.
    join_gap : float, default 0.5
        Consecutive implicit stretches closer than this are one.

    Returns
    -------
    nodes : PortalNodes
    positionless : list of Portal
        The horizontal portals without a usable position (left to the partner portal or
        the merge's fallback).

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> b = Building.example()
    >>> spaces = b.floors[0].spaces
    >>> nodes, positionless = portal_nodes(spaces, {s.name: i for i, s in enumerate(spaces)},
    ...                                    b.portals())
    >>> nodes.xy[:2].tolist(), nodes.kind[:2].tolist(), positionless
    ([[4.0, 5.0], [4.0, 5.0]], ['explicit', 'explicit'], [])
    """
    xs, src, tgt, kinds = [], [], [], []
    positionless: list[Portal] = []
    implicit: dict[tuple[int, int], list[tuple[int, float, float]]] = {}
    for p in portals:
        if p.is_vertical:
            continue
        s, t = index.get(p.source), index.get(p.target)
        if s is None or t is None:
            continue
        sp = spaces[s]
        n = len(sp.contour)
        if p.edge_index is None or n < 2 or not (0 <= p.edge_index < n):
            positionless.append(p)
            continue
        if p.kind is PortalKind.EXPLICIT:
            par = p.param
            if par is None and p.min_param is not None and p.max_param is not None:
                par = (p.min_param + p.max_param) / 2
            if par is None:
                par = 0.5
            xs.append(sp.point_on_edge(p.edge_index, float(np.clip(par, 0, 1))))
            src.append(s)
            tgt.append(t)
            kinds.append("explicit")
        else:
            lo = 0.0 if p.min_param is None else float(np.clip(p.min_param, 0, 1))
            hi = 1.0 if p.max_param is None else float(np.clip(p.max_param, 0, 1))
            implicit.setdefault((s, t), []).append((p.edge_index, min(lo, hi), max(lo, hi)))
    for s, t in sorted(implicit):
        pts = _implicit_points(spaces[s], implicit[(s, t)], spacing, join_gap)
        xs.extend(pts)
        src.extend([s] * len(pts))
        tgt.extend([t] * len(pts))
        kinds.extend(["implicit"] * len(pts))
    if not xs:
        return PortalNodes.empty(), positionless
    return PortalNodes(
        np.asarray(xs, float).reshape(-1, 2),
        np.asarray(src, int),
        np.asarray(tgt, int),
        np.asarray(kinds, dtype=object),
    ), positionless


def _implicit_points(
    sp: Space, stretches: list[tuple[int, float, float]], spacing: float, join_gap: float
) -> np.ndarray:
    """Nodes of one (source, target) pair's implicit stretches (edge, min, max param) on
    ``sp``'s contour: the stretches joined across gaps below ``join_gap``, then one node per
    ``spacing`` of each (§7.2.1 step 4), centred in its share."""
    cum, perim = _ring_lengths(sp)
    seg = np.diff(np.r_[cum, perim])
    rows = np.array(stretches, dtype=float)
    e = rows[:, 0].astype(int)
    iv = np.column_stack([cum[e] + rows[:, 1] * seg[e], cum[e] + rows[:, 2] * seg[e]])
    assert sp.polygon is not None  # implicit portals lie on a contour
    ring = sp.polygon.exterior
    out = []
    for a, b in _merge_intervals(iv, perim, join_gap):
        L = b - a
        k = max(1, round(L / spacing))
        pos = a + (np.arange(k) + 0.5) * L / k
        pos = np.mod(pos, perim) if perim > 0 else pos
        out.append(shapely.get_coordinates(shapely.line_interpolate_point(ring, pos)))
    return np.concatenate(out) if out else np.empty((0, 2))
