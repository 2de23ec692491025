"""Step 1 of §7.2.1: constrained Delaunay triangulation of every space polygon.

The thesis XML's ``<triangle>`` items are used when a space carries them (indices into the
contour, §7.1.3); otherwise shapely's (GEOS) constrained Delaunay triangulation, computed
for all polygons in one vectorised call.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon

from oil.floorplan.model import Space


def _cross2(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]


def triangulate_polygons(
    polygons: Sequence[Polygon], densify: float | None = None, smooth: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Constrained Delaunay triangles of ``polygons``; with ``densify`` (m), contour edges
    are first split into pieces no longer than that (beyond the thesis: long straight walls
    then give triangles across the space, so the medial axis runs along long spaces).

    Parameters
    ----------
    polygons : sequence of shapely.Polygon
    densify : float, optional
        Longest contour piece, in metres, before triangulating.
    smooth : float, optional
        Contour wiggles below this many metres are simplified away first (when the
        simplified polygon stays valid and keeps more than half its area).

    Returns
    -------
    owner : ndarray of int, shape (T,)
        The index of the polygon each triangle belongs to.
    tri : ndarray, shape (T, 3, 2)
        The triangles' corner points. Holes are respected.

    Examples
    --------
    >>> square = Polygon([(0, 0), (4, 0), (4, 4), (0, 4)])
    >>> hall = Polygon([(0, 0), (10, 0), (10, 2), (0, 2)])
    >>> owner, tri = triangulate_polygons([square, hall])
    >>> owner.tolist(), tri.shape
    ([0, 0, 1, 1], (4, 3, 2))
    >>> len(triangulate_polygons([hall], densify=2.0)[0])  # walls split every 2 m
    10
    """
    arr = np.array(list(polygons), dtype=object)
    if len(arr) == 0:
        return np.empty(0, int), np.empty((0, 3, 2))
    if smooth:  # drop contour wiggles below ``smooth`` m (thesis Fig. 7-3c artefacts)
        sm = shapely.simplify(arr, smooth, preserve_topology=True)
        ok = (
            shapely.is_valid(sm)
            & ~shapely.is_empty(sm)
            & (shapely.get_type_id(sm) == 3)
            & (shapely.area(sm) > 0.5 * shapely.area(arr))
        )
        arr = np.where(ok, sm, arr)
    if densify:
        arr = shapely.segmentize(arr, densify)
    coll = shapely.constrained_delaunay_triangles(arr)
    parts, owner = shapely.get_parts(coll, return_index=True)
    if len(parts) == 0:
        return np.empty(0, int), np.empty((0, 3, 2))
    coords = shapely.get_coordinates(shapely.get_exterior_ring(parts))
    tri = coords.reshape(len(parts), 4, 2)[:, :3]
    area = 0.5 * np.abs(_cross2(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    keep = area > 1e-9
    return owner[keep].astype(int), tri[keep]


def triangulate_spaces(
    spaces: Sequence[Space], densify: float | None = None, smooth: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of ``spaces`` (owner = index into ``spaces``): the stored ``<triangle>``
    items when a space has them (the thesis), else the constrained Delaunay triangulation.
    With ``densify``, a space whose contour has an edge longer than ``densify`` is
    re-triangulated on its densified contour instead (its stored triangles cannot follow the
    extra contour points).

    Parameters
    ----------
    spaces : sequence of Space
        Spaces without a polygon get no triangle.
    densify, smooth : float, optional
        As :func:`triangulate_polygons`.

    Returns
    -------
    owner : ndarray of int, shape (T,)
        Index into ``spaces``, sorted.
    tri : ndarray, shape (T, 3, 2)

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> owner, tri = triangulate_spaces(Building.example().floors[0].spaces)
    >>> np.bincount(owner).tolist()  # two triangles per rectangular space
    [2, 2, 2, 2]
    """
    owners, tris = [], []
    todo: list[int] = []
    todo_polygons: list[Polygon] = []
    for i, s in enumerate(spaces):
        if s.polygon is None:
            continue
        c = s.contour
        long_edge = (
            densify is not None
            and len(c) > 1
            and float(np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1).max()) > densify
        )
        if s.triangles and not long_edge:
            idx = np.asarray(s.triangles, dtype=int)
            ok = (idx >= 0).all(1) & (idx < len(c)).all(1)
            t = c[idx[ok]]
            owners.append(np.full(len(t), i))
            tris.append(t)
        else:
            todo.append(i)
            todo_polygons.append(s.polygon)
    if todo:
        o, t = triangulate_polygons(todo_polygons, densify, smooth)
        owners.append(np.asarray(todo, dtype=int)[o])
        tris.append(t)
    if not tris:
        return np.empty(0, int), np.empty((0, 3, 2))
    owner = np.concatenate(owners)
    tri = np.concatenate(tris)
    order = np.argsort(owner, kind="stable")
    return owner[order], tri[order]
